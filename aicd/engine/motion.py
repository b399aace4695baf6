"""The engine's jobs at run time: figure 17 of the source, once per kernel event.

For each reference ``r`` of a move (the job's actions: :mod:`aicd.engine.jobs`)::

    read y_i (the last sample);  e_i = r - y_i
    if |e_i| <= tol: done (met)            if pulses >= n_max: done (not met, "n_max")
    p = law.next_pulse(ctx)                 ctx: e_i, positions, last pulse (LawContext)
                                            |p| capped at max_pulse_us (record "clamped")
    apply v = sgn(p)·Vsat for |p| µs        (kernel: starts pulse_lead_samples later, ends
                                             at t_start + |p| between samples; in real
                                             time the start may wait up to
                                             edge_phase_max_delay_samples more so that the
                                             end misses the host's interference: see
                                             edge_phase.py)
    wait until settle_samples identical samples (or settle_timeout_s: "timeout")
    y_f = last sample;  e_f = r - y_f;  emit the pulse record [r, y_i, e_i, p, δ, e_f, t_f]
    law.observe(ctx, p, e_f)   unless the pulse end came late (> late_pulse_bound_us) or
                               the settle timed out: the machine did not deliver that pulse
    repeat

A SampleLaw (PID) runs in the kernel at the sample rate for ``pid_max_s`` per reference.
Training applies the law's ``training_pulses()`` open loop, one settle each, then
``law.train(pulses, displacements)``; a pulse list likewise, without the training.

Settling time of a reference: from the sample at which the reference was applied to the
first sample of the final unbroken run inside the tolerance (kernel ``T_IN``).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

from aicd.control.protocols import LawContext
from aicd.control.training_plan import TrainingPlan
from aicd.engine import api
from aicd.engine import kernels as K
from aicd.engine.jobs import Arm, Finish, Job, MoveJob, Phase, PulseListJob, TrainingJob
from aicd.engine.limits import SoftLimits
from aicd.engine.state import Pacing

FAULT_DETAIL = {
    "encoder_jump": "load counts changed by {v} in one sample",
    "watchdog": "no supervisor heartbeat for {v} us",
    "soft_limit": "position {v} counts outside the soft limits",
    "runaway": "axis moved {v} counts with no command",
    "max_pulse": "output on for {v} us (hard cap)",
}


class Motion(SoftLimits):
    """The jobs' life: start, decide, arm, settle, finish (see the module docstring)."""

    # ---- events from the kernel ----------------------------------------------------------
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
        self._emit(dict(rec))
        if self.edge_phase is not None and int(si[K.I_PULSE_NS]) > 0:
            self._learn_edge()
        job.pulses += 1
        if not isinstance(job, MoveJob):
            p_applied = pulse.p_us
            if isinstance(job, TrainingJob) and job.plan is not None and int(si[K.I_PULSE_CUT]):
                # cut short by the travel bound: what it measured is the length it had
                length_us = (int(si[K.I_EDGE_ACT]) - start) / 1000.0
                p_applied = math.copysign(length_us, pulse.p_us)
                job.plan.stop(
                    f"the {pulse.p_us:g} µs training pulse was cut after {length_us:.0f} µs "
                    "near the soft limit"
                )
            job.record(p_applied, float(y_f - pulse.y_i))
            self._next_open_loop()
            return
        if not late and not timeout:
            law = self.laws.impulse(job.method)
            try:
                assert pulse.ctx is not None
                law.observe(pulse.ctx, pulse.p_us, float(job.r - y_f))
            except Exception as exc:
                self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"observe: {exc}"})
            self._map_dirty = True
            self._publish_map()
        self._decide_after_settle()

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
        self.edge_phase.observe_edge(int(si[K.I_EDGE_NOM]), int(si[K.I_PULSE_ERR]))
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

    # ---- the jobs --------------------------------------------------------------------------
    def _start_next_job(self) -> None:
        while self._job is None and self._queue:
            job = self._queue.popleft()
            self._job = job
            try:
                if isinstance(job, TrainingJob):
                    self._start_training(job)
                elif isinstance(job, PulseListJob):
                    self._emit({"ev": "state", "state": "pulsing"})
                    self._next_open_loop()
                else:
                    self._emit({"ev": "state", "state": "moving"})
                    self._begin_reference(job)
            except Exception as exc:  # a law that fails to build or start: never a phantom job
                self._zero_now()
                self._restore_limits()
                self.si[K.I_MOVE_ACTIVE] = 0
                message = f"{type(exc).__name__}: {exc}"
                self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": message})
                self._finish_abort(job, f"error: {message}")
                self._job = None
        if self._job is None:
            self.flush_map()  # the last update of the command is published now
            self._emit({"ev": "state", "state": "idle"})
            self._publish_info()

    def _begin_reference(self, job: MoveJob) -> None:
        si, sf = self.si, self.sf
        r = job.next_reference(int(si[K.I_Y]))
        if job.relative and job.index == 0:
            checked = self._check_ref(r)
            if isinstance(checked, str):
                raise ValueError(f"jog target: {checked}")
        self._allow_recovery()
        si[K.I_REF] = r
        sf[K.F_TOL] = job.tol
        # applied at the sample after the deciding one (after a settle: the settle's next
        # sample, whether the decision ran at once or, in real time, one sample later)
        base = self._timed_from_ns
        si[K.I_T_REF] = base + self.period_ns if base is not None else si[K.I_T_NEXT]
        si[K.I_T_IN] = -1
        si[K.I_MOVE_ACTIVE] = 1
        kind = self.laws.kind(job.method)
        if kind == "impulse":
            job.phase = Phase.IMPULSE
            self._decide()
            return
        law = self.laws.sample(job.method)
        law.reset()
        self._pid_s = law.kernel_state()
        self._pid_p = law.kernel_params()
        si[K.I_PID_LAST_T] = 0
        if kind == "hybrid":
            rule = self.laws.hand_over(job.method)
            si[K.I_HO_STALL_N] = rule.stall_samples
            si[K.I_HO_MAX_NS] = round(rule.max_s * 1e9) if rule.max_s > 0 else si[K.I_PID_MAX_NS]
            sf[K.F_HO_BAND] = rule.band_counts
            si[K.I_HO_STILL] = 0
            si[K.I_HO_ACTIVE] = 1
        job.phase = Phase.SAMPLE
        si[K.I_MODE] = K.M_PID

    def _context(self, job: MoveJob) -> LawContext:
        si = self.si
        y = int(si[K.I_Y])
        since_s = (
            (int(si[K.I_T_SAMPLE]) - self._last_pulse_arm_ns) / 1e9
            if self._last_pulse_arm_ns >= 0
            else math.inf
        )
        return LawContext(
            e_i_counts=float(job.r - y),
            y_counts=y,
            r_counts=job.r,
            ym_counts=int(si[K.I_YM]),
            since_last_pulse_s=since_s,
            pulses_this_reference=job.pulses,
            last_p_us=self._last_p_us,
        )

    def _decide(self) -> None:
        job = self._job
        assert isinstance(job, MoveJob)
        ctx = self._context(job)
        action = job.next_action(ctx.y_counts, self.n_max, ctx)
        if isinstance(action, Finish):
            self._finish(action.met, action.reason)
            return
        law = self.laws.impulse(job.method)
        job.pulse.ctx = ctx
        try:
            p = float(law.next_pulse(ctx))
        except Exception as exc:
            self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"next_pulse: {exc}"})
            self._finish(False, f"controller error: {exc}")
            return
        if not math.isfinite(p):
            self._finish(False, f"controller returned a non-finite pulse {p!r}")
            return
        job.pulse.y_i = ctx.y_counts
        job.pulse.e_i = ctx.e_i_counts
        self._arm(job, p)

    def _arm(self, job: Job, p: float) -> None:
        cap = self.ecfg.max_pulse_us
        if job.max_pulse_us > 0:
            cap = min(cap, job.max_pulse_us)
        pulse = job.pulse
        pulse.clamped = abs(p) > cap
        if pulse.clamped:
            p = math.copysign(cap, p)
        pulse.p_us = p
        si = self.si
        base = self._timed_from_ns if self._timed_from_ns is not None else int(si[K.I_T_SAMPLE])
        arm_t = base + self.ecfg.pulse_lead_samples * self.period_ns
        pulse_ns = round(abs(p) * 1000.0)
        pulse.start_delay_samples = 0
        if self.edge_phase is not None and job.place_edges:
            pulse.start_delay_samples = self.edge_phase.choose_delay(
                arm_t + self._start_offset_ns,
                pulse_ns,
                self.period_ns,
                self.ecfg.realtime.edge_phase_max_delay_samples,
            )
            arm_t += pulse.start_delay_samples * self.period_ns
        si[K.I_ARM_T] = arm_t
        si[K.I_TRAVEL_CUT] = self._travel_cut(p) if isinstance(job, TrainingJob) else 0
        si[K.I_PULSE_NS] = pulse_ns
        si[K.I_PULSE_LEVEL] = 1 if p > 0 else -1
        si[K.I_PULSES] += 1
        si[K.I_MODE] = K.M_ARMED
        self._last_pulse_arm_ns = arm_t
        self._last_p_us = p

    def _travel_cut(self, p_us: float) -> int:
        """How far [counts] a training pulse may carry the load under power: its room to
        the soft limit ahead, less the margin, shared with the coast after the cut."""
        e = self.ecfg
        y = int(self.si[K.I_Y])
        room = e.soft_limit_max_counts - y if p_us > 0 else y - e.soft_limit_min_counts
        return max(1, int((room - e.training_margin_counts) / (1.0 + e.training_coast_ratio)))

    def _finish(self, met: bool, reason: str) -> None:
        job = self._job
        assert job is not None
        si = self.si
        if isinstance(job, MoveJob):
            t_in = int(si[K.I_T_IN])
            if not job.ticked and met:
                settling: float | None = 0.0
            elif met and t_in >= 0:
                settling = (t_in - int(si[K.I_T_REF])) * 1e-9
            else:
                settling = None
            ends = reason in ("fault", "stopped")
            last = not job.has_next_reference() or ends
            self._emit_done(job, met, reason, settling, last=last, tolerance=job.tol)
            si[K.I_MOVE_ACTIVE] = 0
            si[K.I_HO_ACTIVE] = 0
            if si[K.I_MODE] == K.M_PID:
                self._zero_now()
            self._restore_limits()
            if job.has_next_reference() and not ends:
                self._begin_reference(job)
                return
        else:
            done = api.training_done(
                job.cmd_id, met=met, reason=reason, pulses=job.pulses, training=job.training()
            )
            self._emit(dict(done))
        self._job = None
        self._start_next_job()

    def _emit_done(
        self, job: Job, met: bool, reason: str, settling: float | None, *, last: bool,
        tolerance: float | None,
    ) -> None:  # fmt: skip
        """A reference's ``done`` (``tolerance`` None: an aborted one, any job)."""
        done = api.move_done(
            job.cmd_id,
            met=met,
            reason=reason,
            reference=job.r if job.index >= 0 else None,
            tolerance=tolerance,
            y=int(self.si[K.I_Y]),
            pulses=job.pulses,
            settling_s=settling,
            method=job.method,
            index=job.index,
            last=last,
        )
        self._emit(dict(done))

    def _start_training(self, job: TrainingJob) -> None:
        law = self.laws.trainable(job.method)
        if law is None:
            self._job = None
            name = self.laws.impulse(job.method).name
            self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"{name} has no training"})
            self._start_next_job()
            return
        e = self.ecfg
        job.plan = TrainingPlan(
            [float(p) for p in law.training_pulses()],
            e.soft_limit_min_counts,
            e.soft_limit_max_counts,
            margin_counts=e.training_margin_counts,
            b_bound=e.training_b_bound,
            cut_guard=True,
            extend_grid_counts=self._training_extension(law),
        )
        self._emit({"ev": "state", "state": "training"})
        self._next_open_loop()

    def _training_extension(self, law: object) -> tuple[float, ...]:
        """``controller.aic.training: extended``: the law's d grid, for the plan to bracket."""
        aic = self.config.controller.aic
        if aic.training != "extended":
            return ()
        return tuple(float(g) for g in getattr(law, "d_grid", aic.d_grid))

    def _next_open_loop(self) -> None:
        job = self._job
        assert isinstance(job, TrainingJob | PulseListJob)
        y = int(self.si[K.I_Y])
        action = job.next_action(y)
        if isinstance(action, Arm):
            job.pulse.y_i = y
            job.pulse.e_i = 0.0
            self._arm(job, action.p_us)
            return
        if isinstance(action, Finish):
            self._finish(action.met, action.reason)
            return
        law = self.laws.trainable(job.method)
        assert law is not None  # checked when the training started
        stopped = action.stopped
        try:
            law.train(action.pulses_us, action.displacements)
        except Exception as exc:
            why = f"training failed: {exc}" + (f" ({stopped})" if stopped else "")
            self._finish(False, why)
            return
        self._publish_map(force=True)
        self._finish(True, "trained" if stopped is None else f"trained; {stopped}")

    def _abort(self, reason: str) -> None:
        self._pending_decision_ns = None
        self._timed_from_ns = None
        job = self._job
        if job is not None:
            self._finish_abort(job, reason)
        while self._queue:
            self._finish_abort(self._queue.popleft(), reason)
        self._job = None
        self.si[K.I_MOVE_ACTIVE] = 0
        self.si[K.I_HO_ACTIVE] = 0
        self._restore_limits()

    def _finish_abort(self, job: Job, reason: str) -> None:
        self._emit_done(job, False, reason, None, last=True, tolerance=None)
