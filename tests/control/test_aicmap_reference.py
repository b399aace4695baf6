"""The map's plain-float path against the straightforward numpy implementation it replaced.

``_RefMap`` below is the earlier array implementation of lookup, sensitivity and update
(np.interp-style bracket, logs recomputed at every call, dense Δp, guard over every gap,
the table clamped as an array), kept here only as a reference. Over random lookups and
lock-step updates in every interpolation mode, distribution and guard, with and without
the stability clamp, the sensitivity filter and a virtual zero, both must agree to within
1e-12 relative (the sums differ in rounding only: numpy's pairwise mean vs ``fsum``).
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from aicd.control import AICController, AICMap, MapUpdateError
from aicd.control.protocols import LawContext

from .conftest import D25, P25, TRAIN_DISPL, TRAIN_PULSES

Array = npt.NDArray[np.float64]
REL = 1e-12
INTERPS = ("loglog", "linear", "nearest", "pchip")
DISTS = ("enhanced", "simple", "one-point", "global", "enhanced-log", "enhanced-lookup-xi")
D_NO_ZERO = [-1e4, -1e3, -100, -10, -1, 1, 10, 100, 1e3, 1e4]
P_NO_ZERO = [-106651, -12109, -1797, -361, -100, 100, 280, 1639, 12103, 109140]


# ----- the reference (the earlier numpy implementation) ------------------------------
def _bracket(d: Array, x: float) -> int:
    j = int(np.searchsorted(d, x, side="right")) - 1
    return min(max(j, 0), d.size - 2)


def _log_segment(d: Array, j: int) -> bool:
    return bool(d[j] != 0.0 and d[j + 1] != 0.0)


def _fraction(d: Array, x: float, interp: str) -> tuple[int, float]:
    j = _bracket(d, x)
    if interp == "loglog" and _log_segment(d, j) and x != 0.0 and (x > 0) == (d[j] > 0):
        lx = math.log(abs(x))
        l0 = math.log(abs(d[j]))
        l1 = math.log(abs(d[j + 1]))
        return j, (lx - l0) / (l1 - l0)
    return j, float((x - d[j]) / (d[j + 1] - d[j]))


def _pchip_end(h0: float, h1: float, m0: float, m1: float) -> float:
    s = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if math.copysign(1.0, s) != math.copysign(1.0, m0):
        return 0.0
    if math.copysign(1.0, m0) != math.copysign(1.0, m1) and abs(s) > abs(3.0 * m0):
        return 3.0 * m0
    return s


def _pchip_slopes(d: Array, p: Array) -> Array:
    h = np.diff(d)
    delta = np.diff(p) / h
    n = d.size
    m = np.zeros(n)
    if n == 2:
        m[:] = delta[0]
        return m
    for k in range(1, n - 1):
        if delta[k - 1] * delta[k] > 0.0:
            w1 = 2.0 * h[k] + h[k - 1]
            w2 = h[k] + 2.0 * h[k - 1]
            m[k] = (w1 + w2) / (w1 / delta[k - 1] + w2 / delta[k])
    m[0] = _pchip_end(h[0], h[1], delta[0], delta[1])
    m[-1] = _pchip_end(h[-1], h[-2], delta[-1], delta[-2])
    return m


def _pchip_eval(d: Array, p: Array, m: Array, j: int, x: float) -> float:
    if x < d[0]:
        return float(p[0] + m[0] * (x - d[0]))
    if x > d[-1]:
        return float(p[-1] + m[-1] * (x - d[-1]))
    h = d[j + 1] - d[j]
    t = (x - d[j]) / h
    h00 = (1.0 + 2.0 * t) * (1.0 - t) ** 2
    h10 = t * (1.0 - t) ** 2
    h01 = t * t * (3.0 - 2.0 * t)
    h11 = t * t * (t - 1.0)
    return float(h00 * p[j] + h10 * h * m[j] + h01 * p[j + 1] + h11 * h * m[j + 1])


def _interpolate(d: Array, p: Array, x: float, interp: str) -> float:
    if interp == "nearest":
        return float(p[int(np.argmin(np.abs(d - x)))])
    j, xi = _fraction(d, x, interp)
    if interp == "pchip":
        return _pchip_eval(d, p, _pchip_slopes(d, p), j, x)
    if xi == 0.0 or xi == 1.0:
        return float(p[j] if xi == 0.0 else p[j + 1])
    if interp == "loglog" and _log_segment(d, j) and x != 0.0 and (x > 0) == (d[j] > 0):
        lp = (1.0 - xi) * math.log(abs(p[j])) + xi * math.log(abs(p[j + 1]))
        return math.copysign(math.exp(lp), d[j])
    return float(p[j] + xi * (p[j + 1] - p[j]))


def _enhanced_weights(xi: float) -> tuple[float, float]:
    den = 1.0 - 2.0 * xi + 2.0 * xi * xi
    return (1.0 - xi) / den, xi / den


def _update_vector(
    d: Array, p: Array, e_i: float, step: float, p_gamma: float, dist: str, interp: str
) -> tuple[Array, int, float]:
    delta = np.zeros_like(p)
    j, xi = _fraction(d, e_i, interp)
    if dist == "global":
        if p_gamma == 0.0:
            raise ValueError("global amplification needs a nonzero lookup p_γ at e_i")
        delta[:] = (step / p_gamma) * p
        return delta, j, xi
    if dist == "one-point":
        jl, xil = _fraction(d, e_i, "linear")
        k = min(max(math.floor(jl + xil + 0.5), 0), d.size - 1)
        delta[k] = step
    else:
        if dist in ("enhanced", "simple"):  # the source's ξ, linear in d (eq. 38, 55-57)
            xi = (e_i - d[j]) / (d[j + 1] - d[j])
        wl, wr = (1.0 - xi, xi) if dist == "simple" else _enhanced_weights(xi)
        g = (p_gamma + step) / p_gamma if p_gamma != 0.0 else 0.0
        if dist == "enhanced-log" and d[j] * d[j + 1] > 0.0 and g > 0.0:
            delta[j] = p[j] * (g**wl - 1.0)
            delta[j + 1] = p[j + 1] * (g**wr - 1.0)
        else:
            delta[j] = wl * step
            delta[j + 1] = wr * step
    delta[d == 0.0] = 0.0
    return delta, j, xi


def _monotone_limit(p: Array, delta: Array) -> float:
    gap = np.diff(p)
    closing = np.diff(delta)
    shrinking = closing < 0.0
    if not shrinking.any():
        return math.inf
    with np.errstate(over="ignore"):
        return float(np.min(gap[shrinking] / -closing[shrinking]))


def _sqrt_fit(d: Array, p: Array) -> float:
    nz = d != 0.0
    return float(np.mean(np.abs(p[nz]) / np.sqrt(np.abs(d[nz]))))


def _mu_of(a: float, d: float) -> float:
    return a / (2.0 * math.sqrt(abs(d))) if abs(d) >= 1.0 else a / 2.0


def _clamp_pulse(p: float, e: float, b: float) -> float:
    if b <= 0.0:
        return p
    if e == 0.0:
        return 0.0
    return math.copysign(min(abs(p), 2.0 * math.sqrt(abs(e) / b)), e)


def _clamp_table(d: Array, p: Array, b: float) -> Array:
    if b <= 0.0:
        return p.copy()
    return np.sign(d) * np.minimum(np.abs(p), 2.0 * np.sqrt(np.abs(d) / b))


class _RefMap:
    """The earlier AICMap's arithmetic (inputs assumed valid: the real map checks them)."""

    def __init__(self, d: list[float], p: list[float], interp: str, alpha: float, b: float):
        dv = np.array(d, dtype=np.float64)
        pv = np.array(p, dtype=np.float64)
        self.virtual_zero = not bool((dv == 0.0).any())
        if self.virtual_zero:
            k = int(np.searchsorted(dv, 0.0))
            dv = np.insert(dv, k, 0.0)
            pv = np.insert(pv, k, 0.0)
        self.d, self.p, self.interp, self.alpha, self.b = dv, pv, interp, alpha, b
        self.a = _sqrt_fit(dv, pv)

    def visible(self, arr: Array) -> Array:
        if self.virtual_zero:
            return np.delete(arr, int(np.flatnonzero(self.d == 0.0)[0]))
        return arr.copy()

    def lookup_unclamped(self, x: float) -> float:
        return 0.0 if x == 0.0 else _interpolate(self.d, self.p, x, self.interp)

    def lookup(self, x: float) -> float:
        return _clamp_pulse(self.lookup_unclamped(x), x, self.b)

    def peek(self) -> float:
        return (1.0 - self.alpha) * self.a + self.alpha * _sqrt_fit(self.d, self.p)

    def sensitivity(self, x: float) -> float:
        return _mu_of(self.peek(), x)

    def update(self, ei: float, ef: float, lam: float, dist: str, guard: str) -> dict[str, Any]:
        a_next = self.peek()
        mu = _mu_of(a_next, ei)
        upsilon = mu * ef
        p_gamma = self.lookup_unclamped(ei)
        delta, j, xi = _update_vector(self.d, self.p, ei, lam * upsilon, p_gamma, dist, self.interp)
        s_crit = _monotone_limit(self.p, delta)
        scale, outcome = 1.0, "applied"
        if s_crit <= 1.0:
            if guard == "raise":
                raise MapUpdateError("non-monotone")
            scale, outcome = (0.0, "skipped") if guard == "skip" else (0.5 * s_crit, "limited")
        new_p = self.p + scale * delta
        limited = _clamp_table(self.d, new_p, self.b)
        clamped = bool(np.any(limited != new_p))
        self.a = a_next
        self.p = limited
        return {
            "a": a_next,
            "mu_us_per_count": mu,
            "upsilon_us": upsilon,
            "p_gamma_us": p_gamma,
            "d_left_counts": float(self.d[j]),
            "d_right_counts": float(self.d[j + 1]),
            "xi": xi,
            "scale": scale,
            "outcome": outcome,
            "clamped": clamped,
            "delta_us": [float(v) for v in self.visible(scale * delta)],
        }


