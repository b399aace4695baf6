"""Update distributions (eq. 47–62): pass-through claims per mode, worked numbers, guards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from aicd.control import AICMap, MapUpdateError
from aicd.control.distribution import enhanced_weights

from .conftest import D25, P25

A25 = float(np.mean([abs(p) / math.sqrt(abs(d)) for d, p in zip(D25, P25, strict=True) if d]))
SEGMENTS = [(10.0, 100.0), (100.0, 1e3), (1e3, 1e4), (-1e3, -100.0), (-10.0, -1.0), (1.0, 10.0)]


def _point(seg: tuple[float, float], xi: float, mode: str) -> float:
    lo, hi = seg
    if mode == "loglog":
        return math.copysign(abs(lo) ** (1 - xi) * abs(hi) ** xi, lo)
    return lo + xi * (hi - lo)


@settings(max_examples=60, deadline=None)
@given(
    xi=st.floats(0.0, 1.0, exclude_max=True),
    seg=st.sampled_from(SEGMENTS),
    e_f=st.floats(-5.0, 5.0),
)
def test_enhanced_split_passes_through_the_pro_forma_point_linear(
    xi: float, seg: tuple[float, float], e_f: float
) -> None:
    m = AICMap(D25, P25, "linear")
    e_i = _point(seg, xi, "linear")
    assume(e_i != seg[1])
    try:
        r = m.update(e_i, e_f, 1.0, "enhanced")
    except MapUpdateError:
        assume(False)
    assert r.xi == pytest.approx(xi, abs=1e-9)
    assert m.lookup(e_i) == pytest.approx(r.p_gamma_us + r.upsilon_us, rel=1e-9, abs=1e-6)
    wl, wr = enhanced_weights(r.xi)
    assert (1 - r.xi) * wl + r.xi * wr == pytest.approx(1.0)  # eq. 54


@pytest.mark.parametrize("mode", ["loglog", "pchip", "nearest"])
def test_enhanced_pass_through_only_at_knots_in_other_modes(mode: str) -> None:
    # ξ = 0 (a knot): every mode passes through
    m = AICMap(D25, P25, mode)
    r = m.update(100.0, 4.0, 1.0, "enhanced")
    assert m.lookup(100.0) == pytest.approx(r.p_gamma_us + r.upsilon_us)
    # ξ inside the segment: loglog / pchip / nearest miss (documented in distribution.py)
    m = AICMap(D25, P25, mode)
    e_i = 40.0 if mode != "nearest" else 30.0
    r = m.update(e_i, 10.0, 1.0, "enhanced")
    target = r.p_gamma_us + r.upsilon_us
    assert abs(m.lookup(e_i) - target) > 1e-3 * abs(r.upsilon_us)


def test_loglog_uses_the_lookup_fraction() -> None:
    m = AICMap(D25, P25, "loglog")
    r = m.update(math.sqrt(1000.0), 3.0, 0.1)
    assert r.xi == pytest.approx(0.5)  # log fraction, not (31.6-10)/90


@pytest.mark.parametrize("mode", ["loglog", "linear", "nearest", "pchip"])
@pytest.mark.parametrize("e_i", [3.0, 40.0, -700.0, 2.5e4])
def test_global_amplification_passes_through_in_every_mode(mode: str, e_i: float) -> None:
    m = AICMap(D25, P25, mode)
    r = m.update(e_i, 0.2 * e_i, 1.0, "global")
    ag = (r.p_gamma_us + r.upsilon_us) / r.p_gamma_us  # eq. 50
    np.testing.assert_allclose(m.p, ag * np.array(P25, dtype=float))  # eq. 51, λ = 1
    assert m.lookup(e_i) == pytest.approx(r.p_gamma_us + r.upsilon_us)


def test_worked_one_point_simple_global_on_eq_25() -> None:
    # e_i = 50 on (10, 280)–(100, 1639), residual e_f = 10, λ = 1, linear lookup
    mu = A25 / (2 * math.sqrt(50))  # eq. 45: 59.64 µs/count
    ups = mu * 10.0  # eq. 31: 596.4 µs
    assert ups == pytest.approx(596.48, abs=0.01)
    xi = 40 / 90
    one = AICMap(D25, P25, "linear")
    one.update(50.0, 10.0, 1.0, "one-point")  # jγ = 8.44 → 8 (d = 10) gets all (eq. 49)
    assert (one.p - np.array(P25)).tolist() == pytest.approx([0] * 8 + [ups] + [0] * 4)
    simple = AICMap(D25, P25, "linear")
    simple.update(50.0, 10.0, 1.0, "simple")  # eq. 52–53
    expected = [0.0] * 8 + [(1 - xi) * ups, xi * ups] + [0.0] * 3
    assert (simple.p - np.array(P25)).tolist() == pytest.approx(expected)
    # simple split undershoots the pro-forma point by ((1-ξ)²+ξ²) (fig. 25)
    assert simple.lookup(50.0) == pytest.approx(280 + xi * 1359 + ((1 - xi) ** 2 + xi**2) * ups)
    glob = AICMap(D25, P25, "linear")
    glob.update(50.0, 10.0, 0.1, "global")  # λ throttles Υ: A_g = (pγ + λΥ)/pγ
    pg = 280 + xi * 1359
    np.testing.assert_allclose(glob.p, (pg + 0.1 * ups) / pg * np.array(P25, dtype=float))
    # one point rounds the linear index: e_i = 56 → nearer d = 100
    one2 = AICMap(D25, P25, "loglog")
    r = one2.update(56.0, 1.0, 1.0, "one-point")
    assert np.flatnonzero(one2.p - np.array(P25)).tolist() == [9]
    assert r.outcome == "applied"


def test_enhanced_weights_fig_26() -> None:
    assert enhanced_weights(0.0) == (1.0, 0.0)
    assert enhanced_weights(0.5) == (1.0, 1.0)
    wl, wr = enhanced_weights(0.25)
    assert (wl, wr) == (pytest.approx(1.2), pytest.approx(0.4))


def test_pinned_zero_keeps_its_share_out() -> None:
    m = AICMap(D25, P25, "linear")
    r = m.update(0.5, 0.1, 1.0, "enhanced")
    assert m.p[6] == 0.0
    assert r.delta_us[7] == pytest.approx(0.5 / 0.5 * r.upsilon_us)  # ξ/(1-2ξ+2ξ²) at ξ = .5


def test_guards_on_a_non_monotone_update() -> None:
    # overshoot at e_i = 10 (p = 280): Υ = µ(10)·(-50) ≈ -6669 µs pushes p(10) below p(1)
    m = AICMap(D25, P25)
    before = m.to_dict()
    with pytest.raises(MapUpdateError, match="non-monotone"):
        m.update(10.0, -50.0, 0.1, guard="raise")
    assert m.to_dict() == before
    r = m.update(10.0, -50.0, 0.1, guard="skip")
    assert r.outcome == "skipped" and r.scale == 0.0
    assert m.p.tolist() == P25 and m.counters["skipped"] == 1
    r = m.update(10.0, -50.0, 0.1, guard="limit")
    assert r.outcome == "limited" and 0 < r.scale < 1
    assert np.all(np.diff(m.p) > 0)
    assert m.p[8] == pytest.approx(100 + (280 - 100) / 2)  # half-way to meeting p(1)
    assert m.counters == {"applied": 0, "limited": 1, "skipped": 1, "clamped": 0}


def test_lambda_zero_changes_no_pulse() -> None:
    m = AICMap(D25, P25)
    r = m.update(300.0, 25.0, 0.0)
    assert m.p.tolist() == P25 and r.delta_us == [0.0] * 13


@settings(max_examples=60, deadline=None)
@given(
    xi=st.floats(0.0, 1.0, exclude_max=True),
    seg=st.sampled_from(SEGMENTS[:5]),
    e_f=st.floats(-5.0, 5.0),
    lam=st.floats(0.0, 1.0),
)
def test_enhanced_log_passes_through_exactly_with_loglog(
    xi: float, seg: tuple[float, float], e_f: float, lam: float
) -> None:
    m = AICMap(D25, P25, "loglog")
    e_i = _point(seg, xi, "loglog")
    assume(e_i != seg[1])
    try:
        r = m.update(e_i, e_f, lam, "enhanced-log")
    except MapUpdateError:
        assume(False)
    assert m.lookup(e_i) == pytest.approx(r.p_gamma_us + lam * r.upsilon_us, rel=1e-9)
