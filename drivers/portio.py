"""Port I/O for ISA cards: one interface, three backends, chosen in config.

Algorithm and units
    Every access is one 8-bit ``inb``/``outb`` at an absolute I/O port number (0..0xFFFF).
    A driver first ``claim(base, length, owner)``s its address range; a claim that overlaps
    another claim on the same backend, or a range the kernel has given to a driver
    (``/proc/ioports``), is refused with a :class:`PortRangeError` naming both owners.

Backends (``PortIOParams.backend``)
    ``dev_port``  ``os.pread(fd, 1, port)`` / ``os.pwrite(fd, bytes([v]), port)`` on
                  ``/dev/port`` (the file offset is the port number). Exactly one byte per
                  call: the kernel's ``read_port`` does one ``inb`` per byte at *consecutive*
                  ports, so a 3-byte pread would read ports p, p+1, p+2, not p three times.
                  Needs CAP_SYS_RAWIO and a kernel with CONFIG_DEVPORT and no lockdown.
                  About 0.3 µs of syscall overhead + ~1 µs ISA cycle per access.
    ``ioperm``    ``ioperm(2)`` (ports < 0x400) or ``iopl(3)`` (higher ports) via ctypes, and
                  the in/out instructions from the PyPI package ``portio`` (a C extension,
                  GPL, x86 Linux only; ``inb``/``outb`` are inline macros in ``<sys/io.h>``,
                  not libc symbols, so ctypes alone cannot do them). Optional import: the
                  error says how to install it. Note portio's argument order ``outb(value,
                  port)``. Without the permission the process would get SIGSEGV, so the
                  permission is checked (and the claim refused) before the first access.
                  The permission is per thread: threads created afterwards inherit it,
                  threads that already exist and forked children do not. Claim (configure)
                  in the thread that does the I/O.
    ``emulated``  dispatches address ranges to register models (:class:`RegisterDevice`,
                  see ``drivers/emulators``). An unmapped port reads 0xFF, as a floating ISA
                  bus does, so an absent card looks absent. Each access advances an emulated
                  bus clock by ``io_cycle_ns`` (default 1000 ns, one ISA I/O cycle) and never
                  falls behind the engine's clock: ``t_bus = max(clock.now_ns(), t_bus +
                  io_cycle_ns)``. Polling loops therefore see time pass even in virtual time.
"""

from __future__ import annotations

import abc
import ctypes
import ctypes.util
import errno
import os
import platform
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, Protocol

from pydantic import Field

from drivers.base import Driver, DriverError, DriverParams, TimeSource

PORT_MAX = 0xFFFF
IOPERM_LIMIT = 0x400  # ioperm(2) covers ports below this; iopl(3) is needed above


class PortIOError(DriverError):
    """A port-I/O backend cannot be opened or used; the message says why and what to do."""


class PortPermissionError(PortIOError):
    """The process lacks the permission (CAP_SYS_RAWIO) for port I/O."""


class PortRangeError(PortIOError):
    """An address range is invalid, overlaps another claim, or is used by a kernel driver."""


@dataclass(frozen=True)
class Claim:
    base: int
    length: int
    owner: str

    @property
    def end(self) -> int:
        """Last port of the range (inclusive)."""
        return self.base + self.length - 1

    def overlaps(self, base: int, length: int) -> bool:
        return base <= self.end and self.base <= base + length - 1

    def __str__(self) -> str:
        return f"{self.owner} at 0x{self.base:04x}-0x{self.end:04x}"


def check_range(base: int, length: int, owner: str) -> None:
    """Raise PortRangeError unless ``base..base+length-1`` lies within 0..0xFFFF."""
    if length < 1:
        raise PortRangeError(f"{owner}: port range length {length} (expected >= 1)")
    if base < 0 or base + length - 1 > PORT_MAX:
        raise PortRangeError(
            f"{owner}: port range 0x{base:x}+{length} outside 0x0000-0xffff "
            "(expected an ISA I/O address such as 0x300)"
        )


