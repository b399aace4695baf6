"""The engine's jobs: what a command asks of the axis, one small state machine each.

A job is asked for its next action whenever the axis is ready for one (the job starts,
a pulse settled) and answers with one of:

* :class:`Arm` -- apply this pulse [signed µs] (the engine caps it, arms the kernel and
  comes back when the axis has settled);
* :class:`Decide` -- a closed-loop pulse: ask the law with this :class:`LawContext`;
* :class:`TrainLaw` -- the open-loop pulses are done: train the law on them;
* :class:`Finish` -- the job (or, for a move, this reference) is over.

:class:`MoveJob` (move, run, jog): for each reference ``r``, figure 17:
``|r - y| <= tol`` → Finish(met); ``pulses >= n_max`` → Finish(n_max); else Decide.
A jog's one reference is an offset, made absolute at the job's start. A reference of a
SampleLaw runs in the kernel (Phase.SAMPLE); one of a HybridLaw starts so and, at the
hand-over, settles (Phase.HANDOVER_SETTLE) and goes on with pulses (Phase.IMPULSE).
:class:`TrainingJob` (map.train, law.train): the :class:`TrainingPlan`'s pulses, then
TrainLaw. :class:`PulseListJob` (pulses): the given pulses, then Finish(applied).
Each pulse the job applied is recorded in :class:`PulseRecord` (what it was decided on).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, NamedTuple

from aicd.control.protocols import LawContext, PulsePlan
from aicd.control.training_plan import TrainingPlan


class Arm(NamedTuple):
    p_us: float


class Decide(NamedTuple):
    ctx: LawContext


class TrainLaw(NamedTuple):
    pulses_us: list[float]
    displacements: list[float]
    stopped: str | None  # why the plan stopped early (None: it ran to the end)


class Finish(NamedTuple):
    met: bool
    reason: str


Action = Arm | Decide | TrainLaw | Finish


class Phase(Enum):
    """Where a move's reference is: pulses; a sample-rate law in the kernel (PID, or a
    hybrid's sample phase); or the settle after a hybrid's hand-over, which the first
    pulse follows."""

    IMPULSE = "impulse"
    SAMPLE = "sample"
    HANDOVER_SETTLE = "handover_settle"


@dataclass
class PulseRecord:
    """The pulse (or a plan's move and brake) in flight: where it was decided and what was
    applied."""

    y_i: int = 0
    e_i: float = 0.0
    p_us: float = 0.0
    clamped: bool = False
    start_delay_samples: int = 0
    ctx: LawContext | None = None  # closed loop: what the law decided it on
    plan: PulsePlan | None = None  # a PlanningLaw's event: the plan as the law gave it
    brake_us: float = 0.0  # the plan's brake as applied (capped); 0 = none
    brake_clamped: bool = False


@dataclass
class MoveJob:
    """One or more references, closed loop (figure 17)."""

    cmd_id: Any
    refs: list[int]
    tol: float
    method: str
    relative: bool = False  # jog: refs are offsets from the position at the job's start
    max_pulse_us: float = 0.0  # a cap below the engine's max_pulse_us; 0 = none
    index: int = -1  # the reference in force (-1: none yet)
    r: int = 0
    pulses: int = 0  # pulses on this reference
    ticked: bool = False  # the kernel ran a sample of this reference
    pulse: PulseRecord = field(default_factory=PulseRecord)
    phase: Phase = Phase.IMPULSE
    kind = "move"
    place_edges = True

    def next_reference(self, y: int) -> int:
        """Step to the next reference and return it [counts]."""
        self.index += 1
        if self.relative and self.index == 0:
            self.refs = [y + d for d in self.refs]
        self.r = self.refs[self.index]
        self.pulses = 0
        self.ticked = False
        return self.r

    def has_next_reference(self) -> bool:
        return self.index + 1 < len(self.refs)

    def next_action(self, y: int, n_max: int, ctx: LawContext) -> Finish | Decide:
        if abs(self.r - y) <= self.tol:
            return Finish(True, "met")
        if self.pulses >= n_max:
            return Finish(False, "n_max")
        return Decide(ctx)


@dataclass
class _OpenLoop:
    """Open-loop pulses, one settle each; what each did is recorded."""

    cmd_id: Any
    method: str
    pulses: int = 0
    applied_us: list[float] = field(default_factory=list)
    displacements: list[float] = field(default_factory=list)
    pulse: PulseRecord = field(default_factory=PulseRecord)
    index = -1
    r = 0
    max_pulse_us = 0.0

    def record(self, p_us: float, displacement: float) -> None:
        self.applied_us.append(p_us)
        self.displacements.append(displacement)

    def training(self) -> dict[str, Any]:
        return {"pulses_us": self.applied_us, "displacements": self.displacements}


@dataclass
class TrainingJob(_OpenLoop):
    """A TrainableLaw's cold start: the plan's pulses, then the law is trained."""

    plan: TrainingPlan | None = None
    kind = "train"
    place_edges = True

    def record(self, p_us: float, displacement: float) -> None:
        super().record(p_us, displacement)
        if self.plan is not None:
            self.plan.record(p_us, displacement)

    def next_action(self, y: int) -> Arm | TrainLaw:
        assert self.plan is not None
        nxt = self.plan.next_pulse(y)
        if nxt is not None:
            return Arm(nxt)
        pulses, moves = self.plan.table_pairs(self.applied_us, self.displacements)
        return TrainLaw(pulses, moves, self.plan.stopped)

    def training(self) -> dict[str, Any]:
        out = super().training()
        if self.plan is not None:
            out.update(self.plan.status())
        return out


@dataclass
class PulseListJob(_OpenLoop):
    """The operator's pulses, in order."""

    pulses_us: list[float] = field(default_factory=list)
    place_edges: bool = True  # False: start at once ("edge_phase": false, A/B benches)
    kind = "pulses"

    def next_action(self, y: int) -> Arm | Finish:
        i = len(self.applied_us)
        return Arm(self.pulses_us[i]) if i < len(self.pulses_us) else Finish(True, "applied")


Job = MoveJob | TrainingJob | PulseListJob
