"""Recording: the 10 kS/s sample stream to HDF5 and the event records to JSONL.

One recording = two files in the record directory, named after the recording:

* ``<name>.h5``: dataset ``samples`` (float64, shape ``(n, 6)``, columns
  :data:`aicd.engine.api.SAMPLE_COLUMNS`, chunked ``(BLOCK_ROWS, 6)``, extended as data
  comes); attributes ``columns``, ``config`` (the running config as JSON), ``map_start``
  and ``map_end`` (the AIC map as JSON, ``"null"`` if none), ``started_at``/``stopped_at``
  (UTC ISO 8601), ``samples_written``, ``samples_dropped``, ``events_dropped``.
* ``<name>.events.jsonl``: one JSON object per engine event (pulse records, settle
  ``done`` events, faults, state changes), each with ``t_wall_s`` (UNIX time it was read).

Nothing the caller does can block on the disk: :meth:`Recorder.add_samples` and
:meth:`Recorder.add_event` only ``put_nowait`` onto a bounded queue drained by one writer
thread; when the queue is full the data is dropped and counted (reported in ``status``).
The writer thread gathers sample blocks of at least ``BLOCK_ROWS`` rows (or every
``FLUSH_S``) and hands them to the HDF5 writer, a child process
(:mod:`aicd.daemon.h5writer`: libhdf5 crashes the process that holds a file whose write
failed, so it never runs in the supervisor); it writes the events file itself, flushed
every ``FLUSH_S``.

Failing soft: on the first error (the HDF5 writer reports one, or ends, or an OS error
on the events file: a full disk, EIO, ...) writing stops for both files. ``status()``
shows ``error``; every sample from then on (queued, sent but not confirmed written, or
still arriving) is counted in ``samples_dropped``, every event in ``events_dropped``;
``stop()`` still returns its summary. The files keep what was written before.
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
from typing import Any, Final

import numpy as np

from aicd.daemon import h5writer
from aicd.daemon.recording import WRITER_EXIT_S, Recording
from aicd.engine.api import SAMPLE_COLUMNS

NAME_PATTERN: Final = r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}"
_NAME_RE = re.compile(NAME_PATTERN)
#: samples are appended to the HDF5 file in blocks of at least this many rows ...
BLOCK_ROWS: Final = 8192
#: ... or at least this often (s); files are flushed as often
FLUSH_S: Final = 0.5


class RecordError(RuntimeError):
    """A recording could not be started (the message says why); nothing changed."""


class Recorder:
    """At most one recording at a time, written by a background thread."""

    def __init__(self, record_dir: str | Path, queue_chunks: int = 256) -> None:
        self.dir = Path(record_dir)
        self.queue_chunks = queue_chunks
        self._q: queue.Queue[Any] = queue.Queue(maxsize=queue_chunks)
        self._thread: threading.Thread | None = None
        self._rec: Recording | None = None
        self.name: str | None = None
        self.samples_dropped = 0
        self.events_dropped = 0
        self.samples_queued = 0
        self.error: str | None = None
        self.error_at: str | None = None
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
            self._rec = Recording(h5, ev, len(SAMPLE_COLUMNS), BLOCK_ROWS)
        except OSError as exc:
            raise RecordError(f"cannot create recording {name!r}: {exc}") from None
        header = {
            "columns": json.dumps(list(SAMPLE_COLUMNS)),
            "config": config_json,
            "map_start": map_json,
            "started_at": datetime.now(UTC).isoformat(),
        }
        self.name = name
        self.samples_dropped = self.events_dropped = self.samples_queued = 0
        self.error = self.error_at = None
        self._q = queue.Queue(maxsize=self.queue_chunks)
        self._thread = threading.Thread(
            target=self._writer, args=(header,), name="aicd-recorder", daemon=True
        )
        self._thread.start()
        return {
            "name": name,
            "samples_file": str(h5) if h5 else None,
            "events_file": str(ev) if ev else None,
        }

    def add_samples(self, arr: np.ndarray) -> None:
        """Queue a block of samples (never blocks; a full queue drops and counts them)."""
        rec = self._rec
        if self._thread is None or rec is None or rec.proc is None or arr.size == 0:
            return  # not recording samples
        if self.error is not None:
            self.samples_dropped += arr.shape[0]
            return
        try:
            self._q.put_nowait(("s", np.array(arr, dtype="<f8", order="C", copy=True)))
            self.samples_queued += arr.shape[0]
        except queue.Full:
            self.samples_dropped += arr.shape[0]

    def add_event(self, event: dict[str, Any]) -> None:
        if self._thread is None:
            return
        if self.error is not None:
            self.events_dropped += 1
            return
        from aicd.daemon.rpc import to_jsonable

        line = json.dumps({**to_jsonable(event), "t_wall_s": time.time()}, allow_nan=False)
        try:
            self._q.put_nowait(("e", line + "\n"))
        except queue.Full:
            self.events_dropped += 1

    def stop(self, map_json: str, timeout_s: float = WRITER_EXIT_S + 10) -> dict[str, Any]:
        """End the recording (blocks until the files are closed: call it from a worker
        thread in async code)."""
        thread = self._thread
        rec = self._rec
        if thread is None or rec is None:
            raise RecordError("no recording is running")
        stop_item = ("stop", map_json)
        with contextlib.suppress(queue.Full):
            self._q.put(stop_item, timeout=timeout_s)  # the writer is draining
            thread.join(timeout_s)
        if thread.is_alive():  # stuck on a stalled writer: kill it, the thread then drains
            self._fail(
                f"the recorder's writer was stuck for {timeout_s:g} s (a stalled disk?); "
                "the HDF5 writer process was killed"
            )
            rec.kill_writer()
            with contextlib.suppress(queue.Full):
                self._q.put(stop_item, timeout=5.0)
            thread.join(5.0)
        summary = {
            "name": self.name,
            "samples_file": str(rec.h5_path) if rec.h5_path else None,
            "events_file": str(rec.events_path) if rec.events_path else None,
            "samples_written": rec.samples_written,
            "events_written": rec.events_written,
            "samples_dropped": self._samples_dropped(),
            "events_dropped": self.events_dropped,
            "error": self.error,
        }
        self._thread = None
        self._rec = None
        self._last = summary
        self.name = None
        return summary

    def _fail(self, message: str) -> None:
        if self.error is None:
            self.error = message
            self.error_at = datetime.now(UTC).isoformat()

    def _samples_dropped(self) -> int:
        """Dropped here, plus (after an error) what the writer got but did not write."""
        rec = self._rec
        unwritten = 0
        if rec is not None and self.error is not None:
            unwritten = max(0, rec.samples_sent - rec.samples_written)
        return self.samples_dropped + unwritten

    def _take(self, msgs: list[dict[str, Any]]) -> None:
        for msg in msgs:
            if isinstance(msg.get("error"), str):
                self._fail(f"HDF5: {msg['error']}")
        rec = self._rec
        if rec is not None and rec.writer_exited and not rec.ended and self.error is None:
            self._fail(f"the HDF5 writer process ended early ({rec.exit_reason()})")

    def _writer(self, header: dict[str, str]) -> None:
        """Drain the queue; samples go to the HDF5 writer in blocks of at least
        ``BLOCK_ROWS`` rows (or every ``FLUSH_S``), so HDF5 sees few large writes."""
        rec = self._rec
        assert rec is not None
        pending: list[np.ndarray] = []
        rows = 0
        last_flush = time.monotonic()
        if rec.proc is not None:
            self._guard(rec.send, h5writer.HEADER, json.dumps(header).encode())
        while True:
            try:
                item = self._q.get(timeout=FLUSH_S)
            except queue.Empty:
                item = ("tick",)
            kind = item[0]
            self._take(rec.poll())
            if self.error is not None:  # writing has stopped: count, never write
                if kind == "s":
                    self.samples_dropped += item[1].shape[0]
                elif kind == "e":
                    self.events_dropped += 1
                if pending:
                    self.samples_dropped += rows
                    pending, rows = [], 0
            elif kind == "s":
                pending.append(item[1])
                rows += item[1].shape[0]
            elif kind == "e":
                self._guard(rec.write_event, item[1])
            due = time.monotonic() - last_flush >= FLUSH_S
            if self.error is None and pending and (rows >= BLOCK_ROWS or due or kind == "stop"):
                block = np.concatenate(pending)
                pending, rows = [], 0
                if self._guard(rec.send, h5writer.SAMPLES, block.tobytes()):
                    rec.samples_sent += block.shape[0]
                else:
                    self.samples_dropped += block.shape[0]
            if due:
                if self.error is None:
                    self._guard(rec.flush_events)
                last_flush = time.monotonic()
            if kind == "stop":
                stop = {
                    "map_end": item[1],
                    "samples_dropped": self.samples_dropped,
                    "events_dropped": self.events_dropped,
                }
                self._take(rec.end_writer(stop))
                self._guard(rec.close_events)
                return

    def _guard(self, fn: Any, *args: Any) -> bool:
        """Run one write; the first OS error stops all writing (False)."""
        try:
            fn(*args)
        except BrokenPipeError:  # the writer is gone: its last words say why, if any
            rec = self._rec
            if rec is not None:
                self._take(rec.poll(wait_s=1.0))
                self._fail(f"the HDF5 writer process ended early ({rec.exit_reason()})")
            return False
        except (OSError, ValueError) as exc:
            self._fail(f"{type(exc).__name__}: {exc}")
            return False
        return True

    def status(self) -> dict[str, Any]:
        rec = self._rec
        return {
            "active": self.active,
            "name": self.name,
            "dir": str(self.dir),
            "queue": self._q.qsize() if self.active else 0,
            "samples_queued": self.samples_queued,
            "samples_written": rec.samples_written if rec else 0,
            "samples_dropped": self._samples_dropped(),
            "events_dropped": self.events_dropped,
            "error": self.error,
            "error_at": self.error_at,
            "writer_pid": rec.writer_pid if rec else None,
            "last": self._last,
        }
