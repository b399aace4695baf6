"""Recording: the 10 kS/s sample stream to HDF5 and the event records to JSONL.

One recording = two files in the record directory, named after the recording:

* ``<name>.h5``: dataset ``samples`` (float64, shape ``(n, 6)``, columns
  :data:`aicd.engine.api.SAMPLE_COLUMNS`, chunked ``(chunk_rows, 6)``, extended as data
  comes); attributes ``columns``, ``config`` (the running config as JSON), ``map_start``
  and ``map_end`` (the AIC map as JSON, ``"null"`` if none), ``started_at``/``stopped_at``
  (UTC ISO 8601), ``samples_written``, ``samples_dropped``, ``events_dropped``.
* ``<name>.events.jsonl``: one JSON object per engine event (pulse records, settle
  ``done`` events, faults, state changes), each with ``t_wall_s`` (UNIX time it was read).

Nothing the caller does can block on the disk: :meth:`Recorder.add_samples` and
:meth:`Recorder.add_event` only ``put_nowait`` onto a bounded queue drained by one writer
thread; when the queue is full the data is dropped and counted (reported in ``status``).
The writer gathers sample blocks and appends them in blocks of ``BLOCK_ROWS`` rows (or
every ``FLUSH_S``), flushing both files as often.
"""

from __future__ import annotations

import contextlib
import json
import queue
import re
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any, Final

import numpy as np

from aicd.engine.api import SAMPLE_COLUMNS

NAME_PATTERN: Final = r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}"
_NAME_RE = re.compile(NAME_PATTERN)
#: samples are appended to the HDF5 file in blocks of at least this many rows ...
BLOCK_ROWS: Final = 8192
#: ... or at least this often (s); files are flushed as often
FLUSH_S: Final = 0.5


class RecordError(RuntimeError):
    """A recording could not be started (the message says why); nothing changed."""


class _Recording:
    def __init__(
        self, h5_path: Path | None, events_path: Path | None, config_json: str, map_json: str
    ) -> None:
        import h5py

        self.h5_path = h5_path
        self.events_path = events_path
        self.h5: Any = None
        self.dset: Any = None
        self.events: IO[str] | None = None
        self.samples_written = 0
        self.events_written = 0
        if h5_path is not None:
            self.h5 = h5py.File(h5_path, "x")
            ncol = len(SAMPLE_COLUMNS)
            self.dset = self.h5.create_dataset(
                "samples",
                shape=(0, ncol),
                maxshape=(None, ncol),
                dtype="f8",
                chunks=(BLOCK_ROWS, ncol),
            )
            self.h5.attrs["columns"] = json.dumps(list(SAMPLE_COLUMNS))
            self.h5.attrs["config"] = config_json
            self.h5.attrs["map_start"] = map_json
            self.h5.attrs["started_at"] = datetime.now(UTC).isoformat()
        if events_path is not None:
            self.events = open(events_path, "x", encoding="utf-8")  # noqa: SIM115

    def write_samples(self, arr: np.ndarray) -> None:
        if self.dset is None:
            return
        n = self.dset.shape[0]
        self.dset.resize(n + arr.shape[0], axis=0)
        self.dset[n:] = arr
        self.samples_written += arr.shape[0]

    def write_event(self, line: str) -> None:
        if self.events is not None:
            self.events.write(line)
            self.events_written += 1

    def flush(self) -> None:
        if self.h5 is not None:
            self.h5.flush()
        if self.events is not None:
            self.events.flush()

    def close(self, map_json: str, dropped: tuple[int, int]) -> None:
        if self.h5 is not None:
            self.h5.attrs["map_end"] = map_json
            self.h5.attrs["stopped_at"] = datetime.now(UTC).isoformat()
            self.h5.attrs["samples_written"] = self.samples_written
            self.h5.attrs["samples_dropped"] = dropped[0]
            self.h5.attrs["events_dropped"] = dropped[1]
            self.h5.close()
        if self.events is not None:
            self.events.close()


