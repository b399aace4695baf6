"""Shared-memory channels between the supervisor and the engine: SPSC, lock-free.

One ``multiprocessing.shared_memory`` segment holds everything (layout below); both
processes map it and build numpy views on it. Every ring has exactly one producer
and one consumer; each index is written by one side only:

* :class:`ByteRing` -- records of bytes (JSON commands in, JSON events out).
  ``head`` (total bytes written, producer-owned) and ``tail`` (total bytes read,
  consumer-owned) are int64 cells that only grow; capacity is a power of two.
  A record is a 4-byte little-endian length then the payload, wrapping at the end.
  Producer: if ``cap - (head - tail) < 4 + n``: full (commands: ``OverflowError``;
  events: dropped and counted) -- else copy the record at ``head mod cap``, *then*
  store ``head += 4 + n``. Consumer: load ``head``; read records up to it; *then*
  store ``tail``. Each index store comes after the data it publishes.
* the sample ring -- rows of :data:`~aicd.engine.api.SAMPLE_COLUMNS` (float64), head,
  tail and a drop counter in the engine's state array (``I_RING_*``); pushed by the
  tick kernel (full: dropped and counted; never blocks), read by :class:`SampleReader`.
* :class:`SeqlockBlock` -- the current map and the engine info (JSON). Writer: ``seq``
  odd, write length and bytes, ``seq`` even. Reader: copy between two loads of an even,
  unchanged ``seq`` (else retry).

Memory order: x86-64 keeps stores in program order and loads in program order (TSO),
and aligned 8-byte numpy stores are single instructions, so "data, then index" is
enough there. Each Python-level store is a separate C call, which the compiler cannot
reorder. On a weakly ordered CPU (aarch64) a fence would be needed between the data
and the index store; this module is for x86-64 lab PCs, and :meth:`SharedChannels.create`
refuses any other CPU (:func:`require_ordered_stores`) rather than risk torn commands.
"""

from __future__ import annotations

import contextlib
import json
import platform
import secrets
import time
from multiprocessing import resource_tracker, shared_memory
from typing import Any

import numpy as np
import numpy.typing as npt

from aicd.engine import kernels as K

_LEN = 4
_ALIGN = 64
_TSO_MACHINES = frozenset({"x86_64", "amd64", "i386", "i686"})


def require_ordered_stores(machine: str | None = None) -> None:
    """Refuse a CPU without x86's store ordering, which the rings' protocol relies on."""
    m = platform.machine() if machine is None else machine
    if m.lower() not in _TSO_MACHINES:
        raise RuntimeError(
            f"the engine's shared-memory channels need x86 store ordering (TSO); this CPU is "
            f"{m!r}: expected one of {sorted(_TSO_MACHINES)} (a weakly ordered CPU needs "
            "fences between each ring's data and index stores, not implemented)"
        )


def _align(n: int) -> int:
    return (n + _ALIGN - 1) // _ALIGN * _ALIGN


