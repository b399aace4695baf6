"""The engine's jobs at run time: figure 17 of the source, once per kernel event.

A reference's decisions are in :mod:`aicd.engine.references`, arming and the open-loop
jobs in :mod:`aicd.engine.openloop`, the hold in :mod:`aicd.engine.hold`. Here, what
the engine does at each kernel event::

    FAULT:    safe stop, deactivate, "fault" event, every job aborted
    HANDOVER: a hybrid's sample phase ended (output 0): settle, then the first pulse
    SETTLED / SETTLE_TIMEOUT (the event's last edge, a plan's brake end, was written):
        y_f = last sample;  e_f = r - y_f;  emit the pulse record [r, y_i, e_i, p, δ, e_f, t_f]
        (a plan's: with its brake and outcome)
        law.observe(ctx, p, e_f), or for a plan law.observe_plan(ctx, plan, outcome),
            unless the pulse end came late (> late_pulse_bound_us) or the settle timed
            out: the machine did not deliver that pulse
        decide again (real time: in the next sample's spare time, timed from the settle)
    PID_DONE: the reference's PID time is over: done, met if |e| <= tol

A plan's outcome (:class:`~aicd.control.protocols.PulseOutcome`), from the kernel's
registers: ``peak = PLAN_PEAK`` (the furthest excursion past y_i in the move's
direction, >= 0), ``reversal = PLAN_PEAK - PLAN_TROUGH`` (how far back from that peak
by rest), ``rest_s = settle sample - move start``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import asdict
from typing import Any

from aicd.engine import api
from aicd.engine import kernels as K
from aicd.engine.arming import read_outcome
from aicd.engine.jobs import MoveJob, Phase, TrainingJob
from aicd.engine.references import References
from aicd.engine.state import Pacing

FAULT_DETAIL = {
    "encoder_jump": "load counts changed by {v} in one sample",
    "watchdog": "no supervisor heartbeat for {v} us",
    "soft_limit": "position {v} counts outside the soft limits",
    "runaway": "axis moved {v} counts with no command",
    "max_pulse": "output on for {v} us (hard cap)",
}


class Motion(References):
    """The jobs' life at each kernel event (see the module docstring)."""

    def _on_event(self, ev: int) -> None:
        job = self._job
        if isinstance(job, MoveJob):
            job.ticked = True
        if ev == K.EV_FAULT:
            self._on_fault()
        elif ev == K.EV_SETTLED or ev == K.EV_SETTLE_TIMEOUT:
            self._on_settled(timeout=ev == K.EV_SETTLE_TIMEOUT)
        elif ev == K.EV_HANDOVER and isinstance(job, MoveJob):
            self._on_handover(job)
        elif ev == K.EV_PID_DONE and isinstance(job, MoveJob):
            y = int(self.si[K.I_Y])
            self._finish(abs(job.r - y) <= job.tol, "pid_cap")

    def _on_fault(self) -> None:
        si = self.si
        code = int(si[K.I_FAULT])
        reason = K.FAULT_NAMES[code] if 0 <= code < len(K.FAULT_NAMES) else str(code)
        self.driver.safe_stop()
        with contextlib.suppress(Exception):
            self.driver.deactivate()
        detail = FAULT_DETAIL.get(reason, "{v}").format(v=int(si[K.I_FAULT_VALUE]))
        self._emit({"ev": "fault", "reason": reason, "detail": detail, "y": int(si[K.I_Y])})
        self._abort("fault")
        self._emit({"ev": "state", "state": "fault"})
        self._publish_info()

    def _on_handover(self, job: MoveJob) -> None:
        """A hybrid's sample phase handed the reference to pulses at this sample (the
        kernel zeroed the output and settles); the first pulse follows the settle."""
        job.phase = Phase.HANDOVER_SETTLE
        y = int(self.si[K.I_Y])
        self._emit(
            {"ev": "handover", "cmd_id": job.cmd_id, "method": job.method, "r": job.r, "y": y}
        )

    def _on_settled(self, timeout: bool) -> None:
        job = self._job
        si = self.si
        if job is None:
            return
        if isinstance(job, MoveJob) and job.phase is Phase.HANDOVER_SETTLE:
            job.phase = Phase.IMPULSE  # no pulse was applied: nothing to report or learn
            self._decide_after_settle()
            return
        y_f = int(si[K.I_Y])
        late = bool(si[K.I_PULSE_LATE])
        t_end = int(si[K.I_T_SAMPLE])
        still_since = t_end - (int(si[K.I_SETTLE_COUNT]) - 1) * self.period_ns
        start = int(si[K.I_PULSE_START])
        pulse = job.pulse
        rec: api.PulseEvent = {
            "ev": "pulse",
            "cmd_id": job.cmd_id,
            "r": job.r,
            "y_i": pulse.y_i,
            "e_i": pulse.e_i,
            "p_us": pulse.p_us,
            "delta": y_f - pulse.y_i,
            "e_f": float(job.r - y_f) if isinstance(job, MoveJob) else None,
            "y_f": y_f,
            "t_f_s": (still_since - start) * 1e-9,
            "t_s": t_end * 1e-9,
            "late": late,
            "edge_error_us": int(si[K.I_PULSE_ERR]) / 1000.0,
            "start_delay_us": pulse.start_delay_samples * self.period_ns / 1000.0,
            "settle_timeout": timeout,
            "clamped": pulse.clamped,
            "training": isinstance(job, TrainingJob),
            "open_loop": not isinstance(job, MoveJob),
            "method": job.method,
        }
        plan = pulse.plan
        outcome = None
        if plan is not None:
            outcome = read_outcome(si, float(job.r - y_f), pulse.p_us, pulse.brake_us)
            si[K.I_PLAN_DIR] = 0
            rec["brake"] = self._brake_record()
            rec["outcome"] = asdict(outcome)
        self._emit(dict(rec))
        if self.edge_phase is not None and int(si[K.I_PULSE_NS]) > 0:
            self._learn_edge()
        job.pulses += 1
        if not isinstance(job, MoveJob):
            self._settled_open_loop(job, y_f)
            return
        if not late and not timeout:
            entry = self.laws.entry(job.method)
            try:
                assert pulse.ctx is not None
                if outcome is not None and plan is not None and entry.planning is not None:
                    entry.planning.observe_plan(pulse.ctx, plan, outcome)
                else:
                    self.laws.impulse(job.method).observe(pulse.ctx, pulse.p_us, float(job.r - y_f))
            except Exception as exc:
                name = "observe_plan" if outcome is not None else "observe"
                self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"{name}: {exc}"})
            self._map_dirty = True
            self._publish_map()
        self._decide_after_settle()

    def _brake_record(self) -> dict[str, Any]:
        """A plan's brake in its pulse record: as applied, and as the kernel timed it."""
        si = self.si
        pulse = self._job.pulse if self._job is not None else None
        assert pulse is not None and pulse.plan is not None
        fired = int(si[K.I_BRAKE_START]) >= 0 and int(si[K.I_MOVE_END]) >= 0
        return {
            "brake_us": pulse.brake_us,
            "gap_us": float(pulse.plan.brake_gap_us),
            "clamped": pulse.brake_clamped,
            "fired": fired,
            "gap_measured_us": (
                (int(si[K.I_BRAKE_START]) - int(si[K.I_MOVE_END])) / 1000.0 if fired else None
            ),
            "length_measured_us": (
                (int(si[K.I_EDGE_ACT]) - int(si[K.I_BRAKE_START])) / 1000.0 if fired else None
            ),
        }

    def _decide_after_settle(self) -> None:
        settled_at = int(self.si[K.I_T_SAMPLE])
        if self.pacing is Pacing.SPARE_TIME:
            self._pending_decision_ns = settled_at
        else:
            with self._timed_from(settled_at):
                self._decide()

    @contextlib.contextmanager
    def _timed_from(self, t_ns: int) -> Iterator[None]:
        """Decisions made inside are timed from the sample ``t_ns`` (a settle's)."""
        self._timed_from_ns = t_ns
        try:
            yield
        finally:
            self._timed_from_ns = None

    def _learn_edge(self) -> None:
        """Tell the phase map how this pulse's end fared; learn the start latency."""
        assert self.edge_phase is not None
        si = self.si
        # the last edge's own error (PULSE_ERR: a plan's worst of its edges)
        last_err = int(si[K.I_EDGE_ACT]) - int(si[K.I_EDGE_NOM])
        self.edge_phase.observe_edge(int(si[K.I_EDGE_NOM]), last_err)
        offset = int(si[K.I_PULSE_START]) - int(si[K.I_ARM_T])
        if 0 <= offset < self.period_ns:  # a start delayed by a stall says nothing
            self._start_offset_ns += (offset - self._start_offset_ns) // 8

    def run_pending_decision(self) -> None:
        """SPARE_TIME: make the decision that waited for this sample's spare time."""
        settled_at = self._pending_decision_ns
        self._pending_decision_ns = None
        if settled_at is not None and isinstance(self._job, MoveJob):
            with self._timed_from(settled_at):
                self._decide()
