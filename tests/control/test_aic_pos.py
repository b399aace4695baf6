"""aic-pos: the angle bin and rest state of a decision, the kernel's weights, the
shared update, the cold start, the state and its refusals (hand-computed values)."""

from __future__ import annotations

import json
import math
import re

import pytest

from aicd.control import registry
from aicd.control.aic_pos import AICPos, kernel_weights
from aicd.control.aicmap import AICMap
from aicd.control.config import ControllerConfig
from aicd.control.protocols import LawContext, StatefulLaw, TrainableLaw

from .conftest import P25, TRAIN_DISPL, TRAIN_PULSES


def _ctx(e: float, y: int = 0, last_p: float = 0.0) -> LawContext:
    return LawContext(e, y, y + round(e), 0, math.inf, 0, last_p)


def _trained(**kw: object) -> AICPos:
    law = AICPos(**kw)  # type: ignore[arg-type]
    law.train(TRAIN_PULSES, TRAIN_DISPL)
    return law


def test_the_kernel_is_a_gaussian_over_whole_bins_around_the_circle() -> None:
    e2, e05 = math.exp(-2.0), math.exp(-0.5)
    assert kernel_weights(16, 1.0) == [(-2, e2), (-1, e05), (0, 1.0), (1, e05), (2, e2)]
    assert kernel_weights(16, 0.0) == [(0, 1.0)]
    assert kernel_weights(1, 3.0) == [(0, 1.0)]
    # 4 bins, sigma 2: radius 4 is cut at 2, and the opposite bin counted once
    assert [k for k, _ in kernel_weights(4, 2.0)] == [-1, 0, 1, 2]
    assert kernel_weights(4, 2.0)[3][1] == pytest.approx(math.exp(-0.5))
    assert len(kernel_weights(16, 2.0)) == 9


def test_the_bin_is_the_middle_of_the_move_and_the_state_the_last_pulses_sign() -> None:
    law = AICPos()  # 16 bins of 1000 counts
    assert law.cell(_ctx(2000, y=0)) == (0, 1)  # middle at 1000
    assert law.cell(_ctx(1999, y=0)) == (0, 0)  # middle at 999.5
    assert law.cell(_ctx(-1000, y=-500)) == (0, 15)  # -1000 mod 16000 = 15000
    assert law.cell(_ctx(10, y=16000 * 3 + 4995)) == (0, 5)  # whole turns do not count
    assert law.cell(_ctx(-10, y=100, last_p=250.0)) == (1, 0)  # a reversal
    assert law.cell(_ctx(10, y=100, last_p=250.0)) == (0, 0)  # the same way
    assert law.cell(_ctx(10, y=100, last_p=-1.0)) == (1, 0)
    assert AICPos(directions=False).cell(_ctx(10, y=100, last_p=-1.0)) == (0, 0)


def test_the_cold_start_puts_the_1d_training_in_every_map() -> None:
    law = _trained()
    assert law.maps is not None and len(law.maps) == 2 and len(law.maps[1]) == 16
    for row in law.maps:
        for m in row:
            assert m.p.tolist() == pytest.approx(P25, abs=1)
    assert law.next_pulse(_ctx(10)) == pytest.approx(280, abs=1)  # eq. 25's p at d = 10


def test_an_update_reaches_the_neighbours_by_the_kernels_weight() -> None:
    law = _trained(kernel_bins=1.0, direction_share=0.5, lam=0.2)
    assert law.maps is not None
    ref = law.maps[0][0].copy()
    ctx = _ctx(-300, y=3150, last_p=500.0)  # middle 3000: bin 3; reversal: state 1
    law.observe(ctx, law.next_pulse(ctx), -60.0)
    for state, share in ((1, 1.0), (0, 0.5)):
        for bin_, w in ((3, 1.0), (2, math.exp(-0.5)), (4, math.exp(-0.5)), (1, math.exp(-2)),
                        (5, math.exp(-2))):  # fmt: skip
            expect = ref.copy()
            expect.update(-300, -60.0, 0.2 * w * share, "enhanced", guard="limit")
            assert law.maps[state][bin_].p.tolist() == expect.p.tolist(), (state, bin_)
        for bin_ in (0, 6, 15):
            assert law.maps[state][bin_].p.tolist() == ref.p.tolist()
    st = law.status()
    assert st["last"]["maps_updated"] == 10 and st["updates"][1][3] == 1
    assert sum(map(sum, st["updates"])) == 1 and st["pulses"] == 1


