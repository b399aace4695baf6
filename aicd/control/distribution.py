"""How the AIC update is spread over the map's points (chapter 4.5). Pure functions.

Given the pro-forma update ``Υ = µ(e_i)·e_f`` [µs] and the learning rate ``λ ∈ [0, 1]``,
each method returns the change ``Δp`` of every table point (table as in
:mod:`aicd.control.interpolation`: the point ``d = 0`` is pinned, its share is dropped):

``one-point``  (eq. 47–49) ``jγ = j + ξ_lin`` (index interpolated linearly over d),
               ``Δp_round(jγ) = λΥ`` (round half up).
``global``     (eq. 50–51) ``A_g = (p_γ + λΥ)/p_γ``, every ``p_j ← A_g·p_j``, with ``p_γ``
               the lookup at ``e_i``. With λ = 1 this is eq. 50–51 exactly; the printed
               eq. 51 (``p ← λ·A_g·p``) would shrink the whole map by λ at every update
               for λ < 1, so λ throttles ``Υ`` here as it does in every other method.
``simple``     (eq. 52–53) ``Δp_j = (1-ξ)λΥ``, ``Δp_{j+1} = ξλΥ``, ξ linear in d.
``enhanced``   (eq. 61–62, the source's split) ``Δp_j = (1-ξ)/(1-2ξ+2ξ²)·λΥ``,
               ``Δp_{j+1} = ξ/(1-2ξ+2ξ²)·λΥ`` with ξ **linear in d** (eq. 55–57:
               ``jγ = interp(d, j, e_i)`` with the linear interpolation of eq. 36–38, so
               ``j = floor(jγ)`` is the lookup's bracket and ``ξ = (e_i - d_j)/(d_{j+1} - d_j)``
               whatever the lookup mode).

``enhanced-lookup-xi`` (ours, a variant) the same weights with the lookup's own fraction
               (:func:`aicd.control.interpolation.fraction`: the log fraction
               ``(ln|e_i| - ln|d_j|)/(ln|d_{j+1}| - ln|d_j|)`` on log-log segments, the
               linear one otherwise). This was the project's reading of eq. 55–57 before
               the source's linear ξ; it is kept for the paired ablation.

``enhanced-log`` (ours, not the source's) the enhanced weights applied to ``ln|p|``:
               with ``g = (p_γ + λΥ)/p_γ``, ``p_j ← p_j·g^((1-ξ)/D)``,
               ``p_{j+1} ← p_{j+1}·g^(ξ/D)`` on segments whose ends are both nonzero;
               the additive ``enhanced`` split on the two segments that end at 0, or
               when ``g ≤ 0`` (a pro-forma pulse of the wrong sign, which no monotone
               map can pass through: the guard then decides).

``j`` is always the lookup's bracket (eq. 37). ``ξ`` (:func:`split_fraction`): linear in
d for ``simple`` and ``enhanced`` (eq. 38, as the source says for both), the lookup's own
fraction for ``enhanced-lookup-xi`` and ``enhanced-log``. On linear segments (``interp =
"linear"``, and the two segments that end at d = 0 in every mode) both are the same.

Pass-through (with λ = 1, is the lookup at ``e_i`` after the update ``p_γ + Υ``?):
``enhanced`` and ``enhanced-lookup-xi`` satisfy ``(1-ξ)Δp_j + ξΔp_{j+1} = λΥ`` (eq. 54)
for their own ξ, which is exactly the
pass-through condition of **linear** interpolation: it holds for every ξ with
``interp="linear"``. It does **not** hold in general for ``loglog``, even with the
lookup's own log fraction ξ: the lookup is the weighted *geometric* mean
``|p_j|^(1-ξ)|p_{j+1}|^ξ``, not linear in ``Δp`` (exact only at ξ = 0; on the map of
eq. 25 the curve lands 10–55 % of ``Υ`` beyond the pro-forma point: it over-corrects,
since the smaller point's relative change weighs more), nor for ``pchip`` (the knot
slopes change too) or ``nearest`` (the nearest point only gets its share); all modes
pass through at ξ = 0.
On a segment that ends at the pinned zero, the zero's share is dropped, so the
curve moves by ``ξ·Δp_{j+1}`` (or ``(1-ξ)·Δp_j``) only. ``global`` passes through for
every interpolation mode (all four are homogeneous: scaling the table scales the
lookup). ``enhanced-log`` makes the ``loglog`` lookup pass exactly through
``p_γ + λΥ`` for every ξ and every λ (``ln`` of the lookup moves by
``((1-ξ)²+ξ²)/D·ln g = ln g``), except on the zero-adjacent segments.
tests/control/test_distribution.py checks each statement.

Implementation: :func:`deltas` and :func:`monotone_limit_range` work on plain float
lists and report which points a split touches (all but ``global`` touch one or two), so
the guard looks only at the gaps next to them; :func:`update_vector` and
:func:`monotone_limit` are the array forms of the same computation.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from aicd.control.interpolation import Interp, check_choice, floats, fraction

Array = npt.NDArray[np.float64]
Distribution = Literal[
    "enhanced", "simple", "one-point", "global", "enhanced-log", "enhanced-lookup-xi"
]
DISTRIBUTIONS: tuple[str, ...] = (
    "enhanced",
    "simple",
    "one-point",
    "global",
    "enhanced-log",
    "enhanced-lookup-xi",
)
#: the splits whose ξ is linear in d (eq. 38) whatever the lookup mode
LINEAR_XI = ("enhanced", "simple")


def check_distribution(name: str) -> Distribution:
    return check_choice("distribution", name, DISTRIBUTIONS)  # type: ignore[return-value]


def enhanced_weights(xi: float) -> tuple[float, float]:
    """Eq. 61–62 weights ``((1-ξ)/D, ξ/D)`` with ``D = 1 - 2ξ + 2ξ²`` (> 0 for all ξ)."""
    den = 1.0 - 2.0 * xi + 2.0 * xi * xi
    return (1.0 - xi) / den, xi / den


def split_fraction(
    d: list[float], j: int, xi_lookup: float, e_i: float, distribution: str
) -> float:
    """The ξ a two-point split uses at ``e_i`` in bracket ``j`` (see the module header)."""
    if distribution in LINEAR_XI:
        return (e_i - d[j]) / (d[j + 1] - d[j])
    return xi_lookup


def deltas(
    d: list[float],
    p: list[float],
    j: int,
    xi: float,
    e_i: float,
    step_us: float,
    p_gamma: float,
    distribution: str,
) -> tuple[list[float], tuple[int, ...] | None]:
    """``(Δp, touched)`` for ``step_us = λΥ`` at error ``e_i`` with the lookup's bracket
    ``j`` and the split's fraction ``ξ`` (:func:`split_fraction`); ``touched`` = the
    indices ``Δp`` may be nonzero at (None: all).
    """
    n = len(d)
    if distribution == "global":
        if p_gamma == 0.0:
            raise ValueError("global amplification needs a nonzero lookup p_γ at e_i")
        c = step_us / p_gamma
        return [c * v for v in p], None
    delta = [0.0] * n
    touched: tuple[int, ...]
    if distribution == "one-point":
        xil = (e_i - d[j]) / (d[j + 1] - d[j])
        k = min(max(math.floor(j + xil + 0.5), 0), n - 1)
        delta[k] = step_us
        touched = (k,)
    else:
        wl, wr = (1.0 - xi, xi) if distribution == "simple" else enhanced_weights(xi)
        g = (p_gamma + step_us) / p_gamma if p_gamma != 0.0 else 0.0
        if distribution == "enhanced-log" and d[j] * d[j + 1] > 0.0 and g > 0.0:
            delta[j] = p[j] * (g**wl - 1.0)
            delta[j + 1] = p[j + 1] * (g**wr - 1.0)
        else:
            delta[j] = wl * step_us
            delta[j + 1] = wr * step_us
        touched = (j, j + 1)
    for i in touched:
        if d[i] == 0.0:  # the pinned zero
            delta[i] = 0.0
    return delta, touched


def update_vector(
    d: Array,
    p: Array,
    e_i: float,
    step_us: float,
    p_gamma: float,
    distribution: Distribution,
    interp: Interp,
) -> tuple[Array, int, float]:
    """``(Δp, j, ξ)`` for a throttled update ``step_us = λΥ`` at error ``e_i``; ξ the split's."""
    j, xi_lookup = fraction(d, e_i, interp)
    dl = floats(d)
    xi = split_fraction(dl, j, xi_lookup, e_i, distribution)
    delta, _ = deltas(floats(d), floats(p), j, xi, e_i, step_us, p_gamma, distribution)
    return np.array(delta, dtype=np.float64), j, xi