class ByteRing:
    """SPSC ring of byte records on ``hdr`` (int64[2]: head, tail, drops) and ``data``."""

    def __init__(self, hdr: npt.NDArray[np.int64], data: npt.NDArray[np.uint8]) -> None:
        cap = int(data.shape[0])
        if cap & (cap - 1) or cap < 64:
            raise ValueError(f"ByteRing capacity must be a power of two >= 64, got {cap}")
        self.hdr = hdr
        self.data = data
        self.cap = cap
        self._mask = cap - 1

    # -- producer ----------------------------------------------------------------
    def push(self, payload: bytes) -> bool:
        """Append one record; False (nothing written) when it does not fit."""
        n = len(payload)
        need = _LEN + n
        if need > self.cap:
            raise ValueError(f"record of {n} bytes exceeds the ring ({self.cap} bytes)")
        head = int(self.hdr[0])
        if self.cap - (head - int(self.hdr[1])) < need:
            self.hdr[2] += 1
            return False
        self._copy_in(head, n.to_bytes(_LEN, "little") + payload)
        self.hdr[0] = head + need  # publish after the data
        return True

    def _copy_in(self, pos: int, blob: bytes) -> None:
        i = pos & self._mask
        first = min(len(blob), self.cap - i)
        buf = np.frombuffer(blob, dtype=np.uint8)
        self.data[i : i + first] = buf[:first]
        if first < len(blob):
            self.data[: len(blob) - first] = buf[first:]

    # -- consumer ----------------------------------------------------------------
    def pending(self) -> bool:
        return bool(self.hdr[0] != self.hdr[1])

    def pop_all(self, max_records: int = 1 << 30) -> list[bytes]:
        head = int(self.hdr[0])
        tail = int(self.hdr[1])
        out: list[bytes] = []
        while tail < head and len(out) < max_records:
            n = int.from_bytes(self._copy_out(tail, _LEN), "little")
            out.append(self._copy_out(tail + _LEN, n))
            tail += _LEN + n
        self.hdr[1] = tail  # release after the data was copied
        return out

    def _copy_out(self, pos: int, n: int) -> bytes:
        i = pos & self._mask
        first = min(n, self.cap - i)
        if first == n:
            return self.data[i : i + n].tobytes()
        return self.data[i:].tobytes() + self.data[: n - first].tobytes()

    @property
    def drops(self) -> int:
        return int(self.hdr[2])


class SeqlockBlock:
    """A single-writer JSON document readable at any time (seqlock)."""

    def __init__(self, hdr: npt.NDArray[np.int64], data: npt.NDArray[np.uint8]) -> None:
        self.hdr = hdr  # seq, length
        self.data = data

    def write(self, doc: Any) -> None:
        blob = json.dumps(doc, separators=(",", ":")).encode()
        if len(blob) > self.data.shape[0]:
            raise ValueError(f"document of {len(blob)} bytes exceeds {self.data.shape[0]}")
        self.hdr[0] += 1  # odd: writing
        self.data[: len(blob)] = np.frombuffer(blob, dtype=np.uint8)
        self.hdr[1] = len(blob)
        self.hdr[0] += 1  # even: stable

    def read(self, timeout_s: float = 1.0) -> Any:
        deadline = time.monotonic() + timeout_s
        tries = 0
        while True:
            s1 = int(self.hdr[0])
            if not s1 & 1:
                n = int(self.hdr[1])
                blob = self.data[:n].tobytes()
                if int(self.hdr[0]) == s1:
                    return None if n == 0 else json.loads(blob)
            tries += 1
            if tries % 64 == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError("seqlock block kept changing while being read")
                time.sleep(0)  # let the writer finish


class SampleReader:
    """Consumer of the sample ring that the tick kernel fills."""

    def __init__(self, si: npt.NDArray[np.int64], ring: npt.NDArray[np.float64]) -> None:
        self.si = si
        self.ring = ring
        self.cap = int(ring.shape[0])

    def read(self, max_samples: int = 100_000) -> npt.NDArray[np.float64]:
        head = int(self.si[K.I_RING_HEAD])
        tail = int(self.si[K.I_RING_TAIL])
        n = min(head - tail, max_samples)
        if n <= 0:
            return np.empty((0, K.SAMPLE_WIDTH), dtype=np.float64)
        idx = (np.arange(tail, tail + n) & (self.cap - 1)).astype(np.intp)
        out = self.ring[idx].copy()
        self.si[K.I_RING_TAIL] = tail + n
        return out

    @property
    def drops(self) -> int:
        return int(self.si[K.I_RING_DROPS])


