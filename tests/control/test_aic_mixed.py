"""aic-mixed: the hold table over position (hand-computed knots, steps and clamps), the
map learning as AIC's, the state and its refusals."""

from __future__ import annotations

import json
import math
import re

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


def _at(r: int, y: int) -> LawContext:
    """A decision at rest at ``y`` for the reference ``r``."""
    return LawContext(float(r - y), y, r, 0, math.inf, 0, 0.0)


def test_the_hold_is_interpolated_between_knots_of_the_reference() -> None:
    law = _trained(hold_bin_counts=1000)
    law.holds = {2: 0.2, 3: 0.4, -1: -0.1}
    assert law.knots(2250) == (2, 0.25) and law.knots(-500) == (-1, 0.5)
    assert law.hold_at(2250) == pytest.approx(0.75 * 0.2 + 0.25 * 0.4)
    assert law.hold_at(-500) == pytest.approx(0.5 * -0.1)  # knot 0 not learned: 0
    assert law.hold_effort(_at(2250, 0)) == law.hold_at(2250)  # the reference's, not y's
    assert law.hold_at(7000) == 0.0


def test_a_lesson_moves_the_two_knots_by_their_weights_clamped() -> None:
    law = _trained(k_i=0.001, error_clamp_counts=20, hold_limit=0.05, hold_bin_counts=1000)
    ctx = _at(2250, 2000)
    law.observe(ctx, law.next_pulse(ctx), 12.0)  # 12 counts short of 2250
    assert law.holds == {2: pytest.approx(0.009), 3: pytest.approx(0.003)}
    law.observe(ctx, 500.0, -300.0)  # clamped to -20 counts
    assert law.holds == {2: pytest.approx(0.009 - 0.015), 3: pytest.approx(0.003 - 0.005)}
    for _ in range(10):
        law.observe(ctx, 500.0, 100.0)
    assert law.holds[2] == 0.05  # hold_limit (0.009 - 0.015 + 10 x 0.015, clamped)
    assert law.holds[3] == pytest.approx(-0.002 + 10 * 0.005)
    st = law.status()
    assert st["hold_updates"] == 12 and st["last"]["knot"] == 2 and st["holds"]["2"] == 0.05
    on_knot = _trained(k_i=0.001, hold_bin_counts=1000)
    on_knot.observe(_at(3000, 2990), 100.0, 5.0)
    assert on_knot.holds == {3: pytest.approx(0.005)}  # f = 0: the next knot is not touched


def test_one_hold_when_the_bins_are_off_and_no_clamps() -> None:
    law = _trained(k_i=0.01, error_clamp_counts=0, hold_limit=0, hold_bin_counts=0)
    law.observe(_at(-4321, -4300), 100.0, 30.0)
    assert law.holds == {0: 0.3} and law.hold_at(8000) == 0.3
    law.observe(_at(10, 0), 100.0, 150.0)  # no error clamp; the hold clamp 0 = off: ±1
    assert law.holds == {0: 1.0}


def test_the_map_learns_as_aics_with_the_hold_on() -> None:
    law, ref = _trained(), _trained()
    ctx = _at(-700, 0)
    p = law.next_pulse(ctx)
    assert p == ref.aic.next_pulse(ctx)
    law.observe(ctx, p, 25.0)
    ref.aic.observe(ctx, p, 25.0)
    assert law.map is not None and ref.map is not None
    assert law.map.p.tolist() == ref.map.p.tolist()
    # defaults: k_i 2e-3, error clamp 20 counts, knots every 1000 counts (-700: k -1, f 0.3)
    assert law.holds == {-1: pytest.approx(0.002 * 20 * 0.7), 0: pytest.approx(0.002 * 20 * 0.3)}


def test_bad_lessons_change_nothing() -> None:
    law = _trained()
    before = law.state_dict()
    for args in ((100.0, math.nan), (math.inf, 1.0)):
        with pytest.raises(ValueError, match=r"e_f|p_us"):
            law.observe(_at(50, 0), *args)
        assert law.state_dict() == before


def test_state_round_trip_and_refusals() -> None:
    law = _trained()
    law.observe(_at(1500, 1450), 900.0, 10.0)
    state = json.loads(json.dumps(law.state_dict()))
    assert state["holds"] == [[1, pytest.approx(0.01)], [2, pytest.approx(0.01)]]
    fresh = AICMixed()
    assert fresh.state_dict() is None and fresh.needs_training()
    fresh.load_state(state)
    assert fresh.state_dict() == law.state_dict() and fresh.hold_at(1500) == law.hold_at(1500)
    fp = law.state_fingerprint()
    assert fp.startswith("aic-mixed/state-v1/d_grid=-100000,")
    assert fp.endswith("/hold_bin_counts=1000")
    before = law.state_dict()
    for bad, field in [
        ({**state, "holds": [[1, 1.5]]}, "holds[0]"),  # not an effort: beyond full scale
        ({**state, "holds": [[1, -math.inf]]}, "holds[0]"),
        ({**state, "holds": [[1, 0.1], [1, 0.2]]}, "holds[1]"),  # a knot twice
        ({**state, "holds": [[1.5, 0.1]]}, "holds[0]"),
        ({**state, "holds": [[1, "x"]]}, "holds[0]"),
        ({**state, "holds": {}}, "holds"),
        ({**state, "hold_updates": -1}, "hold_updates"),
        ({**state, "map": None}, "map"),
        ({k: v for k, v in state.items() if k != "holds"}, "holds"),
    ]:
        with pytest.raises(ValueError, match=re.escape(f"state field '{field}'")):
            law.load_state(bad)
        assert law.state_dict() == before
    one = _trained(hold_bin_counts=0)
    with pytest.raises(ValueError, match="one hold"):
        one.load_state({**json.loads(json.dumps(one.state_dict())), "holds": [[2, 0.1]]})
    law.load_state(None)
    assert law.needs_training() and law.holds == {}


def test_a_stored_hold_beyond_this_runs_limit_is_clamped_on_load() -> None:
    """hold_limit is not in the fingerprint: a state learned with a higher limit loads,
    each knot clamped to this run's limit (its sign kept), the others as stored."""
    wide = _trained(hold_limit=0.9)
    state = json.loads(json.dumps(wide.state_dict()))
    state["holds"] = [[1, 0.8], [2, -0.7], [3, 0.1]]
    narrow = _trained(hold_limit=0.5)
    assert narrow.state_fingerprint() == wide.state_fingerprint()
    narrow.load_state(state)
    assert narrow.holds == {1: 0.5, 2: -0.5, 3: 0.1}
    unlimited = _trained(hold_limit=0)  # 0 = off: only full scale bounds it
    unlimited.load_state({**state, "holds": [[1, 1.0], [2, -0.95]]})
    assert unlimited.holds == {1: 1.0, 2: -0.95}


def test_registry_protocols_and_params() -> None:
    cfg = ControllerConfig(method="aic-mixed", laws={"aic-mixed": {"k_i": 1e-3}})
    law = registry.build_law("aic-mixed", cfg)
    assert isinstance(law, HoldingLaw) and isinstance(law, TrainableLaw)
    assert isinstance(law, StatefulLaw) and law.params.k_i == 1e-3
    with pytest.raises(ValueError, match=r"laws\.aic-mixed\.hold_limit"):
        ControllerConfig(method="aic-mixed", laws={"aic-mixed": {"hold_limit": 2}})
