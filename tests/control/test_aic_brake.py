"""aic-brake: the plan (move from the map, brake and gap from the tables), the tables'
learning from the outcome, the state and its refusals (hand-computed values)."""

from __future__ import annotations

import json
import math
import re

import pytest

from aicd.control import registry
from aicd.control.aic_brake import AICBrake, BrakeParams, cell
from aicd.control.config import ControllerConfig
from aicd.control.protocols import (
    LawContext,
    PlanningLaw,
    PulseOutcome,
    PulsePlan,
    StatefulLaw,
    TrainableLaw,
)

from .conftest import TRAIN_DISPL, TRAIN_PULSES


def _trained(**kw: object) -> AICBrake:
    law = AICBrake(BrakeParams.model_validate(kw))
    law.train(TRAIN_PULSES, TRAIN_DISPL)
    return law


def _outcome(plan: PulsePlan, e_f: float = 3.0, reversal: float = 0.0) -> PulseOutcome:
    return PulseOutcome(e_f, 990.0, reversal, plan.move_us, plan.brake_us, 0.3)


def test_cells_are_the_decades_of_the_error_by_sign() -> None:
    assert [cell(e) for e in (5, -10, 99.9, 100, -4e4, 2e6)] == [
        (1, 0), (0, 1), (1, 1), (1, 2), (0, 4), (1, 5),
    ]  # fmt: skip


def test_the_plan_is_the_maps_move_and_the_tables_brake() -> None:
    law = _trained()
    plan = law.next_plan(LawContext.at_error(1000))
    assert plan.move_us == pytest.approx(12103, abs=1)  # eq. 25: p(1000)
    assert plan.brake_us == pytest.approx(-0.1 * plan.move_us)  # beta0
    assert plan.brake_gap_us == pytest.approx(0.2 * plan.move_us)  # gamma0
    assert law.next_pulse(LawContext.at_error(1000)) == plan.move_us
    neg = law.next_plan(LawContext.at_error(-1000))
    assert neg.move_us < 0 < neg.brake_us
    small = law.next_plan(LawContext.at_error(50))  # below brake_from_counts: no brake
    assert small == PulsePlan(law.next_pulse(LawContext.at_error(50)), 0.0, 0.0)
    assert _trained(brake_from_counts=0).next_plan(LawContext.at_error(5)).brake_us < 0


def test_the_tables_learn_from_reversals() -> None:
    law = _trained()
    ctx = LawContext.at_error(1000)
    plan = law.next_plan(ctx)
    law.observe_plan(ctx, plan, _outcome(plan))  # no reversal: a longer brake
    assert law.beta[1][3] == pytest.approx(0.105) and law.gamma[1][3] == 0.2
    law.observe_plan(ctx, plan, _outcome(plan, reversal=2.5))  # reversal: shorter
    assert law.beta[1][3] == pytest.approx(0.0735)
    assert (law.events[1][3], law.reversals[1][3]) == (2, 1)
    assert law.status()["reversal_tol_counts"] == 2.0
    assert law.beta[0][3] == 0.1 and law.beta[1][2] == 0.1  # other cells untouched
    law.observe_plan(ctx, plan, _outcome(plan, reversal=2.0))  # the belt's spring-back
    assert law.beta[1][3] == pytest.approx(0.0735 * 1.05)  # within the 2-count tolerance
    strict = _trained(reversal_tol_counts=0.0)  # 0 = any reversal counts
    strict.observe_plan(ctx, plan, _outcome(plan, reversal=1.0))
    assert strict.beta[1][3] == pytest.approx(0.07)


def test_at_its_clamps_the_gap_moves_instead() -> None:
    ctx = LawContext.at_error(-3000)
    top = _trained(beta0=0.5, beta_max=0.5)
    plan = top.next_plan(ctx)
    top.observe_plan(ctx, plan, _outcome(plan))
    assert (top.beta[0][3], top.gamma[0][3]) == (0.5, pytest.approx(0.18))  # earlier
    low = _trained(beta0=0.05, beta_min=0.05)
    plan = low.next_plan(ctx)
    low.observe_plan(ctx, plan, _outcome(plan, reversal=3.0))
    assert (low.beta[0][3], low.gamma[0][3]) == (0.05, pytest.approx(0.23))  # later


