"""ComputerBoards CIO-DAS08/JR-AO: 12-bit DAC to the amplifier, 12-bit ADC for current sense.

Registers (comedi ``das08.c``; the driver claims 16 ports from ``base``, as comedi's
``das08_isa`` does for this board, though only 0..7 are used): 0/1 AI LSB/MSB (read), 1
start conversion (write), 2 status bit7 busy / mux (read), mux (write), 3 DI (read; also
updates the DACs in simultaneous mode), 4/5 DAC0 low/high, 6/7 DAC1 low/high (write).

Effort -> DAC (the amplifier is inverting: gain ``amp_gain_v_per_v`` = -5.08 V/V, output
clamped at ``amp_clamp_v`` = 10 V; effort +1 is +clamp at the motor)::

    v_dac = effort * amp_clamp_v / amp_gain_v_per_v                (V; +1 -> -1.969 V)
    code  = clamp(round(zero_code + v_dac / 5 V * 2048), 0, 4095)   (offset binary, +-5 V)
    right-justified (default, current comedi):  low = code & 0xFF, high = code >> 8
    left-justified (1998 das08jr driver):       low = (code & 0xF) << 4, high = code >> 4
    write low then high (individual update: the output changes on the high byte), then read
    port 3 (simultaneous update), as comedi does: the output -- and the zero of safe_stop --
    updates whichever way the UNCONFIRMED update jumper is set (``dac_update`` tells the
    emulator and ``probe`` which one it is).
    Zero: ``zero_code`` = 2048, the exact 0 V of offset binary over +-5 V (comedi writes
    2047, -2.4 mV at the DAC, -12 mV at the motor). configure writes it to BOTH DAC channels
    before anything else (as comedi does at attach: an unwired DAC1 is left at 0 V too), and
    so does ``aicd safe-stop``; ``safe_stop`` and every fault zero the wired channel. Before
    configure the DACs show whatever the card powers up with: unknown (many DACs power up at
    code 0, which is -5 V at the DAC and the +10 V clamp at the motor through this inverting
    amplifier), so the amplifier stays disabled until the driver is configured.

Current sense (ADC channel ``adc_channel``, through ``current_sense_ohms`` = 0.245 ohm)::

    set the mux once at configure; per read: write port 1 (trigger), poll port 2 until bit 7
    clears -- at most max(eoc_timeout_us of wall time, eoc_timeout_us / 1 us polls), then a
    DriverFault ("stuck ADC"); code = (MSB << 4) | (LSB >> 4); v = code / 4096 * 2R - R with
    R = adc_range_v; current_a = current_sign * v / current_sense_ohms

UNCONFIRMED and therefore options, with the likeliest default: ``dac_justification``
(right), ``dac_update`` (individual; a jumper), ``adc_range_v`` (5.0 = +-5 V; comedi says
"unknown" for the JR-AO), ``current_sign`` (+1), the base address (0x310, set it to the
jumpers). The emulator follows the same settings. A wrong ``dac_justification`` turns the
zero code into nearly full output (2048 written right-justified is bytes 0x00, 0x08, which a
left-justified card reads as code 0x08 << 4 | 0x00 >> 4 = 128: 128 / 4096 * 10 V - 5 V =
-4.69 V at the DAC, the +10 V clamp at the motor): check it with the motor disconnected
before the first run (docs/hardware.md, bring-up).
"""

from __future__ import annotations

import math
import time
from typing import Any, Literal

from pydantic import Field, model_validator

from drivers.base import DriverError, DriverFault, DriverParams, Reading
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.isa import EmulatorParams, attach_das08
from drivers.emulators.source import AxisSource, make_source
from drivers.isa_driver import ISAParams, PortIOCard, PortIODriver
from drivers.portio import Claim, PortIO

DAS08_SPAN = 16  # comedi das08_isa's io range for this board; registers use 0..7
DAC_RANGE_V = 5.0
ISA_CYCLE_NS = 1000


