"""aic-mixed: the integral hold (hand-computed steps and clamps), the map learning as
AIC's, the state and its refusals."""

from __future__ import annotations

import json
import math

import pytest

from aicd.control import registry
from aicd.control.aic_mixed import AICMixed, MixedParams
from aicd.control.config import ControllerConfig
from aicd.control.protocols import HoldingLaw, LawContext, StatefulLaw, TrainableLaw

from .conftest import TRAIN_DISPL, TRAIN_PULSES


def _trained(**kw: object) -> AICMixed:
    law = AICMixed(MixedParams.model_validate(kw))
    law.train(TRAIN_PULSES, TRAIN_DISPL)
    return law


def test_the_hold_integrates_the_resting_errors_and_is_clamped() -> None:
    law = _trained(k_i=0.001, hold_limit=0.05)
    ctx = LawContext.at_error(200)
    assert law.hold_effort(ctx) == 0.0
    law.observe(ctx, law.next_pulse(ctx), 30.0)
    assert law.hold_effort(ctx) == pytest.approx(0.03)
    law.observe(ctx, 500.0, -12.0)
    assert law.hold_effort(ctx) == pytest.approx(0.018)
    law.observe(ctx, 500.0, 100.0)
    assert law.hold_effort(ctx) == 0.05  # clamped at hold_limit
    law.observe(ctx, 500.0, -1000.0)
    assert law.hold_effort(ctx) == -0.05
    st = law.status()
    assert st["hold_updates"] == 4 and st["last"] == {"e_f": -1000.0, "hold_before": 0.05,
                                                      "hold": -0.05}  # fmt: skip
    off = _trained(k_i=0.01, hold_limit=0.0)  # 0 = off: the full scale
    off.observe(ctx, 500.0, 150.0)
    assert off.hold_effort(ctx) == 1.0


def test_the_map_learns_as_aics_with_the_hold_on() -> None:
    law, ref = _trained(), _trained()
    ctx = LawContext.at_error(-700)
    p = law.next_pulse(ctx)
    assert p == ref.aic.next_pulse(ctx)
    law.observe(ctx, p, 25.0)
    ref.aic.observe(ctx, p, 25.0)
    assert law.map is not None and ref.map is not None
    assert law.map.p.tolist() == ref.map.p.tolist()
    assert law.hold_effort(ctx) == pytest.approx(5e-4 * 25.0)  # the default k_i


def test_bad_lessons_change_nothing() -> None:
    law = _trained()
    before = law.state_dict()
    for args in ((100.0, math.nan), (math.inf, 1.0)):
        with pytest.raises(ValueError, match=r"e_f|p_us"):
            law.observe(LawContext.at_error(50), *args)
        assert law.state_dict() == before


def test_state_round_trip_and_refusals() -> None:
    law = _trained(k_i=0.002)
    law.observe(LawContext.at_error(50), 900.0, 40.0)
    state = json.loads(json.dumps(law.state_dict()))
    assert state["hold_effort"] == pytest.approx(0.08) and state["hold_updates"] == 1
    fresh = AICMixed(MixedParams(k_i=0.002))
    assert fresh.state_dict() is None and fresh.needs_training()
    fresh.load_state(state)
    assert fresh.state_dict() == law.state_dict() and fresh.hold == pytest.approx(0.08)
    assert law.state_fingerprint().startswith("aic-mixed/state-v1/d_grid=-100000,")
    before = law.state_dict()
    for bad, field in [
        ({**state, "hold_effort": 0.9}, "hold_effort"),  # beyond the 0.6 limit
        ({**state, "hold_effort": "x"}, "hold_effort"),
        ({**state, "hold_updates": -1}, "hold_updates"),
        ({**state, "map": None}, "map"),
        ({k: v for k, v in state.items() if k != "hold_effort"}, "hold_effort"),
    ]:
        with pytest.raises(ValueError, match=f"state field '{field}'"):
            law.load_state(bad)
        assert law.state_dict() == before
    law.load_state(None)
    assert law.needs_training() and law.hold == 0.0


def test_registry_protocols_and_params() -> None:
    cfg = ControllerConfig(method="aic-mixed", laws={"aic-mixed": {"k_i": 1e-3}})
    law = registry.build_law("aic-mixed", cfg)
    assert isinstance(law, HoldingLaw) and isinstance(law, TrainableLaw)
    assert isinstance(law, StatefulLaw) and law.params.k_i == 1e-3
    with pytest.raises(ValueError, match=r"laws\.aic-mixed\.hold_limit"):
        ControllerConfig(method="aic-mixed", laws={"aic-mixed": {"hold_limit": 2}})
