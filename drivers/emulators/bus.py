"""The ``emulated`` port-I/O backend: I/O ports dispatched to register models.

Algorithm and units
    ``attach(base, device, name)`` maps a :class:`RegisterDevice` at ports
    ``base .. base + device.size - 1``; overlapping another mapping is refused. An unmapped
    port reads 0xFF, as a floating ISA bus does, so an absent card looks absent, and writes
    to it are ignored. Each access advances an emulated bus clock by ``io_cycle_ns``
    (default 1000 ns, one ISA I/O cycle) and never falls behind the engine's clock::

        t_bus_ns = max(clock.now_ns(), t_bus_ns + io_cycle_ns)

    and hands ``t_bus_ns`` to the device, so polling loops see time pass even in virtual
    time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from drivers.base import TimeSource
from drivers.portio import PortIO, PortRangeError, check_range


class RegisterDevice(Protocol):
    """A register model mapped into the emulated I/O space (offsets 0..size-1)."""

    size: int

    def read(self, offset: int, t_ns: int) -> int: ...

    def write(self, offset: int, value: int, t_ns: int) -> None: ...


class _Mapping:
    __slots__ = ("base", "device", "end", "name")

    def __init__(self, base: int, device: RegisterDevice, name: str) -> None:
        self.base = base
        self.end = base + device.size - 1
        self.device = device
        self.name = name


class _ZeroClock:
    def now_ns(self) -> int:
        return 0


class EmulatedPortIO(PortIO):
    """Dispatches ports to register models; unmapped ports read 0xFF and ignore writes."""

    backend = "emulated"

    def __init__(self, clock: TimeSource | None = None, io_cycle_ns: int = 1000) -> None:
        super().__init__()
        self.clock: TimeSource = clock if clock is not None else _ZeroClock()
        self.io_cycle_ns = io_cycle_ns
        self.t_bus_ns = 0
        self.accesses = 0
        self._maps: list[_Mapping] = []
        #: optional trace hook: (op 'r'|'w', port, value) for tests that check sequences
        self.trace: Callable[[str, int, int], None] | None = None

    def attach(self, base: int, device: RegisterDevice, name: str) -> None:
        """Map ``device`` at ``base``; overlapping another device is an error."""
        check_range(base, device.size, name)
        for m in self._maps:
            if base <= m.end and m.base <= base + device.size - 1:
                raise PortRangeError(
                    f"emulator {name} at 0x{base:04x} overlaps emulator {m.name} at "
                    f"0x{m.base:04x}-0x{m.end:04x}"
                )
        self._maps.append(_Mapping(base, device, name))

    def devices(self) -> dict[str, RegisterDevice]:
        return {m.name: m.device for m in self._maps}

    def _tick(self) -> int:
        now = self.clock.now_ns()
        t = self.t_bus_ns + self.io_cycle_ns
        self.t_bus_ns = now if now > t else t
        self.accesses += 1
        return self.t_bus_ns

    def _find(self, port: int) -> _Mapping | None:
        for m in self._maps:
            if m.base <= port <= m.end:
                return m
        return None

    def inb(self, port: int) -> int:
        t = self._tick()
        m = self._find(port)
        value = 0xFF if m is None else m.device.read(port - m.base, t) & 0xFF
        if self.trace is not None:
            self.trace("r", port, value)
        return value

    def outb(self, port: int, value: int) -> None:
        t = self._tick()
        if self.trace is not None:
            self.trace("w", port, value & 0xFF)
        m = self._find(port)
        if m is not None:
            m.device.write(port - m.base, value & 0xFF, t)

    def describe(self) -> str:
        names = ", ".join(f"{m.name}@0x{m.base:04x}" for m in self._maps) or "nothing mapped"
        return f"emulated ({names})"
