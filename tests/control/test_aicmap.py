"""AICMap: training (eq. 22–25), square-root fit (eq. 43–46), clamp, persistence, bad input."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicd.control import AICMap, envelope_us, stability_b

from .conftest import D25, P25, TRAIN_DISPL, TRAIN_PULSES


def test_training_reproduces_eq_24_to_the_microsecond() -> None:
    m = AICMap.from_training(TRAIN_PULSES, TRAIN_DISPL, D25)
    assert m.d.tolist() == D25
    assert np.max(np.abs(m.p - np.array(P25))) <= 0.5  # rounds to eq. 24 exactly
    assert np.round(m.p).tolist() == P25
    # the printed eq. 23 pairing (signs swapped from the third entry) does not
    printed = [-1, 1, -32, 46, -800, 806, -9336, 9109, -99185, 96848]
    with pytest.raises(ValueError, match="against the pulse's sign"):
        AICMap.from_training(TRAIN_PULSES, printed, D25)


def test_training_details() -> None:
    # a pulse that did not move is dropped; equal displacements average their pulses
    m = AICMap.from_training([50, 100, 120, 1000, -100], [0, 2, 2, 40, -3], [-1, 0, 1, 10, 100])
    assert m.p.tolist() == pytest.approx([-100 / 3, 0, 55, 110 + 8 / 38 * 890, 110 + 98 / 38 * 890])
    with pytest.raises(ValueError, match="not monotone"):
        AICMap.from_training([100, 1000, -100], [50, 40, -3], D25)
    with pytest.raises(ValueError, match="no training pair moved negative"):
        AICMap.from_training([100, 1000], [1, 40], D25)
    with pytest.raises(ValueError, match="pair up"):
        AICMap.from_training([100, 1000], [1], D25)


def test_square_root_fit_of_eq_43_to_45() -> None:
    m = AICMap(D25, P25)
    nz = [(d, p) for d, p in zip(D25, P25, strict=True) if d != 0]
    a = sum(abs(p) / math.sqrt(abs(d)) for d, p in nz) / 12
    assert a == pytest.approx(843.540, abs=1e-3)  # eq. 44 on eq. 25
    assert m.a == pytest.approx(a)
    assert m.sensitivity(1) == pytest.approx(a / 2) == pytest.approx(421.770, abs=1e-3)
    assert m.sensitivity(-1) == m.sensitivity(1) == m.sensitivity(0)  # µ(0) = A/2
    assert m.sensitivity(1e4) == pytest.approx(a / 200)
    assert m.sensitivity(-2500) == pytest.approx(a / 100)
    assert m.sensitivity(0.25) == pytest.approx(a / 2)  # below one count


def test_sensitivity_filter_eq_46() -> None:
    m = AICMap(D25, P25, "linear", alpha=0.25)
    a0 = m.a
    m.update(50.0, 5.0, 1.0)
    a1_fit = float(np.mean(np.abs(np.delete(m.p, 6)) / np.sqrt(np.abs(np.delete(m.d, 6)))))
    assert m.a == pytest.approx(a0)  # (1-α)A0 + α·fit(map before the update) = A0
    assert m.sensitivity(4) == pytest.approx((0.75 * a0 + 0.25 * a1_fit) / 4)
    m.update(50.0, 5.0, 1.0)
    assert m.a == pytest.approx(0.75 * a0 + 0.25 * a1_fit)


def test_stability_b_helper() -> None:
    b = stability_b(0.32, 0.1, 1e-3)
    assert b == pytest.approx((0.32 / 0.1) * 0.22 / 1e-3 * 16000 / (2 * math.pi) * 1e-12)
    with pytest.raises(ValueError, match="tau_f_min_nm < tau_a_max_nm"):
        stability_b(0.1, 0.2, 1e-3)
    with pytest.raises(ValueError, match="inertia"):
        stability_b(0.32, 0.1, 0.0)


@settings(max_examples=60, deadline=None)
@given(
    b=st.floats(1e-8, 1e-4),
    e=st.floats(-2e5, 2e5).filter(lambda v: v != 0),
    mode=st.sampled_from(["loglog", "linear", "nearest", "pchip"]),
)
def test_clamp_keeps_pulses_in_the_envelope(b: float, e: float, mode: str) -> None:
    m = AICMap(D25, P25, mode, stability_b=b)
    p = m.lookup(e)
    assert abs(p) <= envelope_us(e, b) * (1 + 1e-12)
    assert np.sign(p) == np.sign(e) or p == 0.0


@settings(max_examples=60, deadline=None)
@given(
    b=st.floats(1e-7, 1e-5),
    e_i=st.sampled_from([-3000.0, -40.0, -2.0, 3.0, 77.0, 500.0, 5e4]),
    e_f=st.floats(-50, 50),
)
def test_clamp_applies_to_updates(b: float, e_i: float, e_f: float) -> None:
    m = AICMap(D25, P25, "loglog", stability_b=b)
    m.update(e_i, e_f, 0.5, guard="limit")
    env = 2 * np.sqrt(np.abs(m.d) / b)
    assert np.all(np.abs(m.p) <= env * (1 + 1e-12))
    assert np.all(np.diff(m.p) > 0)


def test_dict_round_trip() -> None:
    m = AICMap(D25, P25, "pchip", alpha=0.3, stability_b=2e-6)
    m.update(300.0, -12.0, 0.1)
    data = m.to_dict()
    assert data["version"] == 1 and data["format"] == "aicd.aicmap"
    back = AICMap.from_dict(copy.deepcopy(data))
    assert back.to_dict() == data
    assert back.lookup(777.0) == m.lookup(777.0)
    assert back.sensitivity(5.0) == m.sensitivity(5.0)


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda d: d.update(version=2), "version"),
        (lambda d: d.update(extra=1), "unknown keys"),
        (lambda d: d.pop("interp"), "missing keys"),
        (lambda d: d.update(counters={"applied": -1}), "counters"),
        (lambda d: d.update(p_us=[0.0] * 13), "strictly increasing"),
    ],
)
def test_bad_dicts(mutate: Any, match: str) -> None:
    data = AICMap(D25, P25).to_dict()
    mutate(data)
    with pytest.raises(ValueError, match=match):
        AICMap.from_dict(data)


@pytest.mark.parametrize(
    ("d", "p", "kw", "exc", "match"),
    [
        ([0, 1, math.nan], [0, 1, 2], {}, ValueError, r"d must be finite; d\[2\]"),
        ([0, 1, 2], [0, 1, math.inf], {}, ValueError, "p must be finite"),
        ([0, 2, 1], [0, 1, 2], {}, ValueError, "d must be strictly increasing"),
        ([0, 1, 1], [0, 1, 2], {}, ValueError, "d must be strictly increasing"),
        ([0, 1, 2], [0, 2, 1], {}, ValueError, "p must be strictly increasing"),
        ([-1, 1, 2], [1, 2, 3], {}, ValueError, "p must be strictly increasing"),
        ([0, 1, 2], [1, 2, 3], {}, ValueError, "p at d = 0 must be 0"),
        ([0, 1], [0, 1, 2], {}, ValueError, "same length"),
        ([0, 1, 2], [0, 1, 2], {"interp": "cubic"}, ValueError, "interp must be one of"),
        ([0, 1, 2], [0, 1, 2], {"alpha": 1.5}, ValueError, "alpha"),
        ([0, 1, 2], [0, 1, 2], {"stability_b": -1.0}, ValueError, "stability_b"),
        (["a"], [0], {}, TypeError, "d must be a sequence of numbers"),
        ([], [], {}, ValueError, "non-empty"),
    ],
)
def test_bad_tables(d: Any, p: Any, kw: dict[str, Any], exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        AICMap(d, p, **kw)


def test_bad_calls_change_nothing() -> None:
    m = AICMap(D25, P25)
    before = m.to_dict()
    bad: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"e_i": math.nan, "e_f": 1.0, "lam": 0.1}, ValueError, "e_i must be finite"),
        ({"e_i": 5.0, "e_f": math.inf, "lam": 0.1}, ValueError, "e_f must be finite"),
        ({"e_i": 5.0, "e_f": 1.0, "lam": 1.5}, ValueError, r"lam must be in \[0, 1\]"),
        ({"e_i": 5.0, "e_f": 1.0, "lam": -0.1}, ValueError, r"lam must be in \[0, 1\]"),
        ({"e_i": 5.0, "e_f": 1.0, "lam": 0.1, "distribution": "two"}, ValueError, "distribution"),
        ({"e_i": 5.0, "e_f": 1.0, "lam": 0.1, "guard": "clip"}, ValueError, "guard"),
        ({"e_i": 0.0, "e_f": 1.0, "lam": 0.1}, ValueError, "pinned"),
        ({"e_i": "5", "e_f": 1.0, "lam": 0.1}, TypeError, "e_i must be a real number"),
    ]
    for kwargs, exc, match in bad:
        with pytest.raises(exc, match=match):
            m.update(**kwargs)
    for x in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="e must be finite"):
            m.lookup(x)
        with pytest.raises(ValueError, match="e must be finite"):
            m.sensitivity(x)
    assert m.to_dict() == before
    assert m.last_update is None


def test_a_pulse_that_never_moves_cannot_make_the_map_unsavable() -> None:
    # The cold start's map when the ±100/±1000 µs training pulses moved nothing: d = ±1 and
    # ±10 are extrapolated (54 and 543 µs). A 54 µs pulse at e = 1 moves nothing, so every
    # update pushes p(1) toward p(10), which it may not pass: the "limit" guard halves the
    # gap each time. Without a floor the two points became equal after ~50 pulses and the
    # store refused the map ("p[7] = 543.478 >= p[8] = 543.478").
    d = [-1e4, -1e3, -100.0, -10.0, -1.0, 1.0, 10.0, 100.0, 1e3, 1e4]
    p = [-26925.6, -5434.8, -2000.0, -543.478, -54.348, 54.348, 543.478, 5434.78, 26925.6, 191622.7]
    m = AICMap(d, p, "loglog")
    for _ in range(300):
        m.update(1.0, 1.0, 1.0, guard="limit")
    gaps = np.diff(m.p)
    assert gaps.min() >= 1e-3 * (1 - 1e-9)
    assert m.p[5] > 543.478 - 1e-3 - 1e-6 and m.p[6] == 543.478
    assert m.counters["limited"] > 0
    back = AICMap.from_dict(copy.deepcopy(m.to_dict()))
    assert np.array_equal(back.p, m.p)