def parse_ioports(text: str) -> list[tuple[int, int, str]]:
    """Parse ``/proc/ioports`` into (first, last, name); bus windows ('PCI Bus') are skipped.

    Unprivileged readers see every range as 0000-0000; those lines parse to nothing.
    """
    out: list[tuple[int, int, str]] = []
    for line in text.splitlines():
        span, sep, name = line.strip().partition(" : ")
        if not sep or "-" not in span:
            continue
        lo_s, _, hi_s = span.partition("-")
        try:
            lo, hi = int(lo_s, 16), int(hi_s, 16)
        except ValueError:
            continue
        name = name.strip()
        if (lo, hi) == (0, 0) or name.lower().startswith("pci bus"):
            continue
        out.append((lo, hi, name))
    return out


def ioports_conflicts(base: int, length: int, text: str) -> list[str]:
    """Kernel-owned entries of ``/proc/ioports`` text that overlap the range."""
    last = base + length - 1
    return [
        f"0x{lo:04x}-0x{hi:04x} ({name})"
        for lo, hi, name in parse_ioports(text)
        if lo <= last and base <= hi
    ]


class PortIO(abc.ABC):
    """8-bit port I/O with range claims. Subclasses implement ``inb``/``outb``."""

    backend: str = "abstract"

    def __init__(self) -> None:
        self.claims: list[Claim] = []

    @abc.abstractmethod
    def inb(self, port: int) -> int:
        """Read one byte from ``port``."""

    @abc.abstractmethod
    def outb(self, port: int, value: int) -> None:
        """Write the byte ``value`` (0..255) to ``port``."""

    def claim(self, base: int, length: int, owner: str) -> Claim:
        """Reserve ``length`` ports from ``base`` for ``owner``; refuse overlaps."""
        check_range(base, length, owner)
        for other in self.claims:
            if other.overlaps(base, length):
                raise PortRangeError(
                    f"{owner}: ports 0x{base:04x}-0x{base + length - 1:04x} overlap {other} "
                    "(expected distinct base addresses; check the cards' jumpers and config)"
                )
        self._check_os_range(base, length, owner)
        c = Claim(base, length, owner)
        self.claims.append(c)
        return c

    def release(self, claim: Claim) -> None:
        if claim in self.claims:
            self.claims.remove(claim)

    def _check_os_range(self, base: int, length: int, owner: str) -> None:  # noqa: B027
        """Backend-specific: permission and kernel-ownership checks for a new claim."""

    def close(self) -> None:  # noqa: B027
        """Release the backend (idempotent)."""

    def describe(self) -> str:
        return self.backend


def _ioports_check(base: int, length: int, owner: str, path: str) -> None:
    try:
        with open(path, encoding="ascii", errors="replace") as f:
            text = f.read()
    except OSError:
        return  # nothing to check against (not Linux, or hidden): not an error
    hits = ioports_conflicts(base, length, text)
    if hits:
        raise PortRangeError(
            f"{owner}: ports 0x{base:04x}-0x{base + length - 1:04x} are used by a kernel "
            f"driver per {path}: {', '.join(hits)} (expected a free range; unload that "
            "driver or change the card's base address)"
        )


