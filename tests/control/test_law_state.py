"""StatefulLaw: AIC, the Y&T laws and the fixed law round-trip their state; a bad state
raises ValueError naming the field and changes nothing; fingerprints say what a state
belongs to."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import pytest

from aicd.control import make_controller
from aicd.control.protocols import LawContext, StatefulLaw

from .conftest import TRAIN_DISPL, TRAIN_PULSES

STEPS = [(2000.0, 150.0), (150.0, -12.0), (-12.0, 3.0), (-800.0, 40.0), (40.0, 0.0)]


def _law(name: str) -> Any:
    law = make_controller(name, **({"b": 9.8e-7} if name == "fixed" else {}))
    if name == "aic":
        law.train(TRAIN_PULSES, TRAIN_DISPL)
    return law


def _drive(law: Any, steps: list[tuple[float, float]]) -> list[float]:
    """Decide and observe each (e_i, e_f); return the pulses decided [µs]."""
    pulses = []
    for e_i, e_f in steps:
        ctx = LawContext.at_error(e_i)
        p = law.next_pulse(ctx)
        law.observe(ctx, p, e_f)
        pulses.append(p)
    return pulses


LAWS = ["aic", "yt-output", "yt-input", "yt-mrac", "fixed"]


@pytest.mark.parametrize("name", LAWS)
def test_state_round_trips_through_json_and_the_copy_behaves_the_same(name: str) -> None:
    law = _law(name)
    assert isinstance(law, StatefulLaw)
    _drive(law, STEPS)
    state = law.state_dict()
    assert state is not None and state["law"] == name and state["version"] == 1
    other = _law(name)
    other.load_state(json.loads(json.dumps(state)))  # what a store writes and reads
    assert other.state_dict() == state
    # the same state decides the same pulses and learns the same from here on
    more = [(600.0, -20.0), (-20.0, 1.0), (5000.0, 300.0)]
    assert _drive(other, more) == _drive(law, more)
    assert other.state_dict() == law.state_dict()


@pytest.mark.parametrize("name", ["aic", "yt-output", "yt-input", "yt-mrac"])
def test_nothing_learned_is_none_and_none_is_the_cold_start(name: str) -> None:
    cold = make_controller(name)
    assert cold.state_dict() is None
    law = _law(name)
    _drive(law, STEPS)
    law.load_state(None)
    assert law.state_dict() is None
    if name == "aic":
        assert law.needs_training()
    else:  # back to b0, counters zero: decides the cold start's pulse again
        ctx = LawContext.at_error(1000.0)
        assert law.next_pulse(ctx) == cold.next_pulse(ctx)
        assert law.status()["steps"] == 0


def _bad_states(name: str, good: dict[str, Any]) -> list[tuple[dict[str, Any], str]]:
    def edit(**changes: Any) -> dict[str, Any]:
        s = copy.deepcopy(good)
        for k, v in changes.items():
            if v is _DROP:
                del s[k]
            else:
                s[k] = v
        return s

    cases = [
        (edit(law="other"), "'law'"),
        (edit(version=2), "'version'"),
        (edit(extra=1.0), "'extra'"),
    ]
    field = {"aic": "map", "yt-output": "theta", "yt-input": "f_inv", "yt-mrac": "a"}.get(name, "b")
    cases.append((edit(**{field: _DROP}), repr(field)))
    cases.append((edit(**{field: math.nan} if name != "aic" else {field: {"p_us": []}}), field))
    if name == "aic":
        broken = copy.deepcopy(good["map"])
        broken["p_us"] = list(reversed(broken["p_us"]))  # not monotone
        cases.append((edit(map=broken), "'map'"))
    elif name == "fixed":
        cases.append((edit(b=-1.0), "'b'"))
        cases.append((edit(b_source="guess"), "'b_source'"))
    else:
        cases.append((edit(steps=-1), "'steps'"))
        cases.append((edit(steps=True), "'steps'"))
    return cases


_DROP = object()


@pytest.mark.parametrize("name", LAWS)
def test_a_bad_state_names_the_field_and_changes_nothing(name: str) -> None:
    law = _law(name)
    _drive(law, STEPS)
    good = law.state_dict()
    assert good is not None
    before = json.dumps(law.status(), sort_keys=True, default=str)
    for bad, field in [*_bad_states(name, good), ([1, 2], "mapping")]:  # type: ignore[list-item]
        with pytest.raises(ValueError, match=field):
            law.load_state(bad)
        assert json.dumps(law.status(), sort_keys=True, default=str) == before
        assert law.state_dict() == good


def test_fingerprints_name_the_law_the_schema_and_the_aic_grid() -> None:
    assert make_controller("aic").state_fingerprint() == (
        "aic/state-v1/d_grid=-100000,-10000,-1000,-100,-10,-1,0,1,10,100,1000,10000,100000"
    )
    ten = make_controller("aic", d_grid=[-1e4, -1.0, 1.0, 1e4])
    assert ten.state_fingerprint() == "aic/state-v1/d_grid=-10000,-1,1,10000"
    assert make_controller("yt-input").state_fingerprint() == "yt-input/state-v1"
    assert make_controller("yt-mrac").state_fingerprint() == "yt-mrac/state-v1"
    assert make_controller("fixed", b=1e-6).state_fingerprint() == "fixed/state-v1"
    # the fingerprint is of the shape, not of the learned values
    law = _law("yt-output")
    fp = law.state_fingerprint()
    _drive(law, STEPS)
    assert law.state_fingerprint() == fp
