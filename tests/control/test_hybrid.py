"""The hybrid law (PID, then AIC): its params, rule, state and status."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from aicd.control import registry
from aicd.control.aic import AICController
from aicd.control.config import ControllerConfig
from aicd.control.hybrid import Hybrid, HybridParams
from aicd.control.pid import PID
from aicd.control.protocols import HandOver, HybridLaw, StatefulLaw, TrainableLaw

from .conftest import P25, TRAIN_DISPL, TRAIN_PULSES


def _trained() -> Hybrid:
    law = Hybrid.from_params(HybridParams())
    law.impulse_phase().train(TRAIN_PULSES, TRAIN_DISPL)
    return law


def test_built_from_the_registry_with_its_params() -> None:
    cfg = ControllerConfig(
        method="hybrid",
        laws={"hybrid": {"band_counts": 30, "stall_samples": 7, "max_s": 0.4,
                         "pid": {"ti_s": 0.02}, "aic": {"lam": 0.3}}},
    )  # fmt: skip
    law = registry.build_law("hybrid", cfg)
    assert isinstance(law, HybridLaw) and isinstance(law, StatefulLaw)
    assert registry.plugin("hybrid").kind == "hybrid"
    assert law.hand_over() == HandOver(30.0, 7, 0.4)
    assert isinstance(law.sample_phase(), PID) and law.sample_phase().ti_s == 0.02
    # the engine trains a hybrid through its impulse phase (lawbook: a TrainableLaw)
    assert isinstance(law.impulse_phase(), TrainableLaw) and law.impulse_phase().lam == 0.3


@pytest.mark.parametrize(
    ("params", "key"),
    [({"band": 3}, "band"), ({"band_counts": -1}, "band_counts"),
     ({"stall_samples": 1.5}, "stall_samples"), ({"aic": {"lam": 2}}, "aic.lam")],
)  # fmt: skip
def test_bad_params_are_refused_naming_the_key(params: dict[str, object], key: str) -> None:
    with pytest.raises(ValidationError, match=f"laws.hybrid.{key}"):
        ControllerConfig(method="hybrid", laws={"hybrid": params})


def test_state_is_the_aic_parts_map_and_round_trips() -> None:
    law = _trained()
    assert law.state_dict() is not None
    state = json.loads(json.dumps(law.state_dict()))
    assert (state["law"], state["version"]) == ("hybrid", 1)
    assert state["map"]["p_us"] == pytest.approx(P25, abs=1)  # eq. 24-25 of the source
    fresh = Hybrid.from_params(HybridParams())
    assert fresh.state_dict() is None and fresh.impulse_phase().needs_training()
    fresh.load_state(state)
    assert fresh.state_dict() == law.state_dict()
    assert fresh.state_fingerprint() == law.state_fingerprint()
    assert law.state_fingerprint().startswith("hybrid/state-v1/d_grid=-100000,-10000,")
    fresh.load_state(None)
    assert fresh.impulse_phase().needs_training()


def test_bad_states_are_refused_naming_the_field_and_change_nothing() -> None:
    law = _trained()
    before = law.state_dict()
    assert before is not None
    bad_map = json.loads(json.dumps(before))
    bad_map["map"]["p_us"][3] = 1e9  # not monotone
    for state, field in [
        ({**before, "law": "aic"}, "law"),
        ({**before, "version": 2}, "version"),
        ({**before, "extra": 1}, "extra"),
        ({"law": "hybrid", "version": 1}, "map"),
        (bad_map, "map"),
    ]:
        with pytest.raises(ValueError, match=f"state field '{field}'"):
            law.load_state(state)
        assert law.state_dict() == before


def test_status_shows_the_rule_and_both_parts() -> None:
    st = _trained().status()
    assert (st["band_counts"], st["stall_samples"], st["max_s"]) == (10.0, 20, 1.0)
    assert st["pid"]["integral_v"] == 0.0 and st["pid"]["k_v_per_count"] == 0.024
    assert st["aic"]["needs_training"] is False and st["aic"]["map"]["d_counts"][0] == -1e5


def test_a_bad_rule_or_part_is_refused() -> None:
    with pytest.raises(ValueError, match="hand-over values must be >= 0"):
        Hybrid(PID(), AICController(), HandOver(-1.0))
    with pytest.raises(TypeError, match="pid must be a PID"):
        Hybrid(AICController(), AICController(), HandOver())  # type: ignore[arg-type]
