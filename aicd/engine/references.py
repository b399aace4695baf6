"""A move's references: start a job, begin a reference, decide (figure 17), finish.

For each reference ``r`` of a move (the job's actions: :mod:`aicd.engine.jobs`)::

    read y_i (the last sample);  e_i = r - y_i
    a HoldingLaw: hold = clamp(law.hold_effort(ctx), ±hold_max)        (hold.py)
    if |e_i| <= tol: done (met)            if pulses >= n_max: done (not met, "n_max")
    a PlanningLaw: plan = law.next_plan(ctx), refused (error event, job finished, nothing
                   armed) unless check_plan(plan) passes; p = plan.move_us
    else:          p = law.next_pulse(ctx)  ctx: e_i, positions, last pulse (LawContext)
    arm p (and the plan's brake), |p| capped at max_pulse_us (record "clamped")

A SampleLaw (PID) reference runs in the kernel at the sample rate for ``pid_max_s``; a
HybridLaw's starts so and hands over to pulses (motion.py). Settling time of a
reference: from the sample at which it was applied to the first sample of the final
unbroken run inside the tolerance (kernel ``T_IN``).
"""

from __future__ import annotations

import math

from aicd.control.protocols import LawContext
from aicd.engine import api
from aicd.engine import kernels as K
from aicd.engine.arming import check_plan
from aicd.engine.jobs import Finish, Job, MoveJob, Phase, PulseListJob, TrainingJob
from aicd.engine.openloop import OpenLoop


class References(OpenLoop):
    def _start_next_job(self) -> None:
        while self._job is None and self._queue:
            job = self._queue.popleft()
            self._job = job
            try:
                if not isinstance(job, MoveJob) or job.method != self._hold_method:
                    self._drop_hold()  # another law or open loop from rest: no hold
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
            if self._hold_method is not None and self._hold_method != self.method:
                self._drop_hold()  # the hold stays only while its law is the engine's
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
        self._drop_hold()  # a sample-rate phase owns the output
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
        entry = self.laws.entry(job.method)
        if entry.holding is not None:
            self._ask_hold(entry.holding, ctx, job.method, job.cmd_id)
        if isinstance(action, Finish):
            self._finish(action.met, action.reason)
            return
        law = self.laws.impulse(job.method)
        job.pulse.ctx = ctx
        plan = None
        try:
            if entry.planning is not None:
                plan = entry.planning.next_plan(ctx)
                max_gap_us = self.ecfg.settle_timeout_s * 1e6
                if (why := check_plan(plan, max_gap_us)) is not None:
                    self._decision_failed(job, f"next_plan: {why}", f"controller error: {why}")
                    return
                p = float(plan.move_us)
            else:
                p = float(law.next_pulse(ctx))
        except Exception as exc:
            name = "next_plan" if entry.planning is not None else "next_pulse"
            self._decision_failed(job, f"{name}: {exc}", f"controller error: {exc}")
            return
        if not math.isfinite(p):
            message = f"controller returned a non-finite pulse {p!r}"
            self._decision_failed(job, message, message)
            return
        job.pulse.y_i = ctx.y_counts
        job.pulse.e_i = ctx.e_i_counts
        self._arm(job, p, plan)

    def _decision_failed(self, job: MoveJob, message: str, reason: str) -> None:
        """The law could not decide: an ``error`` event, no hold (a law that failed holds
        nothing), and the move ends unmet with ``reason``."""
        self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": message})
        self._drop_hold()
        self._finish(False, reason)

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

    def _abort(self, reason: str) -> None:
        self._drop_hold()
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