def test_no_sharing_updates_one_map_like_plain_aic() -> None:
    law = _trained(kernel_bins=0.0, direction_share=0.0)
    assert law.maps is not None
    ref = law.maps[0][7].copy()
    law.observe(_ctx(50, y=7000), 1000.0, 12.0)
    ref.update(50, 12.0, 0.1, "enhanced", guard="limit")
    assert law.maps[0][7].p.tolist() == ref.p.tolist()
    changed = [(s, b) for s in range(2) for b in range(16)
               if law.maps[s][b].p.tolist() != law.maps[1][0].p.tolist()]  # fmt: skip
    assert changed == [(0, 7)]


def test_state_round_trip_fingerprint_and_refusals() -> None:
    law = _trained()
    law.observe(_ctx(50, y=7000), 1000.0, 12.0)
    state = json.loads(json.dumps(law.state_dict()))
    assert (state["law"], state["version"], len(state["maps"])) == ("aic-pos", 1, 2)
    fresh = AICPos()
    assert fresh.state_dict() is None and fresh.needs_training()
    fresh.load_state(state)
    assert fresh.state_dict() == law.state_dict()
    fp = law.state_fingerprint()
    assert fp.startswith("aic-pos/state-v1/d_grid=-100000,") and fp.endswith(
        "/bins=16/counts_per_rev=16000/states=2"
    )
    assert AICPos(n_bins=8).state_fingerprint() != fp
    other_grid = AICMap.from_training(TRAIN_PULSES, TRAIN_DISPL, [-1e3, -1, 0, 1, 1e3]).to_dict()
    bad_map = json.loads(json.dumps(state))
    bad_map["maps"][0][3]["p_us"][2] = 1e9
    grid = json.loads(json.dumps(state))
    grid["maps"][1][2] = other_grid
    before = law.state_dict()
    for bad, field in [
        ({**state, "maps": state["maps"][:1]}, "maps"),
        ({**state, "maps": [state["maps"][0], state["maps"][1][:3]]}, "maps[1]"),
        (bad_map, "maps[0][3]"),
        (grid, "maps[1][2]"),
        ({**state, "law": "aic"}, "law"),
        ({"law": "aic-pos", "version": 1}, "maps"),
    ]:
        with pytest.raises(ValueError, match=re.escape(f"state field '{field}'")):
            law.load_state(bad)
        assert law.state_dict() == before


def test_params_from_the_config_and_bad_values() -> None:
    cfg = ControllerConfig(
        method="aic-pos", laws={"aic-pos": {"n_bins": 8, "kernel_bins": 0, "aic": {"lam": 0.3}}}
    )
    law = registry.build_law("aic-pos", cfg)
    assert isinstance(law, TrainableLaw) and isinstance(law, StatefulLaw)
    assert (law.n_bins, law.kernel_bins, law.lam, law.counts_per_rev) == (8, 0.0, 0.3, 16000)
    assert registry.plugin("aic-pos").kind == "trainable"
    with pytest.raises(ValueError, match=r"laws\.aic-pos\.n_bins"):
        ControllerConfig(method="aic-pos", laws={"aic-pos": {"n_bins": 0}})
    with pytest.raises(ValueError, match="update_guard must be one of"):
        AICPos(update_guard="raise")
    with pytest.raises(ValueError, match="direction_share must be in"):
        AICPos(direction_share=1.5)
    with pytest.raises(RuntimeError, match="aic-pos has no maps"):
        AICPos().next_pulse(_ctx(10))
    law = _trained()
    before = law.state_dict()
    with pytest.raises(ValueError, match="e_f"):
        law.observe(_ctx(10), 100.0, math.nan)
    assert law.state_dict() == before
