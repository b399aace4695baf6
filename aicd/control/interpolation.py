"""Pulse lookup on a displacement→pulse table (chapter 4.3). Pure functions on arrays.

The table is ``(d, p)``: ``d`` displacements in counts, strictly increasing, always
containing ``d = 0`` with ``p = 0`` (a caller whose grid has no 0 inserts it as a
virtual, pinned point; see :mod:`aicd.control.aicmap`); ``p`` pulses in signed µs,
strictly increasing (so ``sgn(p_j) = sgn(d_j)``).

Bracket (eq. 37): ``j`` = the largest index with ``d_j ≤ x``, held to ``0..n-2`` so a
query beyond either end uses the end segment (extrapolation).

Modes, for a query ``x`` counts, bracket ``j``:

``linear``   ``ξ = (x - d_j)/(d_{j+1} - d_j)``; ``p = p_j + ξ(p_{j+1} - p_j)`` (eq. 38–39).
``loglog``   on a segment whose ends are both nonzero (same sign, since 0 is a grid
             point): ``ξ = (ln|x| - ln|d_j|)/(ln|d_{j+1}| - ln|d_j|)``,
             ``p = sgn(d_j)·exp((1-ξ)ln|p_j| + ξ ln|p_{j+1}|)`` (eq. 41–42; the sign of
             the nearest ordinate, which on a sign-consistent table is ``sgn(d_j)``).
             On the two segments that end at ``d = 0`` (|x| below the smallest nonzero
             |d| on that side) the log is undefined, so the lookup is **linear toward
             (0, 0)**: ``ξ`` and ``p`` as for ``linear``. Beyond the ends: the end
             segment's power law (ξ outside [0, 1]).
``nearest``  ``p = p_j`` for ``j = argmin |d_j - x|`` (eq. 34–35; ties → the lower d).
             Reported ``ξ`` (for update splits) is the linear one.
``pchip``    Fritsch–Carlson monotone piecewise cubic Hermite (Matlab ``pchip``, same
             slopes as SciPy's ``PchipInterpolator``: weighted harmonic mean inside,
             shape-preserving three-point ends). Beyond the ends: linear with the end
             slope. Reported ``ξ`` is the linear one.

Every function here assumes a validated table (:func:`validate_table`).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
Interp = Literal["loglog", "linear", "nearest", "pchip"]
INTERP_MODES: tuple[str, ...] = ("loglog", "linear", "nearest", "pchip")


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``, else a ``ValueError`` listing them."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def check_mode(interp: str) -> Interp:
    return check_choice("interp", interp, INTERP_MODES)  # type: ignore[return-value]


def as_finite_vector(name: str, values: object) -> Array:
    """A 1-D float64 copy of ``values``; raises if it is not numeric, finite and non-empty."""
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a sequence of numbers: {exc}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"{name} must be finite; {name}[{bad[0]}] = {arr[bad[0]]}")
    return arr


def check_finite(name: str, x: object) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float | np.floating | np.integer):
        raise TypeError(f"{name} must be a real number, got {type(x).__name__}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return v


def check_strictly_increasing(name: str, values: Array, against: str = "index") -> None:
    steps = np.diff(values)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must be strictly increasing along {against}; "
            f"{name}[{i}] = {values[i]:g} >= {name}[{i + 1}] = {values[i + 1]:g}"
        )


def validate_table(d: Array, p: Array) -> None:
    """Raise ``ValueError`` unless ``(d, p)`` is a usable table (see module doc)."""
    if d.shape != p.shape:
        raise ValueError(f"d and p must have the same length, got {d.size} and {p.size}")
    if d.size < 2:
        raise ValueError("the table needs at least one nonzero displacement besides d = 0")
    check_strictly_increasing("d", d)
    zero = np.flatnonzero(d == 0.0)
    if zero.size != 1:
        raise ValueError("the table must contain d = 0 exactly once")
    if p[zero[0]] != 0.0:
        raise ValueError(f"p at d = 0 must be 0, got {p[zero[0]]:g}")
    check_strictly_increasing("p", p, against="d (a monotone map, sgn(p) = sgn(d))")


def bracket(d: Array, x: float) -> int:
    """Eq. 37: the largest ``j`` with ``d_j <= x``, held to ``0..n-2``."""
    j = int(np.searchsorted(d, x, side="right")) - 1
    return min(max(j, 0), d.size - 2)


def _log_segment(d: Array, j: int) -> bool:
    return bool(d[j] != 0.0 and d[j + 1] != 0.0)


def fraction(d: Array, x: float, interp: Interp) -> tuple[int, float]:
    """``(j, ξ)``: the bracket and the interpolation variable the lookup uses at ``x``.

    ``ξ`` is the log fraction on log-log segments and the linear one everywhere else.
    Beyond the table ends ``ξ`` is outside [0, 1].
    """
    j = bracket(d, x)
    if interp == "loglog" and _log_segment(d, j) and x != 0.0 and (x > 0) == (d[j] > 0):
        lx = math.log(abs(x))
        l0 = math.log(abs(d[j]))
        l1 = math.log(abs(d[j + 1]))
        return j, (lx - l0) / (l1 - l0)
    return j, float((x - d[j]) / (d[j + 1] - d[j]))


def pchip_slopes(d: Array, p: Array) -> Array:
    """Fritsch–Carlson slopes (µs/count) at every knot, as Matlab ``pchip``."""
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


def _pchip_end(h0: float, h1: float, m0: float, m1: float) -> float:
    s = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if math.copysign(1.0, s) != math.copysign(1.0, m0):
        return 0.0
    if math.copysign(1.0, m0) != math.copysign(1.0, m1) and abs(s) > abs(3.0 * m0):
        return 3.0 * m0
    return s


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


def interpolate(d: Array, p: Array, x: float, interp: Interp, slopes: Array | None = None) -> float:
    """The pulse (µs) the table gives for displacement ``x`` counts (module doc)."""
    if interp == "nearest":
        return float(p[int(np.argmin(np.abs(d - x)))])
    j, xi = fraction(d, x, interp)
    if interp == "pchip":
        m = pchip_slopes(d, p) if slopes is None else slopes
        return _pchip_eval(d, p, m, j, x)
    if xi == 0.0 or xi == 1.0:  # at a knot: the stored value, exactly
        return float(p[j] if xi == 0.0 else p[j + 1])
    if interp == "loglog" and _log_segment(d, j) and x != 0.0 and (x > 0) == (d[j] > 0):
        lp = (1.0 - xi) * math.log(abs(p[j])) + xi * math.log(abs(p[j + 1]))
        return math.copysign(math.exp(lp), d[j])
    return float(p[j] + xi * (p[j + 1] - p[j]))
