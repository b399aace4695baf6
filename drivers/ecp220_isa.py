"""The ECP 220 axis on ISA cards: encoders from a PC7166, effort and current from a DAS08/JR-AO.

One port-I/O backend is shared by both cards (their ranges are claimed on it, so overlapping
base addresses are refused). Per read: latch and read the load and motor channels
(drivers/pc7166.py), then, if ``daq.read_current``, one current-sense conversion
(drivers/das08.py). Per write: one DAC code (two port writes, plus a port-3 read in
simultaneous-update mode). ``safe_stop`` writes the DAC zero code in any state: through the
open card, or -- on a driver that is not open, as ``aicd safe-stop`` uses it after the
daemon died -- through a backend opened just for that. configure writes the zero code first
of all, before the encoder card is touched.

With ``portio.backend: emulated`` the driver builds the register emulators (LS7166 board and
DAS08/JR-AO) at the configured bases, with the driver's own (UNCONFIRMED) board map, DAC
justification and update mode, coupled to the ``emulator.plant`` axis: DAC -> amplifier
(gain, clamp) -> effort -> plant -> load/motor positions -> quadrature A/B -> LS7166 counters,
and plant current -> sense voltage -> ADC.

Life cycle: configure = claim ranges, DAC to zero, encoder init + self-check (inputs may be
read); activate = DAC to zero, writes allowed; deactivate = zero; close = zero, release.
See the pc7166 and das08 modules for every UNCONFIRMED option and its default.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from drivers.base import DriverError, Reading
from drivers.das08 import (
    DAS08_SPAN,
    DAS08Card,
    DAS08CardParams,
    check_conversion_fits,
    emulate_das08,
)
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.isa import EmulatorParams, attach_pc7166
from drivers.emulators.source import AxisSource, make_source
from drivers.isa_driver import ISAParams, PortIOCard, PortIODriver
from drivers.latch import OutputLatch
from drivers.pc7166 import PC7166Card, PC7166CardParams

NAN = float("nan")


class ECP220ISAParams(ISAParams):
    encoder: PC7166CardParams = Field(default_factory=PC7166CardParams)
    daq: DAS08CardParams = Field(default_factory=DAS08CardParams)

    @model_validator(mode="after")
    def _check(self) -> ECP220ISAParams:
        check_conversion_fits(self.daq, self.emulator)
        if self.encoder.motor_channel is None:
            raise ValueError("encoder.motor_channel: the ECP 220 has a motor encoder; set 0..3")
        e0, e1 = self.encoder.base, self.encoder.base + self.encoder.span - 1
        d0, d1 = self.daq.base, self.daq.base + DAS08_SPAN - 1
        if e0 <= d1 and d0 <= e1:
            raise ValueError(f"encoder ports 0x{e0:x}-0x{e1:x} overlap daq ports 0x{d0:x}-0x{d1:x}")
        return self


class ECP220ISADriver(PortIODriver[ECP220ISAParams]):
    name = "ecp220-isa"
    params_model = ECP220ISAParams

    @property
    def has_motor_encoder(self) -> bool:
        return True  # the params refuse a missing motor channel

    @property
    def has_current_sense(self) -> bool:
        return self.params.daq.read_current

    encoder: PC7166Card | None = None
    daq: DAS08Card | None = None
    source: AxisSource | None = None

    @classmethod
    def _port_ranges(cls, params: ISAParams) -> list[tuple[int, int]]:
        if not isinstance(params, ECP220ISAParams):
            return []
        return [(params.encoder.base, params.encoder.span), (params.daq.base, DAS08_SPAN)]

    def _map_emulators(self, io: EmulatedPortIO) -> None:
        p = self.params
        emu = p.emulator or EmulatorParams()
        self.source = src = make_source(emu.plant)
        enc = p.encoder
        self.emulators["das08"] = emulate_das08(io, p.daq, src, emu)
        self.emulators["pc7166"] = attach_pc7166(
            io, enc.base, enc.offsets, src, enc.load_channel, enc.motor_channel, emu
        )

    def _cards(self) -> list[PortIOCard]:
        return [c for c in (self.encoder, self.daq) if c is not None]

    def _forget_cards(self) -> None:
        self.encoder = self.daq = None

    def _on_configure(self) -> None:
        p = self.params
        io = self._open_io()
        daq = DAS08Card(io, p.daq, owner="ecp220-isa das08")
        daq.open()  # DAC at zero first
        self.daq = daq
        if p.daq.read_current:
            daq.read_current_a()  # the ADC must answer
        enc = PC7166Card(io, p.encoder, owner="ecp220-isa pc7166")
        enc.open(self.clock.now_ns())
        self.encoder = enc

    def _on_activate(self) -> None:
        assert self.daq is not None
        self.daq.zero()

    def read_output(self) -> float | None:
        """The emulated amplifier's output from its latch (``emulator.output_latch``); None
        on real hardware: the DAS08/JR-AO's DAC registers cannot be read back."""
        p = self._built_params()
        emu = p.emulator if p is not None else None
        if emu is None or not emu.output_latch:
            return None
        latch = OutputLatch(emu.output_latch)
        try:
            return latch.get()
        finally:
            latch.close()

    def _zero_output(self) -> None:
        if self.daq is not None:
            self.daq.zero()
        elif self.io is None and (p := self._built_params()) is not None:
            DAS08Card.emergency_zero(self._emergency_io(), p.daq, "ecp220-isa safe-stop")

    def _read(self) -> Reading:
        enc, daq = self.encoder, self.daq
        if enc is None or daq is None:
            raise DriverError("ecp220-isa: not open")
        load, motor = enc.read(self.clock.now_ns)
        cur = daq.read_current_a() if daq.p.read_current else NAN
        return Reading(load, motor if motor is not None else 0, cur)

    def _write(self, effort: float) -> None:
        if self.daq is None:
            raise DriverError("ecp220-isa: not open")
        self.daq.write_effort(effort)
