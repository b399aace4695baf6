"""An output latch: the last value a simulated or emulated actuator was told to hold,
kept in shared memory so that it outlives the process that wrote it.

A real DAC or drive keeps its output when the process that wrote it dies; an emulator
that lives inside the engine process would die with it and hide exactly the failure
the supervisor's safe stop is for. With a latch, the simulated actuator behaves as the
hardware does: the value stays until some process writes another, and any process that
opens the same key reads it (the supervisor's safe stop, ``aicd safe-stop``, a test).

Layout of ``/dev/shm/aicd-latch-<key>`` (16 bytes, native order): ``float64`` value
(effort, -1..1: the output in force), ``uint64`` writes (how many times it was set).
The value is written with one aligned 8-byte store, so a reader sees the old or the
new value, never a mix.
"""

from __future__ import annotations

import mmap
import os
import re
import struct
from pathlib import Path

_SHM = Path("/dev/shm")
_KEY = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_SIZE = 16


def latch_path(key: str) -> Path:
    if not _KEY.fullmatch(key):
        raise ValueError(
            f"latch key {key!r}: expected 1-64 characters of letters, digits, '_', '.', '-'"
        )
    return _SHM / f"aicd-latch-{key}"


class OutputLatch:
    """One latch, opened (created at 0.0 if absent) by key."""

    def __init__(self, key: str) -> None:
        self.key = key
        self.path = latch_path(key)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            if os.fstat(fd).st_size < _SIZE:
                os.ftruncate(fd, _SIZE)
            self._mm = mmap.mmap(fd, _SIZE)
        finally:
            os.close(fd)

    def set(self, value: float) -> None:
        writes = struct.unpack_from("=Q", self._mm, 8)[0]
        struct.pack_into("=d", self._mm, 0, float(value))
        struct.pack_into("=Q", self._mm, 8, writes + 1)

    def get(self) -> float:
        return float(struct.unpack_from("=d", self._mm, 0)[0])

    @property
    def writes(self) -> int:
        return int(struct.unpack_from("=Q", self._mm, 8)[0])

    @property
    def closed(self) -> bool:
        return bool(self._mm.closed)

    def close(self) -> None:
        if not self._mm.closed:
            self._mm.close()

    def unlink(self) -> None:
        """Remove the latch file (tests clean up; a daemon leaves it, as hardware stays)."""
        self.close()
        self.path.unlink(missing_ok=True)
