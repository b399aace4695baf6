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
    ``emulated``  dispatches address ranges to register models (see ``drivers/emulators``):
                  :class:`drivers.emulators.bus.EmulatedPortIO`. An unmapped port reads
                  0xFF, as a floating ISA bus does; each access advances an emulated bus
                  clock by ``io_cycle_ns``, never behind the engine's clock.
"""

from __future__ import annotations

import abc
import ctypes
import ctypes.util
import errno
import importlib
import os
import platform
from dataclasses import dataclass
from typing import Any, Literal, Protocol, cast

from pydantic import Field

from drivers.base import DriverError, DriverParams

# Backend selection from config (``open_portio``) and the ISA drivers' base class live in
# drivers/isa_driver.py; the ``emulated`` backend in drivers/emulators/bus.py.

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
        mod = cast(_PortioModule, importlib.import_module("portio"))  # untyped C extension
    except ImportError:
        raise PortIOError(
            "port I/O backend ioperm needs the PyPI package 'portio' for the in/out "
            "instructions (x86 Linux, builds from source with a C compiler: "
            "'pip install portio'); or use backend 'dev_port'"
        ) from None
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


class PortIOParams(DriverParams):
    """Which port-I/O backend to use (the ``portio`` section of an ISA driver's params)."""

    backend: Literal["dev_port", "ioperm", "emulated"] = Field(
        "dev_port", description="dev_port (/dev/port), ioperm (needs PyPI portio), emulated"
    )
    dev_port_path: str = Field("/dev/port", min_length=1, description="for backend dev_port")
    check_ioports: bool = Field(True, description="refuse ranges /proc/ioports gives a driver")
    io_cycle_ns: int = Field(1000, ge=1, le=100_000, description="emulated: ns per access")