class DAS08CardParams(DriverParams):
    """The DAC/ADC card (the ``daq`` section of ecp220-isa)."""

    base: int = Field(0x310, ge=0, le=0xFFF8, description="I/O base (set to the jumpers)")
    dac_channel: Literal[0, 1] = Field(0, description="DAC wired to the amplifier input")
    dac_justification: Literal["right", "left"] = Field(
        "right", description="12-bit DAC data alignment (UNCONFIRMED; comedi: right)"
    )
    dac_update: Literal["individual", "simultaneous"] = Field(
        "individual", description="DAC update jumper (UNCONFIRMED default)"
    )
    zero_code: int = Field(2048, ge=0, le=4095, description="DAC code for 0 V")
    amp_gain_v_per_v: float = Field(-5.08, description="amplifier gain, motor V per DAC V")
    amp_clamp_v: float = Field(10.0, gt=0, le=50, description="amplifier clamp = Vsat")
    adc_channel: int = Field(0, ge=0, le=7, description="ADC channel of the current sense")
    adc_range_v: float = Field(5.0, gt=0, le=10, description="ADC +-range (UNCONFIRMED)")
    current_sense_ohms: float = Field(0.245, gt=0, description="current sense resistor")
    current_sign: Literal[1, -1] = Field(1, description="sense polarity (UNCONFIRMED)")
    read_current: bool = Field(True, description="convert the current sense every read")
    eoc_timeout_us: float = Field(100.0, gt=0, le=10_000, description="EOC poll bound")

    @model_validator(mode="after")
    def _check(self) -> DAS08CardParams:
        if self.amp_gain_v_per_v == 0:
            raise ValueError("amp_gain_v_per_v must not be 0")
        v_full = abs(self.amp_clamp_v / self.amp_gain_v_per_v)
        if v_full > DAC_RANGE_V:
            raise ValueError(
                f"effort +-1 needs +-{v_full:.3f} V at the DAC, beyond its +-5 V range "
                "(check amp_gain_v_per_v and amp_clamp_v)"
            )
        return self


def check_conversion_fits(p: DAS08CardParams, emu: EmulatorParams | None) -> None:
    """The emulated conversion must end before the driver gives up on it."""
    if emu is not None and p.read_current and emu.adc_conversion_us >= p.eoc_timeout_us:
        raise ValueError(
            f"emulator.adc_conversion_us {emu.adc_conversion_us:g} must be below the "
            f"driver's eoc_timeout_us {p.eoc_timeout_us:g} (else every read is a stuck ADC)"
        )


def dac_bytes(code: int, justification: str) -> tuple[int, int]:
    """(low, high) register bytes for a 12-bit code."""
    if justification == "right":
        return code & 0xFF, (code >> 8) & 0x0F
    return (code & 0x0F) << 4, (code >> 4) & 0xFF


class DAS08Card:
    """The card on a PortIO. ``write_code`` / ``write_effort`` / ``read_current_a``."""

    def __init__(self, io: PortIO, p: DAS08CardParams, owner: str = "das08") -> None:
        self.io = io
        self.p = p
        self.owner = owner
        self.b = p.base
        self.claim: Claim | None = None
        self.role = "daq"
        self.dac_code: int | None = None
        self.last_current_a = math.nan
        self.last_adc_code: int | None = None
        self.last_polls = 0
        self.max_polls = 0
        self.max_poll_count = max(1, math.ceil(p.eoc_timeout_us * 1000 / ISA_CYCLE_NS))
        self._dac_lo = self.b + (6 if p.dac_channel else 4)
        self._scale = 2048.0 / DAC_RANGE_V * p.amp_clamp_v / p.amp_gain_v_per_v

    def open(self) -> None:
        self.claim = self.io.claim(self.b, DAS08_SPAN, self.owner)
        self.zero_both()  # a known zero before anything else, on both outputs
        self.io.outb(self.b + 2, self.p.adc_channel)  # mux, once: settles before use
        self.io.inb(self.b + 0)  # discard stale data (as comedi does)
        self.io.inb(self.b + 1)

    def close(self) -> None:
        if self.claim is not None:
            self.io.release(self.claim)
            self.claim = None

    def code_for(self, effort: float) -> int:
        return max(0, min(4095, round(self.p.zero_code + effort * self._scale)))

    def write_code(self, code: int) -> None:
        self._write_dac(self._dac_lo, code)
        self.dac_code = code

    def _write_dac(self, port_lo: int, code: int) -> None:
        low, high = dac_bytes(code, self.p.dac_justification)
        self.io.outb(port_lo, low)
        self.io.outb(port_lo + 1, high)
        self.io.inb(self.b + 3)  # loads the DACs in simultaneous mode; harmless otherwise

    def zero_both(self) -> None:
        """Both DAC channels to ``zero_code`` (the wired one last)."""
        other = self.b + (4 if self.p.dac_channel else 6)
        self._write_dac(other, self.p.zero_code)
        self.write_code(self.p.zero_code)

    def write_effort(self, effort: float) -> None:
        self.write_code(self.code_for(effort))

    @classmethod
    def emergency_zero(cls, io: PortIO | None, p: DAS08CardParams, owner: str) -> None:
        """Zero the DAC through a backend opened just for that, then release it."""
        if io is None:
            return
        try:
            card = cls(io, p, owner)
            card.claim = io.claim(p.base, DAS08_SPAN, owner)  # ioperm: the permission
            card.zero_both()
            card.close()
        finally:
            io.close()

    def zero(self) -> None:
        self.write_code(self.p.zero_code)

    def read_current_a(self) -> float:
        io, b = self.io, self.b
        io.outb(b + 1, 0)  # trigger
        polls = 0
        t0 = time.perf_counter_ns()
        limit_ns = self.p.eoc_timeout_us * 1000
        while io.inb(b + 2) & 0x80:
            polls += 1
            if polls >= self.max_poll_count and time.perf_counter_ns() - t0 >= limit_ns:
                raise DriverFault(
                    f"{self.owner}: ADC at 0x{b:04x} still busy after {polls} polls and "
                    f"{(time.perf_counter_ns() - t0) / 1000:.0f} us (eoc_timeout_us "
                    f"{self.p.eoc_timeout_us:g}): stuck ADC or no card"
                )
        self.last_polls = polls
        if polls > self.max_polls:
            self.max_polls = polls
        msb = io.inb(b + 1)
        lsb = io.inb(b + 0)
        code = (msb << 4) | (lsb >> 4)
        self.last_adc_code = code
        r = self.p.adc_range_v
        volts = code / 4096 * 2 * r - r
        self.last_current_a = self.p.current_sign * volts / self.p.current_sense_ohms
        return self.last_current_a

    def probe(self) -> list[str]:
        return [
            f"das08 at 0x{self.b:04x}: DAC{self.p.dac_channel} code {self.dac_code} "
            f"({self.p.dac_justification}-justified, {self.p.dac_update} update), "
            f"ADC ch {self.p.adc_channel} code {self.last_adc_code} "
            f"-> {self.last_current_a:.3f} A after {self.last_polls} EOC polls"
        ]

    def status(self) -> dict[str, Any]:
        return {
            "base": self.b,
            "dac_code": self.dac_code,
            "adc_code": self.last_adc_code,
            "current_a": self.last_current_a,
            "eoc_polls": self.last_polls,
            "eoc_polls_max": self.max_polls,
        }


