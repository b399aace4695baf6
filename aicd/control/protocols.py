"""What the engine needs of a control law. Pure math: no I/O, no clock, no threads.

A law is one of (checked by the engine with ``isinstance``, never ``hasattr``):

* :class:`ImpulseLaw`: one pulse per positioning event. The engine applies
  ``v = sgn(p)·Vsat`` for ``|p|`` µs, waits for the axis to settle, then calls
  ``observe``. Errors are in counts (``e = r - y``), pulses in signed µs.
* :class:`TrainableLaw`: an impulse law with an open-loop cold start (AIC).
* :class:`SampleLaw`: runs every sample period inside the compiled loop and returns an
  effort (signed fraction of full scale, -1..1). Its state and parameters are float
  arrays the kernel owns while a reference runs (PID).
* :class:`HybridLaw`: a sample-rate phase first, then pulses, switched by a
  :class:`HandOver` rule that the kernel evaluates every sample.

A law whose learned state must outlive the process is also a :class:`StatefulLaw`.

Two optional abilities of an impulse law (the engine checks them with ``isinstance`` too):

* :class:`PlanningLaw`: each positioning event is a :class:`PulsePlan`, a move pulse and
  an optional reverse braking pulse at a set gap after it (both timed by the kernel with
  the same sub-sample edges as any pulse); the law learns from a :class:`PulseOutcome`.
* :class:`HoldingLaw`: the engine holds an effort between this law's pulses (an integral
  term against a steady load such as a return spring or gravity); pulses stay full
  voltage of their sign.

Every impulse decision gets a :class:`LawContext`: the error and everything else the
engine knows at the decision sample, so that a position-dependent law can be written
without the engine changing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LawContext:
    """The engine's view at the sample where a pulse is decided (or was decided).

    ``e_i_counts`` is ``r_counts - y_counts``. Positions are the reported ones (driver
    count + the operator's ``position.set`` offset). ``since_last_pulse_s`` is the time
    from the previous pulse's start to this decision (``inf`` for the first pulse since
    the engine started). ``last_p_us`` is the previous pulse applied to the axis, by any
    law or training (0.0 if none); its sign is the belt's pre-load direction.
    """

    e_i_counts: float
    y_counts: int
    r_counts: int
    ym_counts: int
    since_last_pulse_s: float
    pulses_this_reference: int
    last_p_us: float

    @classmethod
    def at_error(cls, e_i_counts: float, *, y_counts: int = 0) -> LawContext:
        """A context that carries only an error (for position-blind math and its tests)."""
        return cls(
            e_i_counts=float(e_i_counts),
            y_counts=int(y_counts),
            r_counts=int(y_counts) + round(e_i_counts) if math.isfinite(e_i_counts) else 0,
            ym_counts=0,
            since_last_pulse_s=math.inf,
            pulses_this_reference=0,
            last_p_us=0.0,
        )


@runtime_checkable
class ImpulseLaw(Protocol):
    name: str

    def next_pulse(self, ctx: LawContext) -> float:
        """Signed pulse length in µs meant to move the axis by ``ctx.e_i_counts``."""
        ...

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        """Learn from a delivered pulse ``p_us`` decided at ``ctx``; ``e_f`` = error after."""
        ...

    def status(self) -> dict[str, Any]:
        """Every internal state as plain values (for ``status`` and recording)."""
        ...


@runtime_checkable
class TrainableLaw(ImpulseLaw, Protocol):
    def needs_training(self) -> bool:
        """True while the law cannot decide a pulse (no map yet)."""
        ...

    def training_pulses(self) -> list[float]:
        """The open-loop pulses [µs] to apply, in order, for a cold start."""
        ...

    def train(self, pulses: list[float], displacements: list[float]) -> Any:
        """Build the law's state from the applied pulses [µs] and their displacements
        [counts]."""
        ...


@runtime_checkable
class SampleLaw(Protocol):
    name: str

    def reset(self) -> None:
        """Forget integrator and derivative history (a new reference)."""
        ...

    def kernel_state(self) -> FloatArray:
        """The state array the compiled step updates in place."""
        ...

    def kernel_params(self) -> FloatArray:
        """The parameter array the compiled step reads."""
        ...

    def step(self, e: float, dt: float) -> float:
        """The same step in Python: effort (-1..1) for error ``e`` counts after ``dt`` s."""
        ...

    def status(self) -> dict[str, Any]: ...


@dataclass(frozen=True, slots=True)
class HandOver:
    """When a sample-rate phase gives the reference to pulses (evaluated every sample).

    The phase ends at the first sample where ``|e| <= band_counts`` and the load has not
    moved for ``stall_samples`` samples, or after ``max_s`` seconds of the phase,
    whichever comes first. ``band_counts = 0`` = off (only the time cap ends the phase);
    ``stall_samples = 0`` = off (the band alone is enough); ``max_s = 0`` = the engine's
    ``pid_max_s``. At the switch the effort is set to zero and the impulse phase starts
    with a settle, like any pulse.
    """

    band_counts: float = 0.0
    stall_samples: int = 0
    max_s: float = 0.0


@runtime_checkable
class HybridLaw(Protocol):
    name: str

    def sample_phase(self) -> SampleLaw: ...

    def impulse_phase(self) -> ImpulseLaw: ...

    def hand_over(self) -> HandOver: ...

    def status(self) -> dict[str, Any]: ...


@runtime_checkable
class StatefulLaw(Protocol):
    def state_dict(self) -> dict[str, Any] | None:
        """The learned state as JSON-able values, or None while nothing is learned."""
        ...

    def load_state(self, state: dict[str, Any] | None) -> None:
        """Take a state from :meth:`state_dict` (None = cold start). Raises ValueError,
        naming the field, and changes nothing when the state does not fit."""
        ...

    def state_fingerprint(self) -> str:
        """What the state belongs to: the law, its state schema version and the shape
        parameters (e.g. AIC's d grid). A stored state with another fingerprint is not
        loaded."""
        ...


@dataclass(frozen=True, slots=True)
class PulsePlan:
    """One positioning event of a :class:`PlanningLaw`.

    ``move_us``: the move pulse [signed µs], as :meth:`ImpulseLaw.next_pulse` returns.
    ``brake_us``: a braking pulse [signed µs] of the opposite sign, or 0.0 = no brake.
    ``brake_gap_us``: from the move pulse's end to the brake pulse's start [µs, >= 0].
    The engine refuses (ValueError naming the field) a brake of the move's sign, a
    negative gap and non-finite values, and caps both pulses like any pulse.
    """

    move_us: float
    brake_us: float = 0.0
    brake_gap_us: float = 0.0


@dataclass(frozen=True, slots=True)
class PulseOutcome:
    """What the engine measured of one positioning event, for :class:`PlanningLaw`.

    ``e_f_counts``: the error at rest (as ``observe``'s ``e_f``).
    ``peak_counts``: the furthest the load went past its start in the move pulse's
    direction [counts, >= 0]. ``reversal_counts``: how far it came back from that peak
    before rest [counts, >= 0]; 0 = it stopped without reversing.
    ``move_us`` / ``brake_us``: what was applied after the engine's caps (signed µs).
    ``rest_s``: from the move pulse's start to the settle detection [s].
    """

    e_f_counts: float
    peak_counts: float
    reversal_counts: float
    move_us: float
    brake_us: float
    rest_s: float


@runtime_checkable
class PlanningLaw(Protocol):
    """An impulse law whose events may carry a braking pulse (it is an ImpulseLaw too:
    ``next_pulse`` is the plan without a brake, for callers that apply single pulses)."""

    name: str

    def next_plan(self, ctx: LawContext) -> PulsePlan: ...

    def observe_plan(self, ctx: LawContext, plan: PulsePlan, outcome: PulseOutcome) -> None:
        """Learn from an applied plan; called instead of ``observe`` for events the engine
        ran as plans."""
        ...


@runtime_checkable
class HoldingLaw(Protocol):
    """An impulse law that asks the engine to hold an effort between its pulses."""

    def hold_effort(self, ctx: LawContext) -> float:
        """The effort to hold from this decision on [signed fraction of full scale,
        -1..1; 0 = none]. Asked at every decision of the law and after each settle
        (with the context at rest); the engine clamps it to its ``hold_max`` and drops it
        to 0 on stop, disable, fault, watchdog, a change of method and every exit."""
        ...
