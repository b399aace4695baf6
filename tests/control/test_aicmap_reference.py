"""The AIC map against references that share no code with it.

Lookups: SciPy's interpolators (``interp1d`` linear and nearest, ``PchipInterpolator``)
and the log-log rule rebuilt with ``interp1d`` on ``(ln|d|, ln|p|)``, on the source's map
of eq. 25 and on a map without a zero point. Sensitivity and updates: a five-point map
small enough to do by hand, ``d = [-100, -10, 0, 10, 100]`` counts,
``p = [-1000, -300, 0, 300, 1000]`` µs, where every number below is written out from
the equations (eq. 31, 43-45, 47-62 of the source; the module headers of aicmap.py and
distribution.py) rather than computed by aicd.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator, interp1d

from aicd.control import AICMap, MapUpdateError

from .conftest import D25, P25

D5 = [-100.0, -10.0, 0.0, 10.0, 100.0]
P5 = [-1000.0, -300.0, 0.0, 300.0, 1000.0]
#: eq. 44 by hand: A = mean(|p|/sqrt|d|) = (2·1000/10 + 2·300/sqrt(10))/4
A5 = (200.0 + 600.0 / math.sqrt(10.0)) / 4.0
QUERIES = [-150000.0, -1e5, -31000.0, -4567.0, -100.0, -37.5, -1.0, -0.4, 0.0, 0.3, 0.5,
           1.0, 5.0, 42.0, 999.0, 1000.0, 77777.0, 1e5, 2.5e5]  # fmt: skip


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


# ----- lookup --------------------------------------------------------------------------
def _loglog_reference(d: list[float], p: list[float], x: float) -> float:
    """Log-log on each side of zero (extrapolating the end segments' power law), linear
    toward (0, 0) below the smallest nonzero |d| of that side."""
    if x == 0.0:
        return 0.0
    side = [(dj, pj) for dj, pj in zip(d, p, strict=True) if dj * x > 0.0]
    ds = np.array([abs(a) for a, _ in side])
    ps = np.array([abs(b) for _, b in side])
    order = np.argsort(ds)
    ds, ps = ds[order], ps[order]
    if abs(x) <= ds[0]:
        return math.copysign(float(ps[0]) * abs(x) / float(ds[0]), x)
    f = interp1d(np.log(ds), np.log(ps), kind="linear", fill_value="extrapolate")
    return math.copysign(math.exp(float(f(math.log(abs(x))))), x)


def _with_zero(d: list[float], p: list[float]) -> tuple[list[float], list[float]]:
    pairs = sorted({*zip(d, p, strict=True), (0.0, 0.0)})
    return [a for a, _ in pairs], [b for _, b in pairs]


def _pchip_reference(d: list[float], p: list[float], x: float) -> float:
    f = PchipInterpolator(d, p, extrapolate=False)
    if d[0] <= x <= d[-1]:
        return float(f(x))
    end = 0 if x < d[0] else -1  # beyond the ends: linear with the end slope
    slope = float(f.derivative()(d[end]))
    return p[end] + slope * (x - d[end])


MAPS = {
    "eq25": (list(map(float, D25)), list(map(float, P25))),
    "no-zero": (
        [-1e4, -1e3, -100.0, -10.0, -1.0, 1.0, 10.0, 100.0, 1e3, 1e4],
        [-106651.0, -12109.0, -1797.0, -361.0, -100.0, 100.0, 280.0, 1639.0, 12103.0, 109140.0],
    ),
}


@pytest.mark.parametrize("which", sorted(MAPS))
def test_linear_lookup_is_scipys_interp1d(which: str) -> None:
    d, p = _with_zero(*MAPS[which])
    m = AICMap(*MAPS[which], "linear")
    ref = interp1d(d, p, kind="linear", fill_value="extrapolate")
    for x in QUERIES:
        assert m.lookup(x) == pytest.approx(float(ref(x)), rel=1e-12, abs=1e-9), x


@pytest.mark.parametrize("which", sorted(MAPS))
def test_nearest_lookup_is_scipys_interp1d_nearest(which: str) -> None:
    d, p = _with_zero(*MAPS[which])
    m = AICMap(*MAPS[which], "nearest")
    ref = interp1d(d, p, kind="nearest")  # ties go to the lower d, as ours
    for x in QUERIES:
        clipped = min(max(x, d[0]), d[-1])  # beyond the ends: the end point
        assert m.lookup(x) == float(ref(clipped)), x
    # a tie half way between 10 and 100 (eq. 25 map): the lower point
    if which == "eq25":
        assert m.lookup(55.0) == 280.0 and m.lookup(55.0001) == 1639.0


@pytest.mark.parametrize("which", sorted(MAPS))
def test_pchip_lookup_is_scipys_pchip(which: str) -> None:
    d, p = _with_zero(*MAPS[which])
    m = AICMap(*MAPS[which], "pchip")
    for x in QUERIES:
        assert m.lookup(x) == pytest.approx(_pchip_reference(d, p, x), rel=1e-10, abs=1e-9), x


@pytest.mark.parametrize("which", sorted(MAPS))
def test_loglog_lookup_is_linear_in_log_log(which: str) -> None:
    d, p = _with_zero(*MAPS[which])
    m = AICMap(*MAPS[which], "loglog")
    for x in QUERIES:
        assert m.lookup(x) == pytest.approx(_loglog_reference(d, p, x), rel=1e-12), x


def test_loglog_closed_form_values_on_eq25() -> None:
    m = AICMap(D25, P25, "loglog")
    # halfway in log between d = 10 and 100: the geometric mean of 280 and 1639
    assert m.lookup(math.sqrt(1000.0)) == pytest.approx(math.sqrt(280.0 * 1639.0), rel=1e-12)
    # between 0 and 1 count: linear toward (0, 0)
    assert m.lookup(0.25) == pytest.approx(25.0, rel=1e-12)
    # beyond 1e5: the last segment's power law p = 1032332·(x/1e5)^k
    k = math.log(1032332.0 / 109140.0) / math.log(10.0)
    assert m.lookup(4e5) == pytest.approx(1032332.0 * 4.0**k, rel=1e-12)


# ----- sensitivity ---------------------------------------------------------------------
def test_sensitivity_is_the_square_root_fit() -> None:
    m = AICMap(D5, P5, "linear")
    assert m.a == pytest.approx(A5, rel=1e-15)
    assert m.sensitivity(40.0) == pytest.approx(A5 / (2.0 * math.sqrt(40.0)), rel=1e-15)
    assert m.sensitivity(-9.0) == pytest.approx(A5 / 6.0, rel=1e-15)
    assert m.sensitivity(0.3) == pytest.approx(A5 / 2.0, rel=1e-15)  # |e| < 1: µ(1)


def test_sensitivity_filter_blends_the_fit() -> None:
    # α = 0.25, A_0 given as 50: after one update A_1 = 0.75·50 + 0.25·A5
    m = AICMap(D5, P5, "linear", alpha=0.25, a=50.0)
    r = m.update(40.0, 5.0, 0.5, "simple", guard="raise")
    a1 = 0.75 * 50.0 + 0.25 * A5
    assert r.a == pytest.approx(a1, rel=1e-15)
    assert r.mu_us_per_count == pytest.approx(a1 / (2.0 * math.sqrt(40.0)), rel=1e-15)


# ----- updates on the five-point map -----------------------------------------------------
E_I, E_F, LAM = 40.0, 5.0, 0.5
MU = A5 / (2.0 * math.sqrt(E_I))  # eq. 45
STEP = LAM * MU * E_F  # λΥ, Υ = µ·e_f (eq. 31)
XI = (E_I - 10.0) / (100.0 - 10.0)  # 1/3: linear in d, bracket [10, 100] (eq. 55-57)


def _update(interp: str, dist: str, e_i: float = E_I, e_f: float = E_F) -> tuple[AICMap, list]:  # type: ignore[type-arg]
    m = AICMap(D5, P5, interp)
    r = m.update(e_i, e_f, LAM, dist, guard="raise")
    return m, [r]


def _delta(m: AICMap) -> list[float]:
    return [float(a - b) for a, b in zip(m.p, P5, strict=True)]


def test_simple_split_eq52_53() -> None:
    m, (r,) = _update("linear", "simple")
    assert r.upsilon_us == pytest.approx(MU * E_F, rel=1e-14)
    assert (r.d_left_counts, r.d_right_counts, r.xi) == (10.0, 100.0, pytest.approx(1 / 3))
    want = [0.0, 0.0, 0.0, (2 / 3) * STEP, (1 / 3) * STEP]
    assert _delta(m) == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_enhanced_split_eq61_62_with_linear_xi_in_every_lookup_mode() -> None:
    # D = 1 - 2/3 + 2/9 = 5/9; weights (2/3)/(5/9) = 6/5 and (1/3)/(5/9) = 3/5
    want = [0.0, 0.0, 0.0, 1.2 * STEP, 0.6 * STEP]
    for interp in ("linear", "loglog", "pchip", "nearest"):
        m, (r,) = _update(interp, "enhanced")
        assert r.xi == pytest.approx(1 / 3, rel=1e-15), interp
        assert _delta(m) == pytest.approx(want, rel=1e-12, abs=1e-12), interp


def test_enhanced_split_on_the_negative_side_and_next_to_the_pinned_zero() -> None:
    # e_i = -40, e_f = -5: bracket [-100, -10], ξ = 60/90 = 2/3, Υ < 0;
    # D = 1 - 4/3 + 8/9 = 5/9, weights (1/3)/(5/9) = 3/5 and (2/3)/(5/9) = 6/5
    m, (r,) = _update("linear", "enhanced", -40.0, -5.0)
    step = LAM * (A5 / (2.0 * math.sqrt(40.0))) * -5.0
    assert r.xi == pytest.approx(2 / 3)
    assert _delta(m) == pytest.approx([0.6 * step, 1.2 * step, 0.0, 0.0, 0.0], rel=1e-12)
    # e_i = 4: bracket [0, 10], ξ = 0.4; the zero's share is dropped
    # D = 1 - 0.8 + 0.32 = 0.52; right weight 0.4/0.52
    m, _ = _update("linear", "enhanced", 4.0, 1.0)
    step = LAM * (A5 / (2.0 * 2.0)) * 1.0
    assert _delta(m) == pytest.approx([0.0, 0.0, 0.0, 0.4 / 0.52 * step, 0.0], rel=1e-12)


def test_one_point_eq47_49_rounds_the_interpolated_index() -> None:
    m, _ = _update("linear", "one-point")  # jγ = 3 + 1/3 -> point 3
    assert _delta(m) == pytest.approx([0.0, 0.0, 0.0, STEP, 0.0], rel=1e-12, abs=1e-12)
    m, _ = _update("linear", "one-point", 70.0, 5.0)  # jγ = 3 + 2/3 -> point 4
    step = LAM * (A5 / (2.0 * math.sqrt(70.0))) * 5.0
    assert _delta(m) == pytest.approx([0.0, 0.0, 0.0, 0.0, step], rel=1e-12, abs=1e-12)


def test_global_amplification_eq50_51_scales_every_point() -> None:
    p_gamma = 300.0 + (1 / 3) * 700.0  # the linear lookup at 40
    m, (r,) = _update("linear", "global")
    assert r.p_gamma_us == pytest.approx(p_gamma, rel=1e-15)
    gain = (p_gamma + STEP) / p_gamma
    assert list(m.p) == pytest.approx([gain * v for v in P5], rel=1e-12)
    # and the lookup passes through the pro-forma point p_γ + λΥ
    assert m.lookup(E_I) == pytest.approx(p_gamma + STEP, rel=1e-12)


def test_enhanced_lookup_xi_uses_the_log_fraction_under_loglog() -> None:
    xi = math.log(4.0) / math.log(10.0)  # (ln 40 - ln 10)/(ln 100 - ln 10)
    den = 1.0 - 2.0 * xi + 2.0 * xi * xi
    m, (r,) = _update("loglog", "enhanced-lookup-xi")
    assert r.xi == pytest.approx(xi, rel=1e-14)
    want = [0.0, 0.0, 0.0, (1 - xi) / den * STEP, xi / den * STEP]
    assert _delta(m) == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_enhanced_log_passes_through_the_pro_forma_point_under_loglog() -> None:
    xi = math.log(4.0) / math.log(10.0)
    den = 1.0 - 2.0 * xi + 2.0 * xi * xi
    p_gamma = math.exp((1 - xi) * math.log(300.0) + xi * math.log(1000.0))
    g = (p_gamma + STEP) / p_gamma
    m, _ = _update("loglog", "enhanced-log")
    want = [0.0, 0.0, 0.0, 300.0 * (g ** ((1 - xi) / den) - 1), 1000.0 * (g ** (xi / den) - 1)]
    assert _delta(m) == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert m.lookup(E_I) == pytest.approx(p_gamma + STEP, rel=1e-12)


def test_guard_limit_applies_half_the_step_at_which_a_gap_reaches_the_floor() -> None:
    # simple split at e_i = 10.9 (ξ = 0.01): a big negative Υ pulls p_3 = 300 down
    # towards p_2 = 0; the gap reaches the 1 ns floor at s* = (300 - 0.001)/|Δp_3|;
    # "limit" applies s*/2
    e_i, e_f = 10.9, -2000.0
    step = LAM * (A5 / (2.0 * math.sqrt(e_i))) * e_f
    xi = (e_i - 10.0) / 90.0
    d3, d4 = (1 - xi) * step, xi * step
    # the closing gaps: p_3 - p_2 (300 by Δp_3) and p_4 - p_3 (700 by Δp_4 - Δp_3 > 0: opens)
    s_star = (300.0 - 1e-3) / -d3
    assert s_star < 1.0
    m = AICMap(D5, P5, "linear")
    r = m.update(e_i, e_f, LAM, "simple", guard="limit")
    assert (r.outcome, r.scale) == ("limited", pytest.approx(s_star / 2, rel=1e-12))
    assert _delta(m) == pytest.approx([0, 0, 0, s_star / 2 * d3, s_star / 2 * d4], rel=1e-12)
    with pytest.raises(MapUpdateError):
        AICMap(D5, P5, "linear").update(e_i, e_f, LAM, "simple", guard="raise")
    skipped = AICMap(D5, P5, "linear")
    assert skipped.update(e_i, e_f, LAM, "simple", guard="skip").outcome == "skipped"
    assert list(skipped.p) == P5


def test_stability_clamp_eq27_116() -> None:
    b = 1e-3  # counts/µs²: envelope 2·sqrt(|d|/B) = 2·sqrt(1000 |d|)
    m = AICMap(D5, P5, "linear", stability_b=b)
    env = [2.0 * math.sqrt(abs(x) / b) for x in (40.0, 100.0)]  # 400, 632.46
    assert m.lookup(40.0) == pytest.approx(min(533.3333333333, env[0]), rel=1e-12)
    assert m.lookup(-40.0) == pytest.approx(-env[0], rel=1e-12)
    r = m.update(E_I, E_F, LAM, "simple", guard="raise")
    # after the update every point is clamped to its envelope: p_4 = min(1000 + ..., 632.46)
    assert r.clamped and m.p[4] == pytest.approx(env[1], rel=1e-12)
    assert m.p[3] == pytest.approx(min(300.0 + (2 / 3) * STEP, 2 * math.sqrt(10 / b)), rel=1e-12)