def gap_range(n: int, touched: tuple[int, ...] | None) -> tuple[int, int]:
    """``[lo, hi)``: the gaps ``p_{i+1} - p_i`` a change at ``touched`` can close."""
    if touched is None:
        return 0, n - 1
    return max(min(touched) - 1, 0), min(max(touched) + 1, n - 1)


#: The smallest gap ``p_{i+1} - p_i`` [µs] an update may leave: 1 ns, the engine's pulse
#: resolution. Without a floor, a guard that halves a closing gap at every pulse (a point
#: pushed again and again toward a neighbour it may not pass) lets the gap shrink
#: geometrically until the two points are equal in floating point, and the map is then no
#: longer strictly monotone: it can be neither saved nor loaded.
MIN_GAP_US = 1e-3


def monotone_limit_range(
    p: list[float], delta: list[float], lo: int, hi: int, min_gap_us: float = MIN_GAP_US
) -> float:
    """:func:`monotone_limit` over the gaps ``lo..hi-1`` only (``Δp`` is 0 elsewhere)."""
    s = math.inf
    for i in range(lo, hi):
        closing = delta[i + 1] - delta[i]
        if closing < 0.0:
            # a vanishing step gives inf, as it should; a gap already at the floor gives 0
            v = max(p[i + 1] - p[i] - min_gap_us, 0.0) / -closing
            if v < s:
                s = v
    return s


def monotone_limit(p: Array, delta: Array, min_gap_us: float = MIN_GAP_US) -> float:
    """Largest ``s ≥ 0`` for which every gap of ``p + s·Δp`` stays ≥ ``min_gap_us`` [µs]
    (inf if no gap closes); 0 = strictly increasing, nothing more."""
    pl = floats(p)
    return monotone_limit_range(pl, floats(delta), 0, len(pl) - 1, min_gap_us)