def test_with_beta_min_0_a_reversing_cell_brakes_shorter_and_its_gap_never_grows() -> None:
    """beta_min = 0: the gap-later branch is unreachable (the header's rule): every
    reversal shortens the brake, which stays > 0, and the gap is never touched."""
    ctx = LawContext.at_error(-3000)
    law = _trained(beta0=0.1, beta_min=0.0, k_down=0.3)
    betas = []
    for _ in range(3000):  # far past any float underflow of 0.1 * 0.7**n
        plan = law.next_plan(ctx)
        assert plan.brake_us != 0.0  # still braking
        law.observe_plan(ctx, plan, _outcome(plan, reversal=3.0))
        betas.append(law.beta[0][3])
        assert law.gamma[0][3] == 0.2
    assert betas[:2] == [pytest.approx(0.07), pytest.approx(0.049)]
    assert all(b > 0.0 for b in betas) and betas[-1] == 5e-324  # the smallest float
    off = _trained(beta0=0.0, beta_min=0.0)  # beta 0: no brake, so nothing to learn from
    plan = off.next_plan(ctx)
    assert plan.brake_us == 0.0 and plan.brake_gap_us == 0.0
    off.observe_plan(ctx, plan, _outcome(plan, reversal=3.0))
    assert (off.beta[0][3], off.gamma[0][3], off.events[0][3]) == (0.0, 0.2, 0)


def test_each_kind_of_event_teaches_its_own_map_like_aic() -> None:
    law, ref = _trained(), _trained()
    ctx = LawContext.at_error(1000)
    plan = law.next_plan(ctx)
    capped = PulseOutcome(-40.0, 1040.0, 0.0, 11000.0, plan.brake_us, 0.3)
    law.observe_plan(ctx, plan, capped)  # a braked event: the brake map learns
    ref.aic.observe(ctx, 11000.0, -40.0)
    assert law.map is not None and ref.map is not None and law.braked.map is not None
    assert law.braked.map.p.tolist() == ref.map.p.tolist()
    trained = _trained().map
    assert trained is not None and law.map.p.tolist() == trained.p.tolist()  # untouched
    assert law.next_plan(ctx).move_us == law.braked.map.lookup(1000)
    no_brake = PulseOutcome(1.0, 999.0, 0.0, plan.move_us, 0.0, 0.2)
    beta = [list(r) for r in law.beta]
    law.observe_plan(ctx, no_brake_plan := PulsePlan(plan.move_us), no_brake)
    assert no_brake_plan.brake_us == 0.0 and law.beta == beta  # the tables do not learn
    ref2 = _trained()
    ref2.aic.observe(ctx, plan.move_us, 1.0)
    assert ref2.map is not None and law.map.p.tolist() == ref2.map.p.tolist()  # the plain map
    small = LawContext.at_error(50)
    assert law.next_plan(small).move_us == law.map.lookup(50) == law.next_pulse(small)


def test_bad_outcomes_are_refused_naming_the_field_and_change_nothing() -> None:
    law = _trained()
    ctx = LawContext.at_error(1000)
    plan = law.next_plan(ctx)
    before = law.state_dict()
    for bad, field in [
        (PulseOutcome(math.nan, 1.0, 0.0, plan.move_us, plan.brake_us, 0.1), "e_f_counts"),
        (PulseOutcome(1.0, 1.0, -1.0, plan.move_us, plan.brake_us, 0.1), "reversal_counts"),
        (PulseOutcome(1.0, -1.0, 0.0, plan.move_us, plan.brake_us, 0.1), "peak_counts"),
        (PulseOutcome(1.0, 1.0, 0.0, math.inf, plan.brake_us, 0.1), "move_us"),
    ]:
        with pytest.raises(ValueError, match=field):
            law.observe_plan(ctx, plan, bad)
        assert law.state_dict() == before


