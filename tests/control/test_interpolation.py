"""Lookup modes: worked values, the zero segment, extrapolation, monotonicity, pchip = SciPy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PchipInterpolator

from aicd.control import AICMap
from aicd.control.interpolation import fraction, pchip_slopes

from .conftest import D25, P25


def test_loglog_is_a_power_law_between_points() -> None:
    m = AICMap(D25, P25, "loglog")
    # between (10, 280) and (100, 1639): log-linear, at the geometric midpoint
    x = math.sqrt(10 * 100)
    assert m.lookup(x) == pytest.approx(math.sqrt(280 * 1639))
    assert m.lookup(-x) == pytest.approx(-math.sqrt(361 * 1797))
    assert m.lookup(10) == 280 and m.lookup(-1e5) == -1008164


def test_linear_and_nearest() -> None:
    lin = AICMap(D25, P25, "linear")
    assert lin.lookup(55) == pytest.approx(280 + 0.5 * (1639 - 280))
    near = AICMap(D25, P25, "nearest")
    assert near.lookup(54) == 280  # |54-10| < |54-100|
    assert near.lookup(56) == 1639
    assert near.lookup(-0.4) == 0.0


@pytest.mark.parametrize("mode", ["loglog", "linear", "pchip"])
def test_below_one_count_is_linear_toward_zero(mode: str) -> None:
    m = AICMap(D25, P25, mode)
    assert m.lookup(0.0) == 0.0
    if mode != "pchip":
        assert m.lookup(0.5) == pytest.approx(50.0)
        assert m.lookup(-0.25) == pytest.approx(-25.0)
    assert 0 < m.lookup(0.5) < 100


def test_virtual_zero_when_grid_has_none() -> None:
    d = [-1e4, -1e3, -100, -10, -1, 1, 10, 100, 1e3, 1e4]
    p = [-106651, -12109, -1797, -361, -100, 100, 280, 1639, 12103, 109140]
    m = AICMap(d, p)
    assert m.d.tolist() == d and m.p.tolist() == p  # the pinned (0, 0) stays hidden
    assert m.lookup(0.5) == pytest.approx(50.0)
    assert m.to_dict()["d_counts"] == d


def test_extrapolation_beyond_the_ends() -> None:
    lin = AICMap(D25, P25, "linear")
    slope = (1032332 - 109140) / 9e4
    assert lin.lookup(2e5) == pytest.approx(1032332 + slope * 1e5)
    ll = AICMap(D25, P25, "loglog")
    k = math.log(1032332 / 109140) / math.log(10)
    assert ll.lookup(1e6) == pytest.approx(1032332 * 10**k)
    near = AICMap(D25, P25, "nearest")
    assert near.lookup(-1e7) == -1008164
    j, xi = fraction(np.array(D25, dtype=float), 1e6, "loglog")
    assert (j, xi) == (11, pytest.approx(2.0))


def test_pchip_matches_scipy() -> None:
    d = np.array(D25, dtype=float)
    p = np.array(P25, dtype=float)
    ref = PchipInterpolator(d, p)
    np.testing.assert_allclose(pchip_slopes(d, p), ref.derivative()(d), rtol=1e-12)
    m = AICMap(D25, P25, "pchip")
    for x in (-7e4, -500.0, -3.0, 0.3, 2.0, 37.0, 5e3, 9.9e4):
        assert m.lookup(x) == pytest.approx(float(ref(x)), rel=1e-12)


@st.composite
def monotone_maps(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    n = draw(st.integers(1, 6))
    inc = st.floats(1.0, 1e5)
    pos = np.cumsum([draw(inc) for _ in range(n)])
    neg = -np.cumsum([draw(inc) for _ in range(n)])[::-1]
    dpos = 10.0 ** np.arange(n)
    d = [*(-dpos[::-1]), 0.0, *dpos]
    return [float(v) for v in d], [*neg.tolist(), 0.0, *pos.tolist()]


@pytest.mark.parametrize("mode", ["loglog", "pchip", "linear"])
@settings(max_examples=60, deadline=None)
@given(table=monotone_maps())
def test_lookup_preserves_monotonicity(mode: str, table: tuple[list[float], list[float]]) -> None:
    d, p = table
    m = AICMap(d, p, mode)
    xs = np.concatenate([np.linspace(-2 * d[-1], 2 * d[-1], 801), np.geomspace(0.01, d[-1], 200)])
    xs = np.unique(np.concatenate([xs, -xs]))
    ys = np.array([m.lookup(float(x)) for x in xs])
    assert np.all(np.diff(ys) >= -1e-9 * np.abs(ys[1:]))
    assert np.all(np.sign(ys) == np.sign(xs))