class Recorder:
    """At most one recording at a time, written by a background thread."""

    def __init__(self, record_dir: str | Path, queue_chunks: int = 256) -> None:
        self.dir = Path(record_dir)
        self.queue_chunks = queue_chunks
        self._q: queue.Queue[Any] = queue.Queue(maxsize=queue_chunks)
        self._thread: threading.Thread | None = None
        self._rec: _Recording | None = None
        self.name: str | None = None
        self.samples_dropped = 0
        self.events_dropped = 0
        self.samples_queued = 0
        self.error: str | None = None
        self._last: dict[str, Any] | None = None

    @property
    def active(self) -> bool:
        return self._thread is not None

    def start(
        self,
        name: str | None,
        config_json: str,
        map_json: str,
        samples: bool = True,
        events: bool = True,
    ) -> dict[str, Any]:
        if self.active:
            raise RecordError(f"recording {self.name!r} is already running (record.stop first)")
        if name is None:
            name = "rec-" + datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        if not _NAME_RE.fullmatch(name):
            raise RecordError(f"name {name!r}: expected {NAME_PATTERN}")
        if not (samples or events):
            raise RecordError("nothing to record (samples and events both false)")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordError(f"cannot create {self.dir}: {exc.strerror or exc}") from None
        h5 = self.dir / f"{name}.h5" if samples else None
        ev = self.dir / f"{name}.events.jsonl" if events else None
        for p in (h5, ev):
            if p is not None and p.exists():
                raise RecordError(f"{p} exists already (choose another name)")
        try:
            self._rec = _Recording(h5, ev, config_json, map_json)
        except (OSError, ValueError) as exc:
            raise RecordError(f"cannot create recording {name!r}: {exc}") from None
        self.name = name
        self.samples_dropped = self.events_dropped = self.samples_queued = 0
        self.error = None
        self._q = queue.Queue(maxsize=self.queue_chunks)
        self._thread = threading.Thread(target=self._writer, name="aicd-recorder", daemon=True)
        self._thread.start()
        return {
            "name": name,
            "samples_file": str(h5) if h5 else None,
            "events_file": str(ev) if ev else None,
        }

    def add_samples(self, arr: np.ndarray) -> None:
        """Queue a block of samples (never blocks; a full queue drops and counts them)."""
        if self._thread is None or arr.size == 0:
            return
        try:
            self._q.put_nowait(("s", np.array(arr, dtype=np.float64, copy=True)))
            self.samples_queued += arr.shape[0]
        except queue.Full:
            self.samples_dropped += arr.shape[0]

    def add_event(self, event: dict[str, Any]) -> None:
        if self._thread is None:
            return
        from aicd.daemon.rpc import to_jsonable

        line = json.dumps({**to_jsonable(event), "t_wall_s": time.time()}, allow_nan=False)
        try:
            self._q.put_nowait(("e", line + "\n"))
        except queue.Full:
            self.events_dropped += 1

    def stop(self, map_json: str, timeout_s: float = 30.0) -> dict[str, Any]:
        """End the recording (blocks until the writer has closed the files: call it from
        a worker thread in async code)."""
        thread = self._thread
        if thread is None or self._rec is None:
            raise RecordError("no recording is running")
        self._q.put(("stop", map_json))  # blocking put: the writer is draining
        thread.join(timeout_s)
        rec = self._rec
        summary = {
            "name": self.name,
            "samples_file": str(rec.h5_path) if rec.h5_path else None,
            "events_file": str(rec.events_path) if rec.events_path else None,
            "samples_written": rec.samples_written,
            "events_written": rec.events_written,
            "samples_dropped": self.samples_dropped,
            "events_dropped": self.events_dropped,
            "error": self.error,
        }
        self._thread = None
        self._rec = None
        self._last = summary
        self.name = None
        return summary

    def _writer(self) -> None:
        """Drain the queue; samples are gathered and appended in blocks of at least
        ``BLOCK_ROWS`` rows (or every ``FLUSH_S``), so HDF5 sees few large writes."""
        rec = self._rec
        assert rec is not None
        pending: list[np.ndarray] = []
        rows = 0
        last_flush = time.monotonic()
        while True:
            try:
                item = self._q.get(timeout=FLUSH_S)
            except queue.Empty:
                item = ("tick",)
            kind = item[0]
            try:
                if kind == "s":
                    pending.append(item[1])
                    rows += item[1].shape[0]
                elif kind == "e" and self.error is None:
                    rec.write_event(item[1])
                due = time.monotonic() - last_flush >= FLUSH_S
                if pending and (rows >= BLOCK_ROWS or due or kind == "stop"):
                    block = np.concatenate(pending)
                    pending, rows = [], 0
                    if self.error is None:
                        rec.write_samples(block)
                if due:
                    rec.flush()
                    last_flush = time.monotonic()
                if kind == "stop":
                    rec.close(item[1], (self.samples_dropped, self.events_dropped))
                    return
            except Exception as exc:  # disk full, ...: keep draining, report, never stall
                pending, rows = [], 0
                if self.error is None:
                    self.error = f"{type(exc).__name__}: {exc}"
                if kind == "stop":
                    with contextlib.suppress(Exception):
                        rec.close(item[1], (self.samples_dropped, self.events_dropped))
                    return

    def status(self) -> dict[str, Any]:
        return {
            "active": self.active,
            "name": self.name,
            "dir": str(self.dir),
            "queue": self._q.qsize() if self.active else 0,
            "samples_queued": self.samples_queued,
            "samples_written": self._rec.samples_written if self._rec else 0,
            "samples_dropped": self.samples_dropped,
            "events_dropped": self.events_dropped,
            "error": self.error,
            "last": self._last,
        }
