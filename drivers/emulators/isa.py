"""Wiring of the ISA register emulators under an EmulatedPortIO, coupled to an AxisSource.

``attach_pc7166`` maps a PC7166 board (four LS7166 models) whose load and motor channels
follow the source's positions; unused channels stand still; the load channel's chip gets
the optional index (``index_pin``). ``attach_das08`` maps a
DAS08/JR-AO whose DAC drives the source through the amplifier model and whose ADC channel
reads the current sense voltage. The drivers call these with their own settings, so the
emulator follows exactly the (UNCONFIRMED) board map, DAC justification and update mode
the driver is configured for.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

from pydantic import Field

from drivers.base import DriverParams
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.das08 import DAS08JRAO, Amplifier, Justification, UpdateMode
from drivers.emulators.ls7166 import LS7166, PC7166Board, QuadratureSignal
from drivers.emulators.source import AxisSource, SourceParams, make_source
from drivers.latch import OutputLatch


class EmulatorParams(DriverParams):
    """``emulator`` section of an ISA driver (only with ``portio.backend: emulated``)."""

    plant: SourceParams = Field(default_factory=SourceParams)
    adc_conversion_us: float = Field(
        50.0, gt=0, le=1000, description="ADC busy time (UNSOURCED: the slow end, 50 us)"
    )
    adc_stuck: bool = Field(False, description="ADC busy forever (fault drill)")
    dac_power_on_code: int = Field(
        2048, ge=0, le=4095, description="DAC before the first write (UNSOURCED; 0 = +10 V)"
    )
    any_read_updates: bool = Field(
        False, description="simultaneous mode: any port read updates the DACs (JR/16 manual)"
    )
    index_pin: Literal[3, 4] | None = Field(
        None, description="LS7166 pin the load encoder's index is wired to (UNCONFIRMED)"
    )
    index_counts_per_rev: int = Field(16000, ge=1, description="x4 counts between pulses")
    index_offset_counts: int = Field(0, description="load position of the index pulse")
    output_latch: str | None = Field(
        None,
        description="a drivers.latch key: the amplifier's output (effort) in shared memory, "
        "so that it outlives the engine process as a real amplifier's does; null = none",
    )


def attach_pc7166(
    io: EmulatedPortIO,
    base: int,
    offsets: Sequence[tuple[int, int]],
    source: AxisSource,
    load_channel: int,
    motor_channel: int | None,
    emu: EmulatorParams | None = None,
) -> PC7166Board:
    def still(t_ns: int) -> float:
        return 0.0

    def load_pos(t_ns: int) -> float:
        return source.sample(t_ns).load_counts

    def motor_pos(t_ns: int) -> float:
        return source.sample(t_ns).motor_counts

    emu = emu or EmulatorParams()
    chips = []
    for ch in range(len(offsets)):
        fn: Callable[[int], float] = still
        if ch == load_channel:
            fn = load_pos
        elif ch == motor_channel:
            fn = motor_pos
        index = emu.index_pin if ch == load_channel else None
        period, offset = emu.index_counts_per_rev, emu.index_offset_counts
        chips.append(LS7166(QuadratureSignal(fn), index, period, offset))
    board = PC7166Board(chips, offsets)
    io.attach(base, board, "pc7166")
    return board


def attach_das08(
    io: EmulatedPortIO,
    base: int,
    source: AxisSource,
    emu: EmulatorParams,
    *,
    dac_channel: int,
    adc_channel: int,
    adc_range_v: float,
    sense_ohms: float,
    current_sign: int,
    justification: Justification,
    update: UpdateMode,
    amp_gain_v_per_v: float,
    amp_clamp_v: float,
) -> tuple[DAS08JRAO, Amplifier]:
    amp = Amplifier(source, amp_gain_v_per_v, amp_clamp_v, dac_channel)
    if emu.output_latch:
        amp.latch = OutputLatch(emu.output_latch)

    def sense(t_ns: int) -> float:
        return current_sign * source.sample(t_ns).current_a * sense_ohms

    inputs: list[Callable[[int], float]] = [lambda t: 0.0] * 8
    inputs[adc_channel] = sense
    board = DAS08JRAO(
        inputs,
        conversion_ns=round(emu.adc_conversion_us * 1000),
        adc_range_v=adc_range_v,
        justification=justification,
        update=update,
        any_read_updates=emu.any_read_updates,
        power_on_code=emu.dac_power_on_code,
        on_dac=amp.on_dac,
    )
    board.stuck = emu.adc_stuck
    io.attach(base, board, "das08")
    return board, amp


__all__ = ["EmulatorParams", "attach_das08", "attach_pc7166", "make_source"]
