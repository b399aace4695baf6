"""The supervisor's heartbeat to the engine, from a tiny forked helper process.

Why not the event loop: on a loaded 2-core machine a SCHED_OTHER process is
descheduled for 100-200 ms now and then (measured here: a 5 ms sleep loop in the
supervisor had gaps of p99 102 ms, max 176 ms beside the engine and other work), longer
than the engine's watchdog (``engine.watchdog_ms``, 100 ms by default).

Why not a thread: a SCHED_FIFO thread still needs the GIL, and the GIL's holder (the
SCHED_OTHER main thread) can be preempted while holding it -- measured: a FIFO heartbeat
thread still missed 100 ms under load. A separate process has no GIL to wait for.

So :meth:`Heartbeat.start` forks a helper right after the engine is up. The helper
shares the link's memory mapping (``MAP_SHARED`` survives ``fork``) and a one-page
anonymous shared block with the supervisor; it asks for ``SCHED_FIFO`` at a low priority
(``daemon.heartbeat_priority``, default 10, far below the engine's 80; needs
CAP_SYS_NICE, else it stays SCHED_OTHER and ``status`` says so), and dies with its
parent (``PR_SET_PDEATHSIG``: ``kill -9`` of the supervisor ends the beats at once).

Still honest: the helper beats only while the supervisor's event loop is alive. The pump
calls :meth:`Heartbeat.loop_alive` every iteration; if the loop has not iterated for
``loop_stall_s`` (hung, deadlocked), the helper stops beating and the engine's watchdog
zeroes the output and faults.

Algorithm, every ``interval_s``: ``if now - last_loop <= loop_stall_s: link.heartbeat()``
else count a withheld beat. Shared block: int64 cells ``loop_ns, beats, withheld,
max_gap_ns, sched_prio (0 = SCHED_OTHER, -errno if refused), stop``.
"""

from __future__ import annotations

import contextlib
import ctypes
import mmap
import os
import signal
import time
from typing import Any

import numpy as np

from aicd.engine.api import EngineLink

_LOOP, _BEATS, _WITHHELD, _MAXGAP, _SCHED, _STOP = range(6)
PR_SET_PDEATHSIG = 1


class Heartbeat:
    def __init__(
        self, link: EngineLink, interval_s: float, loop_stall_s: float, priority: int
    ) -> None:
        self.link = link
        self.interval_s = interval_s
        self.loop_stall_s = loop_stall_s
        self.priority = priority
        self._mem = mmap.mmap(-1, mmap.PAGESIZE)
        self._cells = np.frombuffer(self._mem, dtype=np.int64, count=8)
        self.pid: int | None = None
        self.restarts = 0

    def start(self) -> None:
        self._cells[_LOOP] = time.monotonic_ns()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # the helper: no asyncio, no logging, nothing but the beat
            code = 0
            try:
                self._child(parent)
            except BaseException:
                code = 1
            finally:
                os._exit(code)
        self.pid = pid

    def _child(self, parent: int) -> None:
        with contextlib.suppress(ValueError, OSError):
            signal.set_wakeup_fd(-1)  # the parent's asyncio self-pipe is not ours
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent:
            return
        cells = self._cells
        if self.priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
                cells[_SCHED] = self.priority
            except OSError as exc:
                cells[_SCHED] = -(exc.errno or 1)
        stall_ns = int(self.loop_stall_s * 1e9)
        last = time.monotonic_ns()
        while not cells[_STOP]:
            time.sleep(self.interval_s)
            now = time.monotonic_ns()
            gap = now - last
            last = now
            if gap > cells[_MAXGAP]:
                cells[_MAXGAP] = gap
            if now - int(cells[_LOOP]) > stall_ns:
                cells[_WITHHELD] += 1
                continue
            self.link.heartbeat()
            cells[_BEATS] += 1

    def restart_if_dead(self) -> bool:
        """Reap a helper that died (OOM killer, a stray kill) and start a new one."""
        if self.pid is None or self._cells[_STOP]:
            return False
        try:
            done, _status = os.waitpid(self.pid, os.WNOHANG)
        except ChildProcessError:
            done = self.pid
        if not done:
            return False
        self.restarts += 1
        self.start()
        return True

    def loop_alive(self, now_s: float | None = None) -> None:
        """The event loop iterated (called by the pump)."""
        self._cells[_LOOP] = time.monotonic_ns()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._cells[_STOP] = 1
        pid = self.pid
        if pid is None:
            return
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            done, _status = os.waitpid(pid, os.WNOHANG)
            if done:
                self.pid = None
                return
            time.sleep(0.01)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
        self.pid = None

    @property
    def beats(self) -> int:
        return int(self._cells[_BEATS])

    def status(self) -> dict[str, Any]:
        sched = int(self._cells[_SCHED])
        return {
            "pid": self.pid,
            "sched": f"SCHED_FIFO:{sched}" if sched > 0 else "SCHED_OTHER",
            "sched_error": None if sched >= 0 else f"SCHED_FIFO refused: {os.strerror(-sched)}",
            "interval_s": self.interval_s,
            "beats": self.beats,
            "restarts": self.restarts,
            "withheld": int(self._cells[_WITHHELD]),
            "max_gap_s": int(self._cells[_MAXGAP]) * 1e-9,
        }
