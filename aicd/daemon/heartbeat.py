"""The supervisor's heartbeat to the engine, from a small high-priority thread.

Why a thread: on a loaded 2-core machine a SCHED_OTHER process is descheduled for
100-200 ms now and then (measured here: a 5 ms sleep loop in the supervisor had gaps of
p99 102 ms, max 176 ms next to the engine and other work), longer than the engine's
watchdog (``engine.watchdog_ms``, 100 ms by default). So the beat comes from a thread
that asks for ``SCHED_FIFO`` at a low priority (``daemon.heartbeat_priority``, default
10, far below the engine's 80; needs CAP_SYS_NICE, else it stays SCHED_OTHER and says
so in ``status``). Each beat needs the GIL only for a few bytecodes.

Why it is still honest: the thread beats only while the asyncio loop is alive. The pump
calls :meth:`Heartbeat.loop_alive` every iteration; if the loop has not iterated for
``loop_stall_s`` (hung, deadlocked), the thread stops beating and the engine's watchdog
zeroes the output and faults. If the process dies (``kill -9``) the thread dies with it.

Algorithm, every ``interval_s``: ``if now - last_loop_s <= loop_stall_s: link.heartbeat()``
else count a withheld beat.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

from aicd.engine.api import EngineLink


class Heartbeat:
    def __init__(
        self, link: EngineLink, interval_s: float, loop_stall_s: float, priority: int
    ) -> None:
        self.link = link
        self.interval_s = interval_s
        self.loop_stall_s = loop_stall_s
        self.priority = priority
        self.sched = "SCHED_OTHER"
        self.sched_error: str | None = None
        self.beats = 0
        self.withheld = 0
        self.errors = 0
        self.max_gap_s = 0.0
        self._last_loop_s = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="aicd-heartbeat", daemon=True)

    def start(self) -> None:
        self._last_loop_s = time.monotonic()
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def loop_alive(self, now_s: float) -> None:
        self._last_loop_s = now_s

    def _set_priority(self) -> None:
        if self.priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            self.sched = f"SCHED_FIFO:{self.priority}"
        except (OSError, AttributeError) as exc:
            self.sched_error = f"SCHED_FIFO refused ({exc}); heartbeat runs SCHED_OTHER"

    def _run(self) -> None:
        self._set_priority()
        last = time.monotonic()
        while not self._stop.wait(self.interval_s):
            now = time.monotonic()
            self.max_gap_s = max(self.max_gap_s, now - last)
            last = now
            if now - self._last_loop_s > self.loop_stall_s:
                self.withheld += 1
                continue
            try:
                self.link.heartbeat()
                self.beats += 1
            except Exception:  # a link being torn down; the engine's watchdog covers it
                self.errors += 1

    def status(self) -> dict[str, Any]:
        return {
            "sched": self.sched,
            "sched_error": self.sched_error,
            "interval_s": self.interval_s,
            "beats": self.beats,
            "withheld": self.withheld,
            "errors": self.errors,
            "max_gap_s": self.max_gap_s,
        }