# ----- the comparison ----------------------------------------------------------------
class _Diff:
    """Largest relative difference seen (0 where both are equal, zeros included)."""

    def __init__(self) -> None:
        self.max_rel = 0.0
        self.count = 0
        self.refused = 0

    def check(self, what: str, fast: float, ref: float) -> None:
        self.count += 1
        assert math.isfinite(fast) and math.isfinite(ref), (what, fast, ref)
        if fast == ref:
            return
        rel = abs(fast - ref) / max(abs(fast), abs(ref))
        self.max_rel = max(self.max_rel, rel)
        assert rel <= REL, f"{what}: fast {fast!r} vs reference {ref!r} (rel {rel:.3g})"


def _error(rng: random.Random, d: list[float]) -> float:
    """A query [counts]: mostly log-uniform over and beyond the grid, sometimes a knot or
    the midpoint of two (a tie for ``nearest``)."""
    r = rng.random()
    if r < 0.1:
        return float(rng.choice([v for v in d if v != 0.0]))
    if r < 0.2:
        k = rng.randrange(len(d) - 1)
        return 0.5 * (d[k] + d[k + 1]) or 0.5 * d[k]
    mag = 10.0 ** rng.uniform(-1.5, 5.6)
    return math.copysign(mag, rng.random() - 0.5)