class DevPortIO(PortIO):
    """``/dev/port`` backend: one-byte pread/pwrite at the port offset."""

    backend = "dev_port"

    def __init__(self, path: str = "/dev/port", ioports_path: str | None = "/proc/ioports"):
        super().__init__()
        self.path = path
        self.ioports_path = ioports_path
        self._fd: int | None = None
        try:
            self._fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        except FileNotFoundError:
            raise PortIOError(
                f"port I/O backend dev_port: {path} does not exist (the kernel lacks "
                "CONFIG_DEVPORT, or this is a VM/container without it); use backend "
                "'ioperm' on x86, or 'emulated' to run against the register emulators"
            ) from None
        except PermissionError as exc:
            raise PortPermissionError(
                f"port I/O backend dev_port: cannot open {path}: {exc.strerror}; it needs "
                "CAP_SYS_RAWIO (run as root, or grant the capability to the service, e.g. "
                "AmbientCapabilities=CAP_SYS_RAWIO) and no kernel lockdown"
            ) from None
        except OSError as exc:
            raise PortIOError(f"port I/O backend dev_port: cannot open {path}: {exc}") from None

    def _check_os_range(self, base: int, length: int, owner: str) -> None:
        if self.ioports_path:
            _ioports_check(base, length, owner, self.ioports_path)

    def _fdn(self) -> int:
        if self._fd is None:
            raise PortIOError(f"port I/O backend dev_port: {self.path} is closed")
        return self._fd

    def inb(self, port: int) -> int:
        data = os.pread(self._fdn(), 1, port)
        if len(data) != 1:
            raise PortIOError(f"dev_port: short read at port 0x{port:04x} of {self.path}")
        return data[0]

    def outb(self, port: int, value: int) -> None:
        if os.pwrite(self._fdn(), bytes((value & 0xFF,)), port) != 1:
            raise PortIOError(f"dev_port: short write at port 0x{port:04x} of {self.path}")

    def close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    def describe(self) -> str:
        return f"dev_port ({self.path})"


class _PortioModule(Protocol):
    def inb(self, port: int) -> int: ...
    def outb(self, value: int, port: int) -> None: ...


def _load_portio() -> _PortioModule:
    try:
        import portio  # type: ignore[import-not-found]
    except ImportError:
        raise PortIOError(
            "port I/O backend ioperm needs the PyPI package 'portio' for the in/out "
            "instructions (x86 Linux, builds from source with a C compiler: "
            "'pip install portio'); or use backend 'dev_port'"
        ) from None
    mod: _PortioModule = portio
    return mod


class IopermPortIO(PortIO):
    """``ioperm``/``iopl`` via ctypes for the permission, ``portio`` for inb/outb."""

    backend = "ioperm"

    def __init__(
        self,
        ioports_path: str | None = "/proc/ioports",
        libc: Any = None,
        portio_module: _PortioModule | None = None,
    ) -> None:
        super().__init__()
        self.ioports_path = ioports_path
        machine = platform.machine().lower()
        if portio_module is None and machine not in ("x86_64", "amd64", "i386", "i686", "x86"):
            raise PortIOError(
                f"port I/O backend ioperm works on x86 only (this machine is {machine}); "
                "use backend 'dev_port'"
            )
        self._io = portio_module if portio_module is not None else _load_portio()
        if libc is None:
            name = ctypes.util.find_library("c") or "libc.so.6"
            libc = ctypes.CDLL(name, use_errno=True)
        self._libc = libc
        self._iopl_done = False
        self._granted: list[tuple[int, int]] = []

    def _check_os_range(self, base: int, length: int, owner: str) -> None:
        if self.ioports_path:
            _ioports_check(base, length, owner, self.ioports_path)
        if base + length <= IOPERM_LIMIT:
            rc = self._libc.ioperm(ctypes.c_ulong(base), ctypes.c_ulong(length), ctypes.c_int(1))
            what = f"ioperm(0x{base:x}, {length}, 1)"
        else:
            rc = 0 if self._iopl_done else self._libc.iopl(ctypes.c_int(3))
            what = "iopl(3)"
        if rc != 0:
            err = ctypes.get_errno()
            if err in (errno.EPERM, errno.EACCES):
                raise PortPermissionError(
                    f"{owner}: {what} failed: {os.strerror(err)}; port I/O needs "
                    "CAP_SYS_RAWIO (run as root or grant the capability to the service)"
                )
            raise PortIOError(f"{owner}: {what} failed: {os.strerror(err)}")
        if base + length <= IOPERM_LIMIT:
            self._granted.append((base, length))
        else:
            self._iopl_done = True

    def inb(self, port: int) -> int:
        return int(self._io.inb(port))

    def outb(self, port: int, value: int) -> None:
        self._io.outb(value & 0xFF, port)  # portio's order is (value, port)

    def close(self) -> None:
        for base, length in self._granted:
            self._libc.ioperm(ctypes.c_ulong(base), ctypes.c_ulong(length), ctypes.c_int(0))
        self._granted.clear()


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


