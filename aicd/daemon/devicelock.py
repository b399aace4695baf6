"""One daemon per device: named locks on the hardware a config drives, taken before the
engine (and so the driver) starts.

Device keys (:func:`device_keys`), from the validated config alone (no driver is built,
nothing is opened):

* port I/O (``pc7166``, ``das08``, ``ecp220-isa``): ``isa-port-0x300-0x307`` per card,
  first and last port of the range the card decodes (``base`` .. ``base + span - 1``;
  the PC7166's span comes from its layout, the DAS08's is 16 ports, as comedi
  reserves). The ``emulated`` backend touches no hardware: no key.
* ``can-servo``: ``can-<interface>-<channel>-node<id>`` (characters outside
  ``[A-Za-z0-9._-]`` become ``_``). The python-can ``virtual`` interface is a bus inside
  one process: no key.
* ``sim`` and any other driver: no key (the sim's only resource is the state directory,
  locked by the supervisor already).

Locks (:class:`DeviceLock`): one file ``<key>.lock`` per key in the lock directory
(``daemon.device_lock_dir``; by default ``/run/lock/aicd`` when it can be created and
written, else ``<temp dir>/aicd-locks``), held with a non-blocking ``flock(LOCK_EX)``
and holding its owner's pid. Port ranges that overlap without being equal conflict
too: while holding the directory's ``.mutex`` (``flock``, only during acquire), every
other held ``isa-port-*.lock`` whose range overlaps one of ours refuses the acquire.
``flock`` locks belong to the open file, so they end with the process (even after
``kill -9``) and two locks in one process conflict like two processes do. Lock files
are never deleted (deleting a lock file races with its next user).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from aicd.config import LoadedConfig

DEFAULT_LOCK_DIR: Final = Path("/run/lock/aicd")
#: ports a DAS08 decodes (drivers/das08.py DAS08_SPAN; a test keeps them equal)
DAS08_PORTS: Final = 16
PORT_IO_DRIVERS: Final = frozenset({"pc7166", "das08", "ecp220-isa"})
_PORT_KEY = re.compile(r"isa-port-0x([0-9a-f]+)-0x([0-9a-f]+)")
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


class DeviceLockError(RuntimeError):
    """A device is in use by another process; the message names the device and its pid."""


def port_key(base: int, span: int) -> str:
    return f"isa-port-0x{base:03x}-0x{base + span - 1:03x}"


def device_keys(loaded: LoadedConfig) -> list[str]:
    """The device keys of a config (see the module docstring), sorted, no duplicates."""
    name = loaded.config.driver.name
    params: Any = loaded.driver_params  # the driver's own validated params model
    keys: list[str] = []
    if name in PORT_IO_DRIVERS:
        portio: Any = getattr(params, "portio", None)
        if portio is not None and portio.backend == "emulated":
            return []
        cards: list[tuple[Any, int | None]] = []
        if name == "pc7166":
            cards.append((params, None))
        elif name == "das08":
            cards.append((params, DAS08_PORTS))
        else:
            cards += [(params.encoder, None), (params.daq, DAS08_PORTS)]
        for card, span in cards:
            keys.append(port_key(int(card.base), int(span if span is not None else card.span)))
    elif name == "can-servo":
        interface = str(params.interface)
        if interface != "virtual":
            channel = str(params.channel)
            node = int(params.node_id)
            keys.append(f"can-{_safe(interface)}-{_safe(channel)}-node{node}")
    return sorted(set(keys))


def _safe(text: str) -> str:
    return _UNSAFE.sub("_", text)


def default_lock_dir() -> Path:
    """``/run/lock/aicd`` if it exists writable or can be made; else the temp dir's."""
    with contextlib.suppress(OSError):
        DEFAULT_LOCK_DIR.mkdir(mode=0o1777, exist_ok=True)
        if os.access(DEFAULT_LOCK_DIR, os.W_OK | os.X_OK):
            return DEFAULT_LOCK_DIR
    return Path(tempfile.gettempdir()) / "aicd-locks"


def _port_range(key: str) -> tuple[int, int] | None:
    m = _PORT_KEY.fullmatch(key)
    return None if m is None else (int(m.group(1), 16), int(m.group(2), 16))


def _holder(path: Path) -> str:
    """'pid N (cmdline)' of the process that wrote its pid into a lock file."""
    try:
        pid = int(path.read_text(encoding="ascii").split()[0])
    except (OSError, ValueError, IndexError, UnicodeDecodeError):
        return "pid unknown"
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
        cmd = raw.replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        cmd = ""
    return f"pid {pid}" + (f" ({cmd[:120]})" if cmd else "")


class DeviceLock:
    """Exclusive locks on the given device keys (see the module docstring)."""

    def __init__(self, keys: list[str], lock_dir: str | Path | None = None) -> None:
        self.keys = sorted(set(keys))
        self.dir = Path(lock_dir) if lock_dir is not None else default_lock_dir()
        self._fds: dict[str, int] = {}

    @property
    def held(self) -> bool:
        return bool(self._fds) or not self.keys

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.lock"

    def acquire(self) -> None:
        """Take every lock or none; raise DeviceLockError naming the device and its pid."""
        if not self.keys or self._fds:
            return
        try:
            self.dir.mkdir(mode=0o1777, parents=True, exist_ok=True)
            mutex = os.open(self.dir / ".mutex", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as exc:
            raise DeviceLockError(
                f"device lock directory {self.dir}: {exc.strerror or exc} "
                "(set daemon.device_lock_dir to a writable directory)"
            ) from None
        try:
            fcntl.flock(mutex, fcntl.LOCK_EX)
            self._check_overlaps()
            for key in self.keys:
                self._fds[key] = self._lock_one(key)
        except BaseException:
            self.release()
            raise
        finally:
            os.close(mutex)  # closing drops the mutex

    def _lock_one(self, key: str) -> int:
        path = self.path(key)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise DeviceLockError(f"device {key}: cannot open {path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise DeviceLockError(f"device {key}: flock {path}: {exc.strerror}") from None
            raise DeviceLockError(
                f"device {key} is in use by another aicd ({_holder(path)}; lock {path}); "
                "one daemon per device"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return fd

    def _check_overlaps(self) -> None:
        """Refuse when a held port-range lock overlaps (but differs from) one of ours."""
        ours = [(k, r) for k in self.keys if (r := _port_range(k)) is not None]
        if not ours:
            return
        for other in sorted(self.dir.glob("isa-port-*.lock")):
            okey = other.name.removesuffix(".lock")
            orange = _port_range(okey)
            if orange is None or okey in self.keys:
                continue
            for key, (lo, hi) in ours:
                if lo <= orange[1] and orange[0] <= hi and self._is_held(other):
                    raise DeviceLockError(
                        f"device {key} overlaps {okey}, in use by another aicd "
                        f"({_holder(other)}; lock {other}); one daemon per device"
                    )

    @staticmethod
    def _is_held(path: Path) -> bool:
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return True
        finally:
            os.close(fd)
        return False

    def release(self) -> None:
        for fd in self._fds.values():
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds.clear()

    def __enter__(self) -> DeviceLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def status(self) -> dict[str, Any]:
        return {"dir": str(self.dir), "keys": self.keys, "held": sorted(self._fds)}


def claim_devices(loaded: LoadedConfig, lock_dir: str | Path | None = None) -> DeviceLock:
    """Lock every device of ``loaded`` (raises DeviceLockError); release() at the end."""
    lock = DeviceLock(device_keys(loaded), lock_dir)
    lock.acquire()
    return lock
