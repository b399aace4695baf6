"""Arming the kernel for one positioning event: a pulse, or a plan's move and brake.

The one place that writes the arming registers, shared by the engine (:mod:`motion`) and
the oracle's replay (:mod:`aicd.bench.oracle_clone`), so that both arm exactly alike::

    pulse_ns          = round(|p_us| · 1000)                 p capped first (cap_pulse)
    si[ARM_T]         = arm_t_ns         the pulse starts at the first sample at or after
    si[PULSE_NS]      = pulse_ns;  si[PULSE_LEVEL] = sgn p   (+1 for p = 0: nothing is on)
    si[TRAVEL_CUT]    = travel_cut_counts                    (training only; 0 = off)
    a plan's brake b_us (opposite sign), gap g_us >= 0:
    si[BRAKE_NS]      = round(|b_us| · 1000);  si[BRAKE_LEVEL] = sgn b
    si[BRAKE_GAP_NS]  = round(g_us · 1000);  si[BRAKE_STAGE] = MOVE (NONE without a brake)
    a plan's outcome: si[PLAN_DIR] = sgn p (0 = not measured), si[PLAN_Y0] = y_i,
    si[PLAN_PEAK] = si[PLAN_TROUGH] = 0
    si[PULSES] += 1;  si[MODE] = ARMED

The kernel then runs the move from ARM_T for ``pulse_ns``, writes the hold
(``EDGE_OUT``) at its end, and, with a brake, writes ``BRAKE_LEVEL`` ``BRAKE_GAP_NS``
after that end write and the hold again ``BRAKE_NS`` after the brake's start write
(:func:`aicd.engine.edges.mark_edge`). Settle detection starts at the last edge.

:func:`check_plan` refuses a plan before anything is armed, naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from aicd.control.protocols import PulseOutcome, PulsePlan
from aicd.engine import kernels as K


@dataclass(frozen=True, slots=True)
class Brake:
    """A plan's brake as armed: signed length after the cap [µs] and gap [µs]."""

    brake_us: float
    gap_us: float


def cap_pulse(p_us: float, cap_us: float) -> tuple[float, bool]:
    """``p_us`` with ``|p|`` capped at ``cap_us`` [µs], and whether it was capped."""
    if abs(p_us) > cap_us:
        return math.copysign(cap_us, p_us), True
    return p_us, False


def pulse_ns_of(p_us: float) -> int:
    """A pulse's length as the kernel times it [ns]."""
    return round(abs(p_us) * 1000.0)


def check_plan(plan: object, max_gap_us: float) -> str | None:
    """Why ``plan`` cannot be armed (naming the field and what was expected), or None.
    ``max_gap_us``: the longest gap allowed between the move and the brake [µs] (the
    engine passes its settle timeout: a longer gap would leave the job waiting, with
    the brake armed, past every bound the engine keeps)."""
    if not isinstance(plan, PulsePlan):
        return f"next_plan returned {type(plan).__name__}, expected a PulsePlan"
    fields = {"move_us": plan.move_us, "brake_us": plan.brake_us, "brake_gap_us": plan.brake_gap_us}
    for name, v in fields.items():
        if not isinstance(v, int | float) or not math.isfinite(v):
            return f"plan.{name} = {v!r}: expected a finite number of µs"
    if plan.brake_gap_us < 0:
        return f"plan.brake_gap_us = {plan.brake_gap_us!r}: expected >= 0 µs"
    if plan.brake_gap_us > max_gap_us:
        return (
            f"plan.brake_gap_us = {plan.brake_gap_us!r}: expected at most {max_gap_us:g} µs "
            "(the engine's settle timeout)"
        )
    if plan.brake_us != 0 and plan.move_us == 0:
        return f"plan.brake_us = {plan.brake_us!r}: a brake needs a move pulse (move_us = 0)"
    if plan.brake_us != 0 and (plan.brake_us > 0) == (plan.move_us > 0):
        return (
            f"plan.brake_us = {plan.brake_us!r}: expected the sign opposite to "
            f"move_us = {plan.move_us!r} (or 0 = no brake)"
        )
    return None


def arm_pulse(
    si: K.IArray,
    *,
    arm_t_ns: int,
    p_us: float,
    travel_cut_counts: int = 0,
    brake: Brake | None = None,
    plan_y0_counts: int | None = None,
) -> int:
    """Arm the kernel (see the module docstring); returns the pulse length [ns].
    ``plan_y0_counts``: measure the plan's outcome from this position (None: do not)."""
    pulse_ns = pulse_ns_of(p_us)
    si[K.I_ARM_T] = arm_t_ns
    si[K.I_TRAVEL_CUT] = travel_cut_counts
    si[K.I_PULSE_NS] = pulse_ns
    si[K.I_PULSE_LEVEL] = 1 if p_us > 0 else -1
    brake_ns = 0 if brake is None else pulse_ns_of(brake.brake_us)
    if brake_ns > 0 and pulse_ns > 0:
        assert brake is not None
        si[K.I_BRAKE_NS] = brake_ns
        si[K.I_BRAKE_LEVEL] = 1 if brake.brake_us > 0 else -1
        si[K.I_BRAKE_GAP_NS] = round(brake.gap_us * 1000.0)
        si[K.I_BRAKE_STAGE] = K.BS_MOVE
    else:
        si[K.I_BRAKE_NS] = 0
        si[K.I_BRAKE_STAGE] = K.BS_NONE
    si[K.I_BRAKE_START] = -1
    si[K.I_MOVE_END] = -1
    si[K.I_BRAKE_EDGE_ERR] = 0
    if plan_y0_counts is None:
        si[K.I_PLAN_DIR] = 0
    else:
        si[K.I_PLAN_DIR] = 1 if p_us >= 0 else -1
        si[K.I_PLAN_Y0] = plan_y0_counts
    si[K.I_PLAN_PEAK] = 0
    si[K.I_PLAN_TROUGH] = 0
    si[K.I_PULSES] += 1
    si[K.I_MODE] = K.M_ARMED
    return pulse_ns


def read_outcome(si: K.IArray, e_f_counts: float, move_us: float, brake_us: float) -> PulseOutcome:
    """The plan's outcome from the kernel's registers at its settle event."""
    peak = int(si[K.I_PLAN_PEAK])
    return PulseOutcome(
        e_f_counts=e_f_counts,
        peak_counts=float(peak),
        reversal_counts=float(peak - int(si[K.I_PLAN_TROUGH])),
        move_us=move_us,
        brake_us=brake_us,
        rest_s=(int(si[K.I_T_SAMPLE]) - int(si[K.I_PULSE_START])) * 1e-9,
    )
