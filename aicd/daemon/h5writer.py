"""The HDF5 sample writer: a child process of the recorder (``python -m
aicd.daemon.h5writer PATH``), so that libhdf5 never runs inside the supervisor.

Why a process: after a failed write (``ENOSPC`` on a full disk, ``EIO``) libhdf5 2.0
cannot tear the file down. ``close()`` fails with "Can't decrement id ref count", and the
next touch of the file's ids (garbage collection, interpreter exit) is a segmentation
fault, in any thread. In a child, the crash (if any) is the child's. The recorder
reports it, counts the lost samples as dropped, and the supervisor stays up.

Protocol. stdin carries frames ``<kind:1 byte><length:u32 LE><payload>``:

* ``H`` (first, once): JSON ``{"columns", "config", "map_start", "started_at"}`` (each
  a string, stored as is); the writer
  creates ``PATH`` (it replaces the recorder's empty placeholder) with dataset
  ``samples`` (float64, ``(0, ncol)``, chunks ``(chunk_rows, ncol)``, unlimited rows)
  and those attributes;
* ``S``: a block of samples, float64 little-endian, row-major, ``ncol`` columns: the
  dataset is extended by the block and the file flushed;
* ``X``: JSON ``{"map_end", "samples_dropped", "events_dropped"}``: attributes written,
  the file closed, and the writer exits. EOF without ``X`` (the supervisor died) closes
  the file the same way.

stdout carries one JSON line per change: ``{"ready": true}`` after ``H``,
``{"written": n}`` after each block, ``{"error": "...", "written": n}`` on the first
error (nothing more is written to the file after it; later ``S`` frames are read and
discarded), and ``{"end": true, "written": n, "closed": bool}`` last. The writer then
leaves with ``os._exit`` so that no HDF5 teardown runs on a file that failed.
SIGINT and SIGTERM are ignored: the recorder ends the writer (a terminal's Ctrl-C
reaches the whole process group, and the supervisor must close the file first).
"""

from __future__ import annotations

import json
import os
import signal
import struct
import sys
from datetime import UTC, datetime
from typing import IO, Any, Final

FRAME: Final = struct.Struct("<cI")
HEADER: Final = b"H"
SAMPLES: Final = b"S"
STOP: Final = b"X"


def frame(kind: bytes, payload: bytes) -> bytes:
    return FRAME.pack(kind, len(payload)) + payload


def _read_exact(stream: IO[bytes], n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        chunk = stream.read(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def read_frame(stream: IO[bytes]) -> tuple[bytes, bytes] | None:
    """The next frame, or None at EOF (a torn frame counts as EOF)."""
    head = _read_exact(stream, FRAME.size)
    if head is None:
        return None
    kind, length = FRAME.unpack(head)
    payload = _read_exact(stream, length)
    return None if payload is None else (kind, payload)


class _Writer:
    def __init__(self, path: str, out: IO[str], ncol: int, chunk_rows: int) -> None:
        self.path = path
        self.out = out
        self.ncol = ncol
        self.chunk_rows = chunk_rows
        self.h5: Any = None
        self.dset: Any = None
        self.written = 0
        self.failed = False

    def say(self, **message: Any) -> None:
        self.out.write(json.dumps(message) + "\n")
        self.out.flush()

    def fail(self, exc: BaseException) -> None:
        self.failed = True
        self.say(error=f"{type(exc).__name__}: {exc}", written=self.written)

    def open(self, header: dict[str, Any]) -> None:
        import h5py

        self.h5 = h5py.File(self.path, "w")
        self.dset = self.h5.create_dataset(
            "samples",
            shape=(0, self.ncol),
            maxshape=(None, self.ncol),
            dtype="f8",
            chunks=(self.chunk_rows, self.ncol),
        )
        self.h5.attrs["columns"] = header["columns"]
        self.h5.attrs["config"] = header["config"]
        self.h5.attrs["map_start"] = header["map_start"]
        self.h5.attrs["started_at"] = header["started_at"]
        self.h5.flush()

    def append(self, payload: bytes) -> None:
        import numpy as np

        block = np.frombuffer(payload, dtype="<f8").reshape(-1, self.ncol)
        n = self.dset.shape[0]
        self.dset.resize(n + block.shape[0], axis=0)
        self.dset[n:] = block
        self.h5.flush()
        self.written += block.shape[0]

    def close(self, stop: dict[str, Any]) -> None:
        self.h5.attrs["map_end"] = stop.get("map_end", "null")
        self.h5.attrs["stopped_at"] = datetime.now(UTC).isoformat()
        self.h5.attrs["samples_written"] = self.written
        self.h5.attrs["samples_dropped"] = int(stop.get("samples_dropped", 0))
        self.h5.attrs["events_dropped"] = int(stop.get("events_dropped", 0))
        self.h5.close()


def serve(path: str, inp: IO[bytes], out: IO[str], ncol: int, chunk_rows: int) -> bool:
    """Run the protocol; True if the file was closed cleanly."""
    w = _Writer(path, out, ncol, chunk_rows)
    first = read_frame(inp)
    if first is None or first[0] != HEADER:
        w.say(error="no header frame", written=0)
        return False
    try:
        w.open(json.loads(first[1]))
    except Exception as exc:
        w.fail(exc)
    else:
        w.say(ready=True)
    stop: dict[str, Any] = {}
    while (item := read_frame(inp)) is not None:
        kind, payload = item
        if kind == STOP:
            stop = json.loads(payload)
            break
        if kind == SAMPLES and not w.failed:
            try:
                w.append(payload)
            except Exception as exc:
                w.fail(exc)
            else:
                w.say(written=w.written)
    closed = False
    if not w.failed:
        try:
            w.close(stop)
            closed = True
        except Exception as exc:
            w.fail(exc)
    w.say(end=True, written=w.written, closed=closed)
    return closed


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    path, ncol, chunk_rows = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    closed = serve(path, sys.stdin.buffer, sys.stdout, ncol, chunk_rows)
    sys.stdout.flush()
    os._exit(0 if closed else 1)  # no HDF5 teardown (see the module docstring)


if __name__ == "__main__":
    main()
