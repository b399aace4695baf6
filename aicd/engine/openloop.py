"""Arming a pulse (any job's), and the open-loop jobs: training and pulse lists.

``_arm`` caps a pulse (and a plan's brake) at ``max_pulse_us`` (and the job's own cap),
times it and arms the kernel through :func:`aicd.engine.arming.arm_pulse`::

    arm_t = decision sample + pulse_lead_samples·T        (the decision: a settle's sample,
                                                            or this one)
    real time: arm_t += d·T, d = edge_phase.choose_delay(...) in [0, max_delay] so that the
    move's end falls where the host's interference is least (edge_phase.py)

Training applies the law's ``training_pulses()`` open loop through a
:class:`~aicd.control.training_plan.TrainingPlan` (each pulse bounded by the room to the
soft limits; the kernel cuts a pulse once the load covered ``TRAVEL_CUT``), one settle
each, then ``law.train(pulses, displacements)``; a pulse list likewise, without training.
"""

from __future__ import annotations

import math

from aicd.control.protocols import PulsePlan
from aicd.control.training_plan import TrainingPlan
from aicd.engine import kernels as K
from aicd.engine.arming import Brake, arm_pulse, cap_pulse, pulse_ns_of
from aicd.engine.hold import Holding
from aicd.engine.jobs import Arm, Finish, Job, PulseListJob, TrainingJob


class OpenLoop(Holding):
    def _arm(self, job: Job, p: float, plan: PulsePlan | None = None) -> None:
        cap = self.ecfg.max_pulse_us
        if job.max_pulse_us > 0:
            cap = min(cap, job.max_pulse_us)
        pulse = job.pulse
        p, pulse.clamped = cap_pulse(p, cap)
        pulse.p_us = p
        pulse.plan = plan
        brake = None
        pulse.brake_us, pulse.brake_clamped = 0.0, False
        if plan is not None and plan.brake_us != 0.0:
            pulse.brake_us, pulse.brake_clamped = cap_pulse(float(plan.brake_us), cap)
            brake = Brake(pulse.brake_us, float(plan.brake_gap_us))
        si = self.si
        base = self._timed_from_ns if self._timed_from_ns is not None else int(si[K.I_T_SAMPLE])
        arm_t = base + self.ecfg.pulse_lead_samples * self.period_ns
        pulse.start_delay_samples = 0
        if self.edge_phase is not None and job.place_edges:
            pulse.start_delay_samples = self.edge_phase.choose_delay(
                arm_t + self._start_offset_ns,
                pulse_ns_of(p),
                self.period_ns,
                self.ecfg.realtime.edge_phase_max_delay_samples,
            )
            arm_t += pulse.start_delay_samples * self.period_ns
        arm_pulse(
            si,
            arm_t_ns=arm_t,
            p_us=p,
            travel_cut_counts=self._travel_cut(p) if isinstance(job, TrainingJob) else 0,
            brake=brake,
            plan_y0_counts=pulse.y_i if plan is not None else None,
        )
        self._last_pulse_arm_ns = arm_t
        self._last_p_us = p if brake is None else brake.brake_us

    def _travel_cut(self, p_us: float) -> int:
        """How far [counts] a training pulse may carry the load under power: its room to
        the soft limit ahead, less the margin, shared with the coast after the cut."""
        e = self.ecfg
        y = int(self.si[K.I_Y])
        room = e.soft_limit_max_counts - y if p_us > 0 else y - e.soft_limit_min_counts
        return max(1, int((room - e.training_margin_counts) / (1.0 + e.training_coast_ratio)))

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
            extend_grid_counts=self._training_extension(),
        )
        self._emit({"ev": "state", "state": "training"})
        self._next_open_loop()

    def _training_extension(self) -> tuple[float, ...]:
        """``controller.aic.training: extended``: the d grid [counts] the plan brackets (the
        configured AIC grid: the engine asks a law nothing beyond its protocols)."""
        aic = self.config.controller.aic
        if aic.training != "extended":
            return ()
        return tuple(float(g) for g in aic.d_grid)

    def _settled_open_loop(self, job: TrainingJob | PulseListJob, y_f: int) -> None:
        """An open-loop pulse settled at ``y_f``: record what it did, apply the next."""
        si = self.si
        pulse = job.pulse
        p_applied = pulse.p_us
        if isinstance(job, TrainingJob) and job.plan is not None and int(si[K.I_PULSE_CUT]):
            # cut short by the travel bound: what it measured is the length it had
            length_us = (int(si[K.I_EDGE_ACT]) - int(si[K.I_PULSE_START])) / 1000.0
            p_applied = math.copysign(length_us, pulse.p_us)
            job.plan.stop(
                f"the {pulse.p_us:g} µs training pulse was cut after {length_us:.0f} µs "
                "near the soft limit"
            )
        job.record(p_applied, float(y_f - pulse.y_i))
        self._next_open_loop()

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
