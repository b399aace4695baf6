"""Register-level model of the ComputerBoards CIO-DAS08/JR-AO (8 ports) and the amplifier.

Registers (HARDWARE.md section 2; offsets from the board base)
    read  0  AI LSB: data bits 3..0 in bits 7..4            write 0  (unused)
    read  1  AI MSB: data bits 11..4                         write 1  start a conversion
    read  2  status: bit7 busy (EOC), bits 2..0 mux          write 2  mux (bits 2..0)
    read  3  digital inputs; in simultaneous mode updates    write 3  digital outputs
             both DACs
    read 4-7 0xFF (unused)                                   write 4/5 DAC0 low/high,
                                                                   6/7 DAC1 low/high

Conversion timing
    A write to port 1 samples the selected input at that instant (sample and hold) and sets
    busy for ``conversion_ns`` of emulated bus time; the result registers change when the
    conversion ends. The default, 50 µs, is UNSOURCED: no JR-AO conversion time was found;
    a 20 kHz board may take up to about 50 µs a conversion, so the emulator takes the slow
    end (the driver's read budget is measured with it, ``python -m
    drivers.emulators.read_budget``). With ``stuck=True`` busy never clears (a dead ADC).
    ADC coding, offset binary over +-``adc_range_v`` (default 5 V, UNCONFIRMED for the 12-bit
    JR-AO): ``code = clamp(round((v + R) / (2R) * 4096), 0, 4095)``.

DAC coding and update (both UNCONFIRMED on the 12-bit board; the defaults follow current comedi)
    ``justification='right'``: code = (high & 0x0F) << 8 | low    (comedi das08.c)
    ``justification='left'`` : code = high << 4 | low >> 4         (1998 das08jr driver)
    offset binary over +-5 V: ``v = code / 4096 * 10 - 5`` (2048 = 0 V).
    individual update: the output changes when the high byte is written;
    simultaneous update: when port 3 is read (or any port 0..7 with ``any_read_updates``,
    which the JR/16 manual states).
    ``power_on_code`` is what the DACs show before the first write: UNSOURCED (the default
    2048 = 0 V is a choice; many DACs power up at code 0 = -5 V, +10 V at the motor through
    the inverting amplifier, which the tests also run).

:class:`Amplifier` turns DAC0 volts into motor effort for an :class:`AxisSource`:
``v_motor = clamp(gain * v_dac, +-clamp_v)``, ``effort = v_motor / clamp_v``; the sense
input is ``v = sign * current_a * sense_ohms``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal

from drivers.emulators.source import AxisSource

Justification = Literal["right", "left"]
UpdateMode = Literal["individual", "simultaneous"]


def dac_code_from_bytes(low: int, high: int, justification: Justification) -> int:
    if justification == "right":
        return ((high & 0x0F) << 8) | (low & 0xFF)
    return ((high & 0xFF) << 4) | ((low & 0xFF) >> 4)


class DAS08JRAO:
    """The 8-port register file; ``dac_codes``/``dac_volts`` show the analog outputs."""

    size = 8

    def __init__(
        self,
        inputs: Sequence[Callable[[int], float]] = (),
        conversion_ns: int = 50_000,
        adc_range_v: float = 5.0,
        justification: Justification = "right",
        update: UpdateMode = "individual",
        any_read_updates: bool = False,
        power_on_code: int = 2048,
        on_dac: Callable[[int, float, int], None] | None = None,
    ) -> None:
        self.inputs = list(inputs) + [lambda t: 0.0] * (8 - len(inputs))
        self.conversion_ns = conversion_ns
        self.adc_range_v = adc_range_v
        self.justification: Justification = justification
        self.update: UpdateMode = update
        self.any_read_updates = any_read_updates
        self.on_dac = on_dac
        self.stuck = False
        self.mux = 0
        self.busy_until_ns: int | None = None
        self._pending_code = 0
        self.adc_code = 0
        self.conversions = 0
        self.do = 0
        self.di = 0
        self.dac_regs = [[0, 0], [0, 0]]  # [low, high] as written
        self.dac_codes = [power_on_code, power_on_code]  # what the outputs show
        self.dac_writes = 0

    # -- helpers ---------------------------------------------------------------------------
    def adc_code_for(self, volts: float) -> int:
        r = self.adc_range_v
        return max(0, min(4095, round((volts + r) / (2 * r) * 4096)))

    def dac_volts(self, ch: int) -> float:
        return self.dac_codes[ch] / 4096 * 10.0 - 5.0

    def _busy(self, t_ns: int) -> bool:
        if self.busy_until_ns is None:
            return False
        if self.stuck or t_ns < self.busy_until_ns:
            return True
        self.adc_code = self._pending_code
        self.busy_until_ns = None
        return False

    def _update_dac(self, ch: int, t_ns: int) -> None:
        low, high = self.dac_regs[ch]
        code = dac_code_from_bytes(low, high, self.justification)
        self.dac_codes[ch] = code
        if self.on_dac is not None:
            self.on_dac(ch, self.dac_volts(ch), t_ns)

    def _update_all(self, t_ns: int) -> None:
        for ch in (0, 1):
            self._update_dac(ch, t_ns)

    # -- bus -------------------------------------------------------------------------------
    def read(self, offset: int, t_ns: int) -> int:
        busy = self._busy(t_ns)
        if self.update == "simultaneous" and (offset == 3 or self.any_read_updates):
            self._update_all(t_ns)
        if offset == 0:
            return (self.adc_code & 0x0F) << 4
        if offset == 1:
            return (self.adc_code >> 4) & 0xFF
        if offset == 2:
            return (0x80 if busy else 0) | self.mux
        if offset == 3:
            return self.di & 0xFF
        return 0xFF

    def write(self, offset: int, value: int, t_ns: int) -> None:
        self._busy(t_ns)
        if offset == 1:
            self._pending_code = self.adc_code_for(self.inputs[self.mux](t_ns))
            self.busy_until_ns = t_ns + self.conversion_ns
            self.conversions += 1
        elif offset == 2:
            self.mux = value & 0x07
        elif offset == 3:
            self.do = value
        elif 4 <= offset <= 7:
            ch, is_high = (offset - 4) >> 1, (offset & 1) == 1
            self.dac_regs[ch][1 if is_high else 0] = value
            self.dac_writes += 1
            if is_high and self.update == "individual":
                self._update_dac(ch, t_ns)

    def status(self) -> dict[str, Any]:
        return {
            "mux": self.mux,
            "adc_code": self.adc_code,
            "stuck": self.stuck,
            "dac_codes": list(self.dac_codes),
            "dac_volts": [self.dac_volts(0), self.dac_volts(1)],
            "conversions": self.conversions,
        }


class Amplifier:
    """Linear amplifier between DAC ``dac_channel`` and the motor of ``source``."""

    def __init__(
        self,
        source: AxisSource,
        gain_v_per_v: float = -5.08,
        clamp_v: float = 10.0,
        dac_channel: int = 0,
    ) -> None:
        self.source = source
        self.gain = gain_v_per_v
        self.clamp_v = clamp_v
        self.dac_channel = dac_channel
        self.motor_v = 0.0
        #: where the output is mirrored (drivers.latch), None = nowhere; written on DAC
        #: writes only, never at power-on: a second instance is the same powered card
        self.latch: Any = None

    def on_dac(self, ch: int, volts: float, t_ns: int) -> None:
        if ch != self.dac_channel:
            return
        v = max(-self.clamp_v, min(self.clamp_v, self.gain * volts))
        self.motor_v = v
        self.source.set_effort(t_ns, v / self.clamp_v)
        if self.latch is not None:
            self.latch.set(v / self.clamp_v)