def _compare(
    d: list[float],
    p: list[float],
    interp: str,
    dist: str,
    guard: str,
    *,
    alpha: float,
    b: float,
    seed: int,
    steps: int,
    diff: _Diff,
) -> None:
    rng = random.Random(seed)
    fast = AICMap(d, p, interp, alpha=alpha, stability_b=b)
    ref = _RefMap(d, p, interp, alpha, b)
    for step in range(steps):
        tag = f"{interp}/{dist}/{guard}/b={b}/alpha={alpha} step {step}"
        for _ in range(3):
            x = _error(rng, d)
            diff.check(f"{tag} lookup({x!r})", fast.lookup(x), ref.lookup(x))
            diff.check(f"{tag} sensitivity({x!r})", fast.sensitivity(x), ref.sensitivity(x))
        ei = _error(rng, d)
        ef = ei * rng.uniform(-0.6, 1.6) if rng.random() < 0.8 else ei * rng.uniform(-8, 8)
        lam = rng.choice([0.1, 0.5, 1.0])
        try:
            want = ref.update(ei, ef, lam, dist, guard)
        except ValueError as exc:  # MapUpdateError, or global with p_γ = 0 (nearest)
            before = fast.to_dict()
            with pytest.raises(type(exc)):
                fast.update(ei, ef, lam, dist, guard=guard)
            assert fast.to_dict() == before, f"{tag}: a refused update changed the map"
            diff.refused += 1
            continue
        got = fast.update(ei, ef, lam, dist, guard=guard)
        for key in ("outcome", "clamped", "d_left_counts", "d_right_counts"):
            assert getattr(got, key) == want[key], (tag, key, getattr(got, key), want[key])
        for key in ("a", "mu_us_per_count", "upsilon_us", "p_gamma_us", "xi", "scale"):
            diff.check(f"{tag} {key}", getattr(got, key), want[key])
        assert len(got.delta_us) == len(want["delta_us"])
        for k, (g, w) in enumerate(zip(got.delta_us, want["delta_us"], strict=True)):
            # Δp is a difference of nearby pulses: compare it on the scale of the pulse
            scale = max(abs(g), abs(w), abs(float(ref.visible(ref.p)[k])), 1.0)
            assert abs(g - w) <= REL * scale, (tag, "delta_us", k, g, w)
        assert fast.a == got.a
        for k, (g, w) in enumerate(zip(fast.p.tolist(), ref.visible(ref.p).tolist(), strict=True)):
            diff.check(f"{tag} p[{k}]", g, w)
        assert fast.d.tolist() == ref.visible(ref.d).tolist()