def test_state_round_trip_and_refusals() -> None:
    law = _trained()
    ctx = LawContext.at_error(1000)
    plan = law.next_plan(ctx)
    law.observe_plan(ctx, plan, _outcome(plan, reversal=3.0))
    state = json.loads(json.dumps(law.state_dict()))
    fresh = AICBrake()
    assert fresh.state_dict() is None and fresh.needs_training()
    fresh.load_state(state)
    assert fresh.state_dict() == law.state_dict()
    assert law.state_fingerprint().endswith("/decades=6")
    assert law.state_fingerprint().startswith("aic-brake/state-v2/d_grid=-100000,")
    before = law.state_dict()

    def changed(name: str, value: object) -> dict[str, object]:
        out = json.loads(json.dumps(state))
        out[name][1][3] = value
        return out

    for bad, field in [
        ({**state, "beta": state["beta"][:1]}, "beta"),
        (changed("beta", 1.5), "beta[1][3]"),  # a brake longer than its move
        (changed("beta", -0.1), "beta[1][3]"),
        (changed("gamma", -0.2), "gamma[1][3]"),
        (changed("gamma", math.nan), "gamma[1][3]"),
        (changed("events", 1.5), "events[1][3]"),
        ({**state, "events": [[0] * 6, [0] * 5]}, "events[1]"),
        ({**state, "map": {"format": "x"}}, "map"),
        ({**state, "brake_map": None}, "brake_map"),
        ({**state, "gamma": [[0.2] * 6, [0.2] * 5 + ["x"]]}, "gamma[1][5]"),
    ]:
        with pytest.raises(ValueError, match=re.escape(f"state field '{field}'")):
            law.load_state(bad)
        assert law.state_dict() == before
    fresh.load_state(None)
    assert fresh.needs_training() and fresh.beta[1][3] == 0.1


def test_stored_tables_beyond_this_runs_clamps_are_clamped_on_load() -> None:
    """The clamps are params, not in the fingerprint: a state of a run with wider clamps
    loads with each beta in [beta_min, beta_max] and each gamma in [0, gamma_max]."""
    wide = _trained(beta_max=0.9, gamma_max=5.0)
    state = json.loads(json.dumps(wide.state_dict()))
    state["beta"][1][3], state["beta"][0][2], state["beta"][0][4] = 0.9, 0.01, 0.3
    state["gamma"][1][3], state["gamma"][0][1] = 4.0, 0.5
    narrow = _trained(beta0=0.1, beta_min=0.05, beta_max=0.5, gamma_max=2.0)
    assert narrow.state_fingerprint() == wide.state_fingerprint()
    narrow.load_state(state)
    assert narrow.beta[1][3] == 0.5 and narrow.beta[0][2] == 0.05  # clamped both ways
    assert narrow.beta[0][4] == 0.3 and narrow.beta[1][0] == 0.1  # within: as stored
    assert narrow.gamma[1][3] == 2.0 and narrow.gamma[0][1] == 0.5
    assert narrow.events == state["events"] and narrow.braked.map is not None


def test_registry_protocols_and_params() -> None:
    cfg = ControllerConfig(method="aic-brake", laws={"aic-brake": {"beta0": 0.2, "k_up": 0.1}})
    law = registry.build_law("aic-brake", cfg)
    assert isinstance(law, PlanningLaw) and isinstance(law, TrainableLaw)
    assert isinstance(law, StatefulLaw) and registry.plugin("aic-brake").kind == "trainable"
    assert law.params.beta0 == 0.2 and law.status()["k_up"] == 0.1
    with pytest.raises(ValueError, match="beta0 must be within"):
        ControllerConfig(method="aic-brake", laws={"aic-brake": {"beta0": 0.9}})
    with pytest.raises(ValueError, match="unknown key"):
        ControllerConfig(method="aic-brake", laws={"aic-brake": {"beta": 0.2}})
