"""The bounded training plan (aicd.control.training_plan): order, prediction, stopping."""

from __future__ import annotations

import math

import pytest

from aicd.control.config import DEFAULT_TRAINING_PULSES_US
from aicd.control.training_plan import SAFETY, TrainingPlan


def _walk(plan: TrainingPlan, travel: dict[float, float], y: float = 0.0) -> list[float]:
    """Apply the plan on an axis whose pulse p moves sgn(p)*travel[|p|] counts."""
    applied = []
    while (p := plan.next_pulse(y)) is not None:
        d = math.copysign(travel[abs(p)], p)
        plan.record(p, d)
        y += d
        applied.append(p)
    return applied


#: the consistent pairing of eq. 22 (SPEC.md), by magnitude (the larger side)
EQ22 = {100.0: 1.0, 1e3: 46.0, 1e4: 9336.0, 1e5: 99185.0, 1e6: 1e6}


def test_without_binding_limits_the_source_order_is_kept() -> None:
    plan = TrainingPlan(DEFAULT_TRAINING_PULSES_US, -8_000_000, 8_000_000, b_bound=1e-5)
    assert _walk(plan, EQ22) == list(DEFAULT_TRAINING_PULSES_US)
    assert plan.stopped is None and plan.skipped == []


def test_prediction_closed_forms() -> None:
    plan = TrainingPlan([100.0, 1e3, 1e4], b_bound=2e-6)
    assert plan.predict_travel(100.0) == pytest.approx(2e-6 * 100.0**2)  # nothing moved yet
    plan.record(100.0, 0.0)  # did not move: says nothing
    assert plan.predict_travel(1e3) == pytest.approx(2e-6 * 1e6)
    plan.record(1e3, 50.0)
    assert plan.predict_travel(1e3) == 50.0  # measured
    assert plan.predict_travel(1e4) == pytest.approx(50.0 * 100.0)  # one pair: p² law
    plan.record(1e4, 2000.0)
    # two pairs: growth 40 per decade, one decade on, times the safety factor
    assert plan.predict_travel(1e5) == pytest.approx(2000.0 * 40.0 * SAFETY)
    # half a decade on: growth ** 0.5
    assert plan.predict_travel(math.sqrt(10) * 1e4) == pytest.approx(2000.0 * 40.0**0.5 * SAFETY)
    # the other direction uses this direction's pairs while it has none of its own
    assert plan.predict_travel(-1e4) == 2000.0


def test_no_bound_means_unchecked_until_something_moved() -> None:
    plan = TrainingPlan([1e6], -10, 10, b_bound=0.0)
    assert plan.predict_travel(1e6) is None
    assert plan.next_pulse(0.0) == 1e6


def test_soft_limits_stop_training_before_a_pulse_that_would_cross_them() -> None:
    plan = TrainingPlan(DEFAULT_TRAINING_PULSES_US, -5000, 5000, margin_counts=200, b_bound=1e-5)
    applied = _walk(plan, EQ22)
    # ±1e4 is predicted from the growth 100 -> 1e3 (46 per decade): 46 * 46 * 1.25 =
    # 2645 counts, which fits (it is an underestimate in the break-away region: the
    # engine's travel cut catches that, see tests/engine/test_operator.py); ±1e5 is
    # predicted from the growth 1e3 -> 1e4 (203): 2.4e6 counts, which does not
    assert plan.predict_travel(1e4) == 9336.0
    assert applied == [-100.0, 100.0, 1e3, -1e3, 1e4, -1e4]
    assert plan.stopped is not None and "±100000 µs" in plan.stopped
    assert sorted(plan.skipped) == [-1e6, -1e5, 1e5, 1e6]


def test_stop_ends_the_plan() -> None:
    plan = TrainingPlan([100.0, 1e3, -1e3])
    assert plan.next_pulse(0.0) == 100.0
    plan.stop("cut")
    assert plan.next_pulse(0.0) is None
    assert plan.stopped == "cut" and plan.skipped == [1e3, -1e3]
    assert plan.status() == {
        "applied": 0, "total": 3, "skipped_us": [1e3, -1e3], "stopped": "cut",
    }  # fmt: skip


def test_the_other_sign_goes_first_when_the_next_one_does_not_fit() -> None:
    plan = TrainingPlan([1e3, -1e3], -10_000, 1000, margin_counts=0, b_bound=0.0)
    plan.record(100.0, 10.0)  # 1e3 -> predicted 10 * 100 = 1000 counts
    # from y = 500: +1000 would end at 1500 > 1000, so -1e3 first
    assert plan.next_pulse(500.0) == -1e3
    plan.record(-1e3, -1000.0)
    # from y = -500, +1e3 (measured on the other side: 1000) ends at 500: fits
    assert plan.next_pulse(-500.0) == 1e3
    assert plan.next_pulse(500.0) is None and plan.stopped is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pulses_us": [0.0]}, "nonzero"),
        ({"pulses_us": [math.nan]}, "finite"),
        ({"pulses_us": [1.0], "margin_counts": -1.0}, "margin_counts"),
        ({"pulses_us": [1.0], "b_bound": math.inf}, "b_bound"),
    ],
)
def test_bad_input_is_refused(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainingPlan(**kwargs)  # type: ignore[arg-type]


def test_with_the_cut_guard_the_first_pulse_that_does_not_fit_runs_once() -> None:
    plan = TrainingPlan([1e4, -1e4, 1e5, -1e5, 1e6], -5000, 5000, margin_counts=200,
                        cut_guard=True)  # fmt: skip
    plan.record(1e3, 0.0)
    assert plan.next_pulse(0.0) == 1e4
    plan.record(1e4, 175.0)
    assert plan.next_pulse(175.0) == -1e4
    plan.record(-1e4, -191.0)
    # 1e5 is predicted at 175 * 100 = 17500 counts: it does not fit, but runs once (the
    # engine cuts it), toward the side with more room: from y = 3000, downward
    assert plan.next_pulse(3000.0) == -1e5
    plan.record(-1e5, -2500.0)  # it was not cut after all: the plan goes on
    assert plan.stopped is None
    # the next that does not fit ends the plan
    assert plan.next_pulse(500.0) is None and plan.stopped is not None
    assert plan.skipped == [1e5, 1e6]
