"""The files of one recording (:mod:`aicd.daemon.recorder`): the events file, written
in this process, and the HDF5 writer child process (:mod:`aicd.daemon.h5writer`), fed
frames on its stdin and answering JSON lines on its stdout.

The writer is ``python -m aicd.daemon.h5writer PATH NCOL CHUNK_ROWS`` with this tree on
``PYTHONPATH``. The HDF5 file is created here first as an empty placeholder
(``O_EXCL``), so an existing file or a refused directory is the caller's error at once;
the writer then replaces it.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any, Final

from aicd.daemon import h5writer

#: the HDF5 writer has this long to close the file after the stop (s), then it is killed
WRITER_EXIT_S: Final = 30.0


class Recording:
    """The files of one recording: the events file (written here) and the HDF5 writer
    process (fed through its stdin, answering on its stdout)."""

    def __init__(
        self, h5_path: Path | None, events_path: Path | None, ncol: int, chunk_rows: int
    ) -> None:
        self.h5_path = h5_path
        self.events_path = events_path
        self.events: IO[str] | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.samples_sent = 0
        self.samples_written = 0
        self.events_written = 0
        self._out = b""
        self.writer_exited = False  # its output ended (it exited or was killed)
        self.ended = False  # it said its last word (the file is closed or given up)
        if h5_path is not None:
            # an empty placeholder: exists/permission errors are the caller's, at once
            os.close(os.open(h5_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o640))
        try:
            if events_path is not None:
                self.events = open(events_path, "x", encoding="utf-8")  # noqa: SIM115
            if h5_path is not None:
                self.proc = _spawn_writer(h5_path, ncol, chunk_rows)
        except BaseException:
            self.discard()
            raise

    def discard(self) -> None:
        """Undo a start that failed half-way (remove what it created)."""
        if self.events is not None:
            self.events.close()
        for p in (self.h5_path, self.events_path):
            if p is not None:
                with contextlib.suppress(OSError):
                    p.unlink()

    def send(self, kind: bytes, payload: bytes) -> None:
        assert self.proc is not None and self.proc.stdin is not None
        self.proc.stdin.write(h5writer.frame(kind, payload))
        self.proc.stdin.flush()

    def poll(self, wait_s: float = 0.0) -> list[dict[str, Any]]:
        """The writer's messages so far; with ``wait_s`` > 0, up to its end of output
        (its exit) but at most ``wait_s``."""
        if self.proc is None or self.proc.stdout is None or self.proc.stdout.closed:
            return []
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + wait_s
        while True:
            ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            chunk = os.read(fd, 65536)
            if not chunk:
                self.writer_exited = True
                break
            self._out += chunk
        *lines, self._out = self._out.split(b"\n")
        msgs = []
        for line in lines:
            with contextlib.suppress(ValueError):
                msg = json.loads(line)
                if isinstance(msg, dict):
                    msgs.append(msg)
                    if isinstance(msg.get("written"), int):
                        self.samples_written = msg["written"]
                    self.ended = self.ended or msg.get("end") is True
        return msgs

    @property
    def writer_pid(self) -> int | None:
        """The HDF5 writer process's pid (None: no samples file, or not started)."""
        return None if self.proc is None else int(self.proc.pid)

    def kill_writer(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()

    def exit_reason(self) -> str:
        assert self.proc is not None
        try:
            code = self.proc.wait(1.0)
        except subprocess.TimeoutExpired:
            return "output closed, still running"
        return f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"

    def write_event(self, line: str) -> None:
        if self.events is not None:
            self.events.write(line)
            self.events_written += 1

    def flush_events(self) -> None:
        if self.events is not None:
            self.events.flush()

    def end_writer(self, stop: dict[str, Any] | None) -> list[dict[str, Any]]:
        """Send the stop frame (None: just close its input), collect its last messages,
        wait for its exit (killed after WRITER_EXIT_S); an abnormal end is a message."""
        if self.proc is None:
            return []
        assert self.proc.stdin is not None
        with contextlib.suppress(OSError, ValueError):
            if stop is not None:
                self.send(h5writer.STOP, json.dumps(stop).encode())
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        msgs = self.poll(wait_s=WRITER_EXIT_S)
        try:
            code = self.proc.wait(WRITER_EXIT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
            msgs.append({"error": f"the HDF5 writer did not finish in {WRITER_EXIT_S:g} s"})
        if code < 0:
            msgs.append({"error": f"the HDF5 writer process was {self.exit_reason()}"})
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        return msgs

    def close_events(self) -> None:
        if self.events is not None:
            self.events.close()


def _spawn_writer(path: Path, ncol: int, chunk_rows: int) -> subprocess.Popen[bytes]:
    env = dict(os.environ)
    pkg_root = str(Path(__file__).resolve().parents[2])  # the tree this aicd came from
    env["PYTHONPATH"] = os.pathsep.join(p for p in (pkg_root, env.get("PYTHONPATH")) if p)
    return subprocess.Popen(
        [sys.executable, "-m", "aicd.daemon.h5writer", str(path),
         str(ncol), str(chunk_rows)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
        close_fds=True,
    )  # fmt: skip