@pytest.mark.parametrize("interp", INTERPS)
@pytest.mark.parametrize("dist", DISTS)
def test_fast_path_matches_the_reference(interp: str, dist: str) -> None:
    diff = _Diff()
    seed = INTERPS.index(interp) * 100 + DISTS.index(dist)
    cases: list[tuple[list[float], list[float], float, float]] = [
        (D25, P25, 1.0, 0.0),  # the default map's settings
        (D25, P25, 0.3, 1e-6),  # filter and a stability clamp that bites at the ends
        (D_NO_ZERO, P_NO_ZERO, 1.0, 3e-4),  # virtual zero; the clamp bites near 1 count
    ]
    for k, (d, p, alpha, b) in enumerate(cases):
        dl = [float(v) for v in d]
        pl = [float(v) for v in p]
        _compare(
            dl, pl, interp, dist, "limit", alpha=alpha, b=b, seed=seed + 17 * k, steps=40, diff=diff
        )
    assert diff.count > 1000
    assert diff.max_rel <= REL


@pytest.mark.parametrize("guard", ["limit", "skip", "raise"])
def test_fast_path_matches_the_reference_for_every_guard(guard: str) -> None:
    diff = _Diff()
    for k, dist in enumerate(DISTS):
        _compare(
            [float(v) for v in D25],
            [float(v) for v in P25],
            "loglog",
            dist,
            guard,
            alpha=1.0,
            b=0.0,
            seed=1000 + k,
            steps=60,
            diff=diff,
        )
    assert diff.max_rel <= REL
    if guard == "raise":
        assert diff.refused > 0  # the refusal path was compared too


def test_controller_on_the_trained_map_matches_the_reference() -> None:
    """The default controller (loglog, enhanced, λ = 0.1, guard "limit") over 300 pulses."""
    c = AICController()
    m = c.train(TRAIN_PULSES, TRAIN_DISPL)
    ref = _RefMap(m.d.tolist(), m.p.tolist(), "loglog", 1.0, 0.0)
    diff = _Diff()
    rng = random.Random(7)
    for _ in range(300):
        ei = _error(rng, m.d.tolist())
        ef = ei * rng.uniform(-0.5, 1.2)
        diff.check("next_pulse", c.next_pulse(LawContext.at_error(ei)), ref.lookup(ei))
        c.observe(LawContext.at_error(ei), c.last["p_us"], ef)
        ref.update(ei, ef, 0.1, "enhanced", "limit")
        for g, w in zip(m.p.tolist(), ref.visible(ref.p).tolist(), strict=True):
            diff.check("p", g, w)
    assert diff.max_rel <= REL
