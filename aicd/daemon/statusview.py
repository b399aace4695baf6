"""What the supervisor tells about itself: ``status``, the brief one, sd_notify STATUS.

* :meth:`StatusView.engine_status`: the engine's status block, cached for at most
  ``max_age_s`` (:data:`STATUS_CACHE_S` = 20 ms by default): it costs ~1 ms to build, and
  32 clients asking in a loop must not turn that into the pump's main work. An ``ack``
  of a state-changing command drops the cache.
* :meth:`StatusView.brief`: state, method, position, fault, motion, queue (the
  ``status`` subscription's periodic event).
* :meth:`StatusView.full`: the ``status`` method's answer, every internal state included.
* :meth:`StatusView.line`: one line for sd_notify ``STATUS=`` and the logs.
* :meth:`StatusView.warnings`: every trouble known, one line each, for people.
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

STATUS_CACHE_S = 0.02


class StatusView:
    def __init__(self, sup: Supervisor) -> None:
        self.sup = sup
        self._eng_cache: tuple[float, dict[str, Any]] | None = None

    def forget_engine_status(self) -> None:
        self._eng_cache = None

    def engine_status(self, max_age_s: float = STATUS_CACHE_S) -> dict[str, Any]:
        link = self.sup.link
        if link is None:
            return {}
        now = time.monotonic()
        if self._eng_cache is not None and now - self._eng_cache[0] <= max_age_s:
            return self._eng_cache[1]
        try:
            st = dict(link.status())
        except Exception as exc:
            st = {"error": f"{type(exc).__name__}: {exc}"}
        self._eng_cache = (now, st)
        return st

    def method(self) -> str:
        eng = self.engine_status(max_age_s=1.0)
        return str(eng.get("method") or self.sup.loaded.config.controller.method)

    def line(self) -> str:
        sup = self.sup
        if sup.fault is not None:
            return f"fault: {sup.fault.get('reason')}"
        m = sup.motion
        if m is not None:
            queued = f" ({len(sup.queue.waiting)} queued)" if sup.queue.waiting else ""
            if m.kind == "run":
                return f"running trajectory #{m.cmd_id}: {len(m.results)}/{m.expected}{queued}"
            if m.kind == "move":
                return f"moving to {m.references[0] if m.references else '?'}{queued}"
            if m.kind == "jog":
                return f"jogging #{m.cmd_id}{queued}"
            return f"training the map: pulse {m.progress}/{m.expected}{queued}"
        if not sup.enabled:
            return f"{sup.state}, disabled"
        return f"{sup.state}, method {self.method()}, map {sup.law_state.source}"

    def brief(self) -> dict[str, Any]:
        sup = self.sup
        eng = self.engine_status()
        return {
            "state": sup.state,
            "engine_state": sup.engine_state or eng.get("state"),
            "method": self.method(),
            "position_counts": eng.get("position_counts", eng.get("position")),
            "fault": sup.fault,
            "motion": None if sup.queue.current is None else self._motion_brief(),
            "queue": sup.queue.status(),
            "enabled": sup.enabled,
            "position_offset_counts": sup.position.offset_counts,
            "pulses": sup.pulses,
        }

    def _motion_brief(self) -> dict[str, Any]:
        t = self.sup.queue.current
        assert t is not None and t.op is not None
        m = t.op
        done = m.progress if m.kind == "train" else len(m.results)
        return {
            "kind": m.kind,
            "cmd_id": m.cmd_id,
            "done": done,
            "count": m.expected,
            "what": "training pulse" if m.kind == "train" else "reference",
            "reference": self.sup.queue.progress(t)["reference"],
        }

    def warnings(self, eng: dict[str, Any]) -> list[str]:
        sup = self.sup
        out: list[str] = []
        if sup.engine_lost:
            out.append(f"engine lost: {sup.engine_lost}")
        if not sup.enabled:
            out.append("the actuator is disabled (aicctl enable)")
        out.extend(sup.law_state.warnings(self.method()))
        out.extend(sup.law_states.warnings())
        rec_err = sup.recorder.status().get("error")
        if rec_err:
            out.append(f"recording error: {rec_err}")
        if sup.position.error:
            out.append(sup.position.error)
        if eng.get("rt_degraded") and not eng.get("virtual"):
            why = "; ".join(str(w) for w in (eng.get("rt") or {}).get("warnings", []))
            out.append(f"real time degraded ({eng.get('sched')}){': ' + why if why else ''}")
        restart = sup.reload_info.get("restart_needed")
        if restart:
            out.append(f"restart needed for: {', '.join(restart)}")
        return out

    def full(self) -> dict[str, Any]:
        sup = self.sup
        wd = sup.watchdog
        return {
            **self.brief(),
            "pid": os.getpid(),
            "uptime_s": time.time() - sup.started_wall_s,
            "engine": self.engine_status(),
            "last_done": sup.last_done,
            "last_pulse": sup.last_pulse,
            "map": sup.law_state.status(time.monotonic()),
            "laws": sup.law_states.status(time.monotonic()),
            "recording": sup.recorder.status(),
            "server": sup.server.status(),
            "watchdog": None
            if wd is None
            else {"interval_s": wd.interval_s, "pings": wd.pings, "withheld": wd.withheld},
            "config": {"source": sup.loaded.source, "reload": sup.reload_info},
            "heartbeat": None if sup.beat is None else sup.beat.status(),
            "cpus": sup.affinity,
            "pump_errors": sup.pump.errors,
            "samples_stream": sup.sample_stream.status(),
            "warnings": self.warnings(self.engine_status()),
        }
