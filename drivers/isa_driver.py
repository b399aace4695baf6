"""The ISA drivers' common part: the port-I/O backend from config, their params and base class.

``open_portio(params, clock)`` opens the configured backend:

    dev_port  -> DevPortIO(dev_port_path)         (drivers/portio.py)
    ioperm    -> IopermPortIO()                   (drivers/portio.py)
    emulated  -> an empty EmulatedPortIO(clock)   (drivers/emulators/bus.py)

with the /proc/ioports check unless ``check_ioports`` is false. :class:`PortIODriver` opens
it at configure (or uses one a test gives), lets the subclass map its register emulators
when the backend is ``emulated`` (once: the emulated cards then outlive a close or reset of
the driver, as real cards do), and closes the cards and then the backend at close. Its
``params`` are an :class:`ISAParams`: the ``portio`` and ``emulator`` sections every ISA
driver has, with ``emulator`` allowed only with ``portio.backend: emulated``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

from pydantic import Field, model_validator
from typing_extensions import TypeVar

from drivers.base import Driver, DriverParams, TimeSource
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.isa import EmulatorParams
from drivers.portio import DevPortIO, IopermPortIO, PortIO, PortIOParams


def open_portio(params: PortIOParams, clock: TimeSource | None = None) -> PortIO:
    """Open the configured backend (an empty EmulatedPortIO for ``emulated``)."""
    ioports = "/proc/ioports" if params.check_ioports else None
    if params.backend == "dev_port":
        return DevPortIO(params.dev_port_path, ioports_path=ioports)
    if params.backend == "ioperm":
        return IopermPortIO(ioports_path=ioports)
    return EmulatedPortIO(clock, io_cycle_ns=params.io_cycle_ns)


def port_key(base: int, span: int) -> str:
    """The device key of ports ``base .. base + span - 1`` (``Driver.device_keys``)."""
    return f"isa-port-0x{base:03x}-0x{base + span - 1:03x}"


class ISAParams(DriverParams):
    """What every ISA driver's params have: the backend and, when emulated, the emulators."""

    portio: PortIOParams = Field(default_factory=PortIOParams)
    emulator: EmulatorParams | None = Field(None, description="only with backend emulated")

    @model_validator(mode="after")
    def _emulator_only_when_emulated(self) -> ISAParams:
        if self.emulator is not None and self.portio.backend != "emulated":
            raise ValueError("emulator: only with portio.backend: emulated")
        return self


class PortIOCard(Protocol):
    """What a card object on a PortIO offers its driver."""

    #: the card's job on the axis ("encoder", "daq"): its key in the driver's status
    role: str

    def close(self) -> None: ...

    def probe(self) -> list[str]: ...

    def status(self) -> dict[str, Any]: ...


Q = TypeVar("Q", bound=ISAParams, default=ISAParams, covariant=True)


class PortIODriver(Driver[Q]):
    """Base of the ISA drivers (see the module docstring)."""

    #: the backend in use (None: not open); a class default, so a half-built object has it
    io: PortIO | None = None

    def __init__(
        self,
        params: DriverParams | Mapping[str, Any],
        clock: TimeSource,
        *,
        portio: PortIO | None = None,
    ) -> None:
        super().__init__(params, clock)
        self._given_io = portio
        #: the emulated bus with this driver's emulators, kept from the first configure on:
        #: the emulated cards outlive a close/reset of the driver as real cards do
        self._emulated: EmulatedPortIO | None = None
        self.io = None
        #: the emulated register models by name (empty on real hardware)
        self.emulators: dict[str, Any] = {}

    @classmethod
    def device_keys(cls, params: DriverParams) -> list[str]:
        """One key per card range (:func:`port_key`); none with the ``emulated`` backend."""
        if not isinstance(params, ISAParams) or params.portio.backend == "emulated":
            return []
        return sorted({port_key(base, span) for base, span in cls._port_ranges(params)})

    @classmethod
    def _port_ranges(cls, params: ISAParams) -> list[tuple[int, int]]:
        """(base, number of ports) of each card this configuration decodes."""
        return []

    def _open_io(self) -> PortIO:
        io = self._given_io or self._emulated or open_portio(self.params.portio, self.clock)
        if self._given_io is None and self._emulated is None and isinstance(io, EmulatedPortIO):
            self._map_emulators(io)
            self._emulated = io
        self.io = io
        return io

    def _map_emulators(self, io: EmulatedPortIO) -> None:
        """Attach this driver's register emulators (backend ``emulated`` from config)."""

    def _emergency_io(self) -> PortIO | None:
        """A backend opened only to zero the output of a driver that is not open (what
        ``aicd safe-stop`` and the supervisor need after the engine died). For ``emulated``:
        None, since its register models lived in the process that died, unless the
        emulator keeps its amplifier's output in a latch (``emulator.output_latch``): then
        the card outlives that process as real hardware does, and the zero goes through
        freshly mapped emulators to it. No /proc/ioports check: zeroing wins."""
        params = self._built_params()
        if params is None:
            return None
        pio = params.portio
        if pio.backend == "emulated":
            emu = params.emulator
            if emu is None or not emu.output_latch:
                return None
            io = open_portio(pio, self.clock)
            if isinstance(io, EmulatedPortIO):
                self._map_emulators(io)
            return io
        return open_portio(pio.model_copy(update={"check_ioports": False}), self.clock)

    def _cards(self) -> list[PortIOCard]:
        return []

    def _forget_cards(self) -> None:
        """Drop the closed card objects (after ``_on_close``: a reset opens new ones)."""

    def _on_close(self) -> None:
        try:
            for card in self._cards():
                card.close()
            if self.io is not None and self.io not in (self._given_io, self._emulated):
                self.io.close()
        finally:
            self._forget_cards()
            self.io = None

    def probe(self) -> list[str]:
        lines = [self.abilities_line()]
        lines.append(f"port I/O: {self.io.describe() if self.io else 'not open'}")
        for card in self._cards():
            lines += card.probe()
        return lines

    def status(self) -> dict[str, Any]:
        st = super().status()
        for card in self._cards():
            st[card.role] = card.status()
        if self.emulators:
            st["emulators"] = {
                name: dev.status() if hasattr(dev, "status") else repr(dev)
                for name, dev in self.emulators.items()
            }
        return st
