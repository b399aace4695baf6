"""Update distributions (eq. 47–62): pass-through claims per mode, worked numbers, guards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from aicd.control import AICMap, MapUpdateError
from aicd.control.distribution import deltas, enhanced_weights, split_fraction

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


def test_enhanced_xi_is_linear_in_d_and_the_variant_keeps_the_lookup_fraction() -> None:
    e_i = math.sqrt(1000.0)  # halfway between 10 and 100 on a log axis
    r = AICMap(D25, P25, "loglog").update(e_i, 3.0, 0.1, "enhanced")
    assert r.xi == pytest.approx((e_i - 10.0) / 90.0)  # eq. 55-57 with eq. 38: 0.2403
    r = AICMap(D25, P25, "loglog").update(e_i, 3.0, 0.1, "enhanced-lookup-xi")
    assert r.xi == pytest.approx(0.5)  # the log-log lookup's own fraction


# Eq. 61-62 at a linear ξ, by hand (independent of the code):
#   e_i = 40 on [10, 100]: ξ = 30/90 = 1/3, D = 1 - 2/3 + 2/9 = 5/9,
#       weights (2/3)/(5/9) = 6/5 and (1/3)/(5/9) = 3/5;
#   e_i = 55 on [10, 100]: ξ = 1/2, D = 1/2, weights 1 and 1;
#   e_i = -400 on [-1000, -100]: ξ = 600/900 = 2/3, D = 5/9, weights 3/5 and 6/5;
#   e_i = 3 on [1, 10]: ξ = 2/9, D = 1 - 4/9 + 8/81 = 53/81, weights 63/53 and 18/53.
HAND_EQ_61_62 = [
    (40.0, (10.0, 100.0), 1.2, 0.6),
    (55.0, (10.0, 100.0), 1.0, 1.0),
    (-400.0, (-1000.0, -100.0), 0.6, 1.2),
    (3.0, (1.0, 10.0), 63.0 / 53.0, 18.0 / 53.0),
]


@pytest.mark.parametrize(("e_i", "seg", "w_left", "w_right"), HAND_EQ_61_62)
@pytest.mark.parametrize("mode", ["loglog", "linear", "pchip"])
@pytest.mark.parametrize("lam", [1.0, 0.1])
def test_enhanced_deltas_match_eq_61_62_by_hand(
    e_i: float, seg: tuple[float, float], w_left: float, w_right: float, mode: str, lam: float
) -> None:
    m = AICMap(D25, P25, mode)
    r = m.update(e_i, 0.05 * e_i, lam, "enhanced")
    assert r.outcome == "applied"
    assert (r.d_left_counts, r.d_right_counts) == seg
    delta = m.p - np.array(P25, dtype=float)
    jl, jr = D25.index(seg[0]), D25.index(seg[1])
    step = lam * r.upsilon_us
    assert delta[jl] == pytest.approx(w_left * step, rel=1e-12)
    assert delta[jr] == pytest.approx(w_right * step, rel=1e-12)
    others = [k for k in range(len(P25)) if k not in (jl, jr)]
    assert np.all(delta[others] == 0.0)


def test_enhanced_deltas_by_hand_on_plain_lists() -> None:
    # λΥ = 10 µs at e_i = 40 (ξ = 1/3): Δp = 12 and 6 µs; λΥ = -20 at -400: -12 and -24
    d, p = [-1000.0, -100.0, 0.0, 10.0, 100.0], [-9000.0, -1500.0, 0.0, 300.0, 1600.0]
    got, touched = deltas(
        d, p, 3, split_fraction(d, 3, 0.6, 40.0, "enhanced"), 40.0, 10.0, 800.0, "enhanced"
    )
    assert touched == (3, 4) and got == pytest.approx([0.0, 0.0, 0.0, 12.0, 6.0])
    got, touched = deltas(
        d, p, 0, split_fraction(d, 0, 0.4, -400.0, "enhanced"), -400.0, -20.0, -4000.0, "enhanced"
    )
    assert touched == (0, 1) and got == pytest.approx([-12.0, -24.0, 0.0, 0.0, 0.0])
    # the variant takes the ξ it is given (here the lookup's 0.6 at e_i = 40):
    # D = 1 - 1.2 + 0.72 = 0.52, weights 0.4/0.52 and 0.6/0.52
    xi = split_fraction(d, 3, 0.6, 40.0, "enhanced-lookup-xi")
    got, _ = deltas(d, p, 3, xi, 40.0, 10.0, 800.0, "enhanced-lookup-xi")
    assert got[3:] == pytest.approx([10 * 0.4 / 0.52, 10 * 0.6 / 0.52])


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
    # half-way to the 1 ns floor above p(1) = 100 µs
    assert m.p[8] == pytest.approx(100 + 1e-3 + (280 - 100 - 1e-3) / 2, rel=1e-12)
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