class Channels:
    """All engine <-> supervisor shared state, on one buffer (shared memory or local).

    Layout (each region 64-byte aligned): si (engine int64 state), sf (float64 state),
    sample ring (float64 [n, 6]), command ring header + bytes, event ring header +
    bytes, map seqlock header + bytes, info seqlock header + bytes.
    """

    MAP_BYTES = 1 << 16
    INFO_BYTES = 1 << 16

    def __init__(self, buf: memoryview | bytearray, sizes: dict[str, int]) -> None:
        self.sizes = dict(sizes)
        off = 0

        def take(nbytes: int) -> tuple[int, int]:
            nonlocal off
            start = off
            off = _align(off + nbytes)
            return start, nbytes

        def view(dtype: Any, count: int) -> Any:
            start, _nbytes = take(np.dtype(dtype).itemsize * count)
            return np.frombuffer(buf, dtype=dtype, count=count, offset=start)

        self.si: npt.NDArray[np.int64] = view(np.int64, K.SI_SIZE)
        self.sf: npt.NDArray[np.float64] = view(np.float64, K.SF_SIZE)
        ns = sizes["samples"]
        self.ring: npt.NDArray[np.float64] = view(np.float64, ns * K.SAMPLE_WIDTH).reshape(
            ns, K.SAMPLE_WIDTH
        )
        self.commands = ByteRing(view(np.int64, 4), view(np.uint8, sizes["command_bytes"]))
        self.events = ByteRing(view(np.int64, 4), view(np.uint8, sizes["event_bytes"]))
        self.map = SeqlockBlock(view(np.int64, 2), view(np.uint8, self.MAP_BYTES))
        self.info = SeqlockBlock(view(np.int64, 2), view(np.uint8, self.INFO_BYTES))
        self.samples = SampleReader(self.si, self.ring)
        self.nbytes = off

    @classmethod
    def size_for(cls, sizes: dict[str, int]) -> int:
        probe = Channels(bytearray(cls._raw_size(sizes)), sizes)
        return probe.nbytes

    @staticmethod
    def _raw_size(sizes: dict[str, int]) -> int:
        return (
            (K.SI_SIZE + K.SF_SIZE + sizes["samples"] * K.SAMPLE_WIDTH + 12) * 8
            + sizes["command_bytes"]
            + sizes["event_bytes"]
            + Channels.MAP_BYTES
            + Channels.INFO_BYTES
            + 16 * _ALIGN
        )

    @classmethod
    def local(cls, sizes: dict[str, int]) -> Channels:
        """Channels on private memory (the in-process, virtual-time engine)."""
        ch = Channels(bytearray(cls._raw_size(sizes)), sizes)
        ch.si[K.I_RING_CAP] = sizes["samples"]
        return ch


def sizes_from_config(engine_cfg: Any) -> dict[str, int]:
    return {
        "samples": int(engine_cfg.sample_ring_samples),
        "command_bytes": int(engine_cfg.command_ring_bytes),
        "event_bytes": int(engine_cfg.event_ring_bytes),
    }


class _Shm(shared_memory.SharedMemory):
    """SharedMemory whose finaliser stays quiet while numpy views still exist."""

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()


class SharedChannels:
    """:class:`Channels` on a named shared-memory segment (owner creates, engine attaches)."""

    def __init__(self, shm: shared_memory.SharedMemory, sizes: dict[str, int], owner: bool):
        self.shm = shm
        self.owner = owner
        buf = shm.buf
        assert buf is not None
        self.channels: Channels | None = Channels(buf, sizes)

    @classmethod
    def create(cls, sizes: dict[str, int]) -> SharedChannels:
        require_ordered_stores()
        name = "aicd-" + secrets.token_hex(6)
        shm = _Shm(name=name, create=True, size=Channels._raw_size(sizes))
        sc = cls(shm, sizes, owner=True)
        assert sc.channels is not None
        sc.channels.si[:] = 0
        sc.channels.si[K.I_RING_CAP] = sizes["samples"]
        return sc

    @classmethod
    def attach(cls, name: str, sizes: dict[str, int]) -> SharedChannels:
        # Python 3.11's SharedMemory registers every attach with the resource tracker,
        # which would unlink the owner's segment when this process exits: do not track.
        register = resource_tracker.register
        resource_tracker.register = lambda *a, **k: None
        try:
            shm = _Shm(name=name, create=False)
        finally:
            resource_tracker.register = register
        return cls(shm, sizes, owner=False)

    @property
    def name(self) -> str:
        return self.shm.name

    def close(self) -> None:
        # numpy views must go before the buffer can be released
        self.channels = None
        with contextlib.suppress(BufferError):
            self.shm.close()
        if self.owner:
            with contextlib.suppress(FileNotFoundError):
                self.shm.unlink()
