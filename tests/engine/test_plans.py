"""Plans (PlanningLaw): a move pulse, then a braking pulse of the opposite sign a set gap
after the move's end, both timed by the kernel, in the compiled and the Python loop.

On the simulated ECP 220 (virtual time, one seed: every figure is deterministic). The
outcome the engine hands to ``observe_plan`` is checked against an independent reading
of the recorded sample stream; a stop or a fault between the move and the brake zeroes
the output and the brake never fires; a bad plan is refused with nothing armed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from enginekit import sim_link

from aicd.control.protocols import (
    ImpulseLaw,
    LawContext,
    PlanningLaw,
    PulseOutcome,
    PulsePlan,
)
from aicd.engine.link import LocalEngineLink
from aicd.engine.registers import BrakeStage, Mode

MOVE_US = 20_000.0  # a long pulse: about 500 counts from rest on this seed


class PlanLaw:
    """A test PlanningLaw: the queued plans in order (then a zero move), every
    observe_plan recorded; ``observe`` must never be called for a plan."""

    name = "plan-test"

    def __init__(self, plans: list[Any]) -> None:
        self.plans = list(plans)
        self.observed: list[tuple[LawContext, PulsePlan, PulseOutcome]] = []

    def next_pulse(self, ctx: LawContext) -> float:
        return float(self.next_plan(ctx).move_us)

    def next_plan(self, ctx: LawContext) -> PulsePlan:
        return self.plans.pop(0) if self.plans else PulsePlan(0.0)

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        raise AssertionError("observe called for a plan")

    def observe_plan(self, ctx: LawContext, plan: PulsePlan, outcome: PulseOutcome) -> None:
        self.observed.append((ctx, plan, outcome))

    def status(self) -> dict[str, Any]:
        return {"queued": len(self.plans)}


def _link(law: PlanLaw, fast: bool, **engine: Any) -> LocalEngineLink:
    return sim_link({"plan": law}, fast, **engine)


def _move(law: PlanLaw, fast: bool, r: int, tol: int, **cmd: Any) -> tuple[list[Any], Any]:
    link = _link(law, fast)
    link.post({"cmd": "move", "id": "m", "reference": r, "tolerance": tol, "method": "plan", **cmd})
    link.run()
    evs = link.poll_events(1_000_000)
    samples = link.read_samples(10_000_000)
    link.stop()
    return evs, samples


def _first_pulse(evs: list[dict[str, Any]]) -> dict[str, Any]:
    return next(e for e in evs if e["ev"] == "pulse")


def test_the_test_law_is_a_planning_impulse_law() -> None:
    law = PlanLaw([])
    assert isinstance(law, PlanningLaw) and isinstance(law, ImpulseLaw)


def test_a_brake_cuts_the_overshoot_of_a_long_pulse(fast: bool) -> None:
    # the target is 300 counts away: the long move alone runs past it
    r, tol = 300, 299  # met anywhere in (0, 600): one event each
    plain, _ = _move(PlanLaw([PulsePlan(MOVE_US)]), fast, r, tol)
    braked, samples = _move(PlanLaw([PulsePlan(MOVE_US, -8000.0, 2000.0)]), fast, r, tol)
    p0, p1 = _first_pulse(plain), _first_pulse(braked)
    overshoot0 = p0["outcome"]["peak_counts"] - r
    overshoot1 = p1["outcome"]["peak_counts"] - r
    assert overshoot0 > 80, f"the move alone should overshoot clearly, got {overshoot0}"
    assert overshoot1 < overshoot0 - 80, (overshoot0, overshoot1)
    assert p0["brake"]["fired"] is False and p1["brake"]["fired"] is True
    # virtual time: the kernel's edges are exact
    assert p1["brake"]["gap_measured_us"] == 2000.0
    assert p1["brake"]["length_measured_us"] == 8000.0
    # the brake's samples carry its effort, and nothing but -1, 0, +1 was commanded
    assert -1.0 in samples[:, 4] and set(np.unique(samples[:, 4])) <= {-1.0, 0.0, 1.0}
    # the settle began after the brake's end: the event's still samples are after it
    brake_on = np.flatnonzero(samples[:, 4] == -1.0)
    assert samples[brake_on[-1], 0] < p1["t_s"] - (200 - 1) * 1e-4


def test_the_compiled_and_the_python_loop_give_the_same_plan_event() -> None:
    plan = PulsePlan(MOVE_US, -6000.0, 1250.0)
    a, _ = _move(PlanLaw([plan]), True, 450, 449)
    b, _ = _move(PlanLaw([plan]), False, 450, 449)
    pa, pb = _first_pulse(a), _first_pulse(b)
    assert pa == pb


def _independent_outcome(samples: np.ndarray, y_i: int, direction: int, t_settle: float) -> Any:
    """peak, reversal and rest time from the samples: the event runs from the first
    ARMED sample to the settle sample; the move starts at the first PULSE sample."""
    t = samples[:, 0]
    k0 = int(np.argmax(samples[:, 5] == Mode.ARMED))
    k1 = int(np.flatnonzero(np.isclose(t, t_settle, rtol=0, atol=1e-9))[0])
    d = (samples[k0 : k1 + 1, 1].astype(np.int64) - y_i) * direction
    peak = max(0, int(d.max()))
    k_peak = int(np.argmax(d == peak)) if peak > 0 else 0
    trough = int(d[k_peak:].min()) if peak > 0 else min(0, int(d.min()))
    k_on = int(np.argmax(samples[:, 5] == Mode.PULSE))
    return peak, peak - trough, t_settle - t[k_on]


@pytest.mark.parametrize(
    "move_us, brake_us, gap_us", [(MOVE_US, -14_000.0, 0.0), (-12_000.0, 3000.0, 500.0)]
)
def test_the_outcome_is_what_the_samples_show(
    fast: bool, move_us: float, brake_us: float, gap_us: float
) -> None:
    law = PlanLaw([PulsePlan(move_us, brake_us, gap_us)])
    r = 300 if move_us > 0 else -300
    evs, samples = _move(law, fast, r, 299)
    (ctx, plan, outcome), *_ = law.observed
    pulse = _first_pulse(evs)
    peak, reversal, rest_s = _independent_outcome(
        samples, pulse["y_i"], 1 if move_us > 0 else -1, pulse["t_s"]
    )
    assert plan == PulsePlan(move_us, brake_us, gap_us) and ctx.y_counts == pulse["y_i"]
    assert outcome.peak_counts == peak and outcome.reversal_counts == reversal
    assert outcome.rest_s == pytest.approx(rest_s, abs=1e-9)
    assert outcome.e_f_counts == r - pulse["y_f"] == pulse["e_f"]
    assert (outcome.move_us, outcome.brake_us) == (move_us, brake_us)
    assert pulse["outcome"] == {
        "e_f_counts": outcome.e_f_counts,
        "peak_counts": outcome.peak_counts,
        "reversal_counts": outcome.reversal_counts,
        "move_us": move_us,
        "brake_us": brake_us,
        "rest_s": outcome.rest_s,
    }


def test_a_strong_brake_reverses_and_the_outcome_says_how_far(fast: bool) -> None:
    law = PlanLaw([PulsePlan(MOVE_US, -14_000.0, 0.0)])
    _move(law, fast, 300, 299)
    (_ctx, _plan, outcome), *_ = law.observed
    assert outcome.reversal_counts > 20, outcome  # it came back a long way from its peak


def test_both_pulses_are_capped_by_the_move_cap(fast: bool) -> None:
    law = PlanLaw([PulsePlan(MOVE_US, -8000.0, 1000.0)])
    evs, _ = _move(law, fast, 300, 299, max_pulse_us=5000.0)
    pulse = _first_pulse(evs)
    assert pulse["p_us"] == 5000.0 and pulse["clamped"] is True
    assert pulse["brake"]["brake_us"] == -5000.0 and pulse["brake"]["clamped"] is True
    assert pulse["brake"]["length_measured_us"] == 5000.0
    (_ctx, _plan, outcome), *_ = law.observed
    assert (outcome.move_us, outcome.brake_us) == (5000.0, -5000.0)


def _in_gap(fast: bool, **engine: Any) -> LocalEngineLink:
    """A move of 10 ms with its brake 60 ms after it: run until the gap."""
    law = PlanLaw([PulsePlan(10_000.0, -5000.0, 60_000.0)])
    link = _link(law, fast, **engine)
    link.post({"cmd": "move", "id": "m", "reference": 2000, "tolerance": 0, "method": "plan"})
    link.run(seconds=0.03, until_idle=False)
    st = link.status()
    assert st["kernel"]["brake_stage"] == BrakeStage.GAP and st["effort"] == 0.0, st["kernel"]
    return link


def _assert_the_brake_never_fired(link: LocalEngineLink) -> None:
    samples = link.read_samples(10_000_000)
    assert -1.0 not in samples[:, 4], "the brake fired"
    st = link.status()
    assert st["effort"] == 0.0 and st["kernel"]["brake_start"] == -1
    assert st["kernel"]["brake_stage"] == BrakeStage.NONE
    assert st["kernel_f"]["edge_out"] == 0.0


def test_a_stop_between_the_move_and_the_brake(fast: bool) -> None:
    link = _in_gap(fast)
    link.post({"cmd": "stop", "id": "s"})
    link.run(seconds=0.2, until_idle=False)
    evs = link.poll_events(100_000)
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["reason"] == "stopped" and not [e for e in evs if e["ev"] == "pulse"]
    _assert_the_brake_never_fired(link)
    link.stop()


def test_a_watchdog_fault_between_the_move_and_the_brake(fast: bool) -> None:
    link = _in_gap(fast, watchdog_ms=35)  # no heartbeat: it trips inside the 60 ms gap
    link.run(seconds=0.2, until_idle=False)
    evs = link.poll_events(100_000)
    (fault,) = [e for e in evs if e["ev"] == "fault"]
    assert fault["reason"] == "watchdog"
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["reason"] == "fault"
    _assert_the_brake_never_fired(link)
    assert link.status()["state"] == "fault"
    link.stop()


BAD_PLANS = [
    (PulsePlan(MOVE_US, 3000.0, 0.0), "plan.brake_us = 3000.0: expected the sign opposite"),
    (PulsePlan(-MOVE_US, -3000.0, 0.0), "plan.brake_us = -3000.0: expected the sign opposite"),
    (PulsePlan(MOVE_US, -3000.0, -1.0), "plan.brake_gap_us = -1.0: expected >= 0"),
    (PulsePlan(math.inf, 0.0, 0.0), "plan.move_us = inf: expected a finite"),
    (PulsePlan(MOVE_US, math.nan, 0.0), "plan.brake_us = nan: expected a finite"),
    (PulsePlan(MOVE_US, -3000.0, math.inf), "plan.brake_gap_us = inf: expected a finite"),
    # a gap past the settle timeout would leave the job (and the queue) waiting, brake armed
    (PulsePlan(2000.0, -500.0, 1e12), "plan.brake_gap_us = 1000000000000.0: expected at most"),
    (PulsePlan(0.0, -3000.0, 0.0), "plan.brake_us = -3000.0: a brake needs a move pulse"),
    (1500.0, "next_plan returned float, expected a PulsePlan"),
]


@pytest.mark.parametrize("plan, message", BAD_PLANS, ids=[m.split(":")[0] for _p, m in BAD_PLANS])
def test_a_bad_plan_is_refused_with_nothing_armed(fast: bool, plan: Any, message: str) -> None:
    law = PlanLaw([plan])
    link = _link(law, fast)
    y0 = link.status()["position_counts"]
    link.post({"cmd": "move", "id": "m", "reference": 2000, "tolerance": 0, "method": "plan"})
    link.run()
    link.run(seconds=0.05, until_idle=False)
    evs = link.poll_events(100_000)
    (err,) = [e for e in evs if e["ev"] == "error"]
    assert err["cmd_id"] == "m" and message in err["message"], err
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["met"] is False and message in done["reason"] and done["pulses"] == 0
    assert not [e for e in evs if e["ev"] == "pulse"] and law.observed == []
    st = link.status()
    assert st["pulses"] == 0 and st["kernel"]["mode"] == Mode.IDLE
    assert st["position_counts"] == y0 and st["effort"] == 0.0
    assert (link.read_samples(10_000_000)[:, 4] == 0.0).all()
    assert st["kernel"]["brake_stage"] == BrakeStage.NONE
    link.stop()


def test_the_soft_limits_hold_through_the_brake(fast: bool) -> None:
    """A brake that drives the load back past the soft limit behind it trips, and the
    output is zero from that sample on."""
    law = PlanLaw([PulsePlan(5000.0, -60_000.0, 0.0)])
    link = _link(law, fast, soft_limit_min_counts=-40)
    link.post({"cmd": "move", "id": "m", "reference": 30, "tolerance": 0, "method": "plan"})
    link.run()
    evs = link.poll_events(100_000)
    (fault,) = [e for e in evs if e["ev"] == "fault"]
    assert fault["reason"] == "soft_limit" and fault["y"] < -40
    samples = link.read_samples(10_000_000)
    tripped = int(np.argmax(samples[:, 5] == Mode.FAULT))
    assert samples[tripped - 1, 4] == -1.0, "it tripped during the brake"
    assert (samples[tripped:, 4] == 0.0).all() and link.status()["effort"] == 0.0
    link.stop()