class DAS08Params(DAS08CardParams, ISAParams):
    """The das08 driver alone: the card plus its port-I/O backend."""

    @model_validator(mode="after")
    def _emu(self) -> DAS08Params:
        check_conversion_fits(self, self.emulator)
        return self


def emulate_das08(
    io: EmulatedPortIO, p: DAS08CardParams, source: AxisSource, emu: EmulatorParams
) -> Any:
    """Map a DAS08/JR-AO emulator configured exactly like the driver ``p``."""
    board, _amp = attach_das08(
        io,
        p.base,
        source,
        emu,
        dac_channel=p.dac_channel,
        adc_channel=p.adc_channel,
        adc_range_v=p.adc_range_v,
        sense_ohms=p.current_sense_ohms,
        current_sign=p.current_sign,
        justification=p.dac_justification,
        update=p.dac_update,
        amp_gain_v_per_v=p.amp_gain_v_per_v,
        amp_clamp_v=p.amp_clamp_v,
    )
    return board


class DAS08Driver(PortIODriver[DAS08Params]):
    """Effort and current only (positions read 0). Use ecp220-isa for the whole axis."""

    name = "das08"
    params_model = DAS08Params

    card: DAS08Card | None = None
    source: AxisSource | None = None

    @property
    def has_current_sense(self) -> bool:
        return self.params.read_current

    @classmethod
    def _port_ranges(cls, params: ISAParams) -> list[tuple[int, int]]:
        return [(params.base, DAS08_SPAN)] if isinstance(params, DAS08Params) else []

    def _map_emulators(self, io: EmulatedPortIO) -> None:
        p = self.params
        emu = p.emulator or EmulatorParams()
        self.source = make_source(emu.plant)
        self.emulators["das08"] = emulate_das08(io, p, self.source, emu)

    def _cards(self) -> list[PortIOCard]:
        return [self.card] if self.card is not None else []

    def _forget_cards(self) -> None:
        self.card = None

    def _on_configure(self) -> None:
        p = self.params
        card = DAS08Card(self._open_io(), p)
        card.open()
        self.card = card
        if p.read_current:
            card.read_current_a()  # the ADC must answer at configure

    def _on_activate(self) -> None:
        assert self.card is not None
        self.card.zero()

    def _zero_output(self) -> None:
        if self.card is not None:
            self.card.zero()
        elif self.io is None and (p := self._built_params()) is not None:
            DAS08Card.emergency_zero(self._emergency_io(), p, "das08 safe-stop")

    def _read(self) -> Reading:
        assert self.card is not None
        cur = self.card.read_current_a() if self.card.p.read_current else math.nan
        return Reading(0, 0, cur)

    def _write(self, effort: float) -> None:
        if self.card is None:
            raise DriverError("das08: not open")
        self.card.write_effort(effort)