class PortIOParams(DriverParams):
    """Which port-I/O backend to use (the ``portio`` section of an ISA driver's params)."""

    backend: Literal["dev_port", "ioperm", "emulated"] = Field(
        "dev_port", description="dev_port (/dev/port), ioperm (needs PyPI portio), emulated"
    )
    dev_port_path: str = Field("/dev/port", min_length=1, description="for backend dev_port")
    check_ioports: bool = Field(True, description="refuse ranges /proc/ioports gives a driver")
    io_cycle_ns: int = Field(1000, ge=1, le=100_000, description="emulated: ns per access")


def open_portio(params: PortIOParams, clock: TimeSource | None = None) -> PortIO:
    """Open the configured backend (an empty EmulatedPortIO for ``emulated``)."""
    ioports = "/proc/ioports" if params.check_ioports else None
    if params.backend == "dev_port":
        return DevPortIO(params.dev_port_path, ioports_path=ioports)
    if params.backend == "ioperm":
        return IopermPortIO(ioports_path=ioports)
    return EmulatedPortIO(clock, io_cycle_ns=params.io_cycle_ns)


class PortIOCard(Protocol):
    """What a card object on a PortIO offers its driver."""

    def close(self) -> None: ...

    def probe(self) -> list[str]: ...

    def status(self) -> dict[str, Any]: ...


class PortIODriver(Driver):
    """Base of the ISA drivers: opens the configured backend (or uses one given by a test),
    lets the subclass map its emulators when the backend is ``emulated``, and releases the
    cards and the backend at close. ``params.portio`` must be a :class:`PortIOParams`."""

    def __init__(
        self,
        params: DriverParams | Mapping[str, Any],
        clock: TimeSource,
        *,
        portio: PortIO | None = None,
    ) -> None:
        super().__init__(params, clock)
        self._given_io = portio
        self.io: PortIO | None = None
        #: the emulated register models by name (empty on real hardware)
        self.emulators: dict[str, Any] = {}

    def _open_io(self) -> PortIO:
        pio: PortIOParams = getattr(self.params, "portio")  # noqa: B009
        io = self._given_io or open_portio(pio, self.clock)
        self.io = io
        if self._given_io is None and isinstance(io, EmulatedPortIO):
            self._map_emulators(io)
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
        params = getattr(self, "params", None)
        pio: PortIOParams | None = getattr(params, "portio", None)
        if pio is None:
            return None
        if pio.backend == "emulated":
            emu = getattr(params, "emulator", None)
            if emu is None or not getattr(emu, "output_latch", None):
                return None
            io = open_portio(pio, self.clock)
            if isinstance(io, EmulatedPortIO):
                self._map_emulators(io)
            return io
        return open_portio(pio.model_copy(update={"check_ioports": False}), self.clock)

    def _cards(self) -> list[PortIOCard]:
        return []

    def _on_close(self) -> None:
        for card in self._cards():
            card.close()
        if self.io is not None and self._given_io is None:
            self.io.close()

    def probe(self) -> list[str]:
        lines = [f"port I/O: {self.io.describe() if self.io else 'not open'}"]
        for card in self._cards():
            lines += card.probe()
        return lines

    def status(self) -> dict[str, Any]:
        st = super().status()
        for card in self._cards():
            st[getattr(card, "role", type(card).__name__)] = card.status()
        if self.emulators:
            st["emulators"] = {
                name: dev.status() if hasattr(dev, "status") else repr(dev)
                for name, dev in self.emulators.items()
            }
        return st
