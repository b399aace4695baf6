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

Implementation: the lookup runs on plain Python floats (:class:`Table`: ``d`` and ``p``
as lists with ``ln|d_j|`` and ``ln|p_j|`` cached, the pchip slopes computed when first
needed), the per-pulse path of :class:`~aicd.control.aicmap.AICMap`; the array
functions below are thin wrappers that build a :class:`Table` and give the same floats.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Iterable, Sequence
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
    """``x`` as a float; ``TypeError`` unless a real number, ``ValueError`` unless finite."""
    if type(x) is float:  # the common case, checked without the isinstance chain
        if math.isfinite(x):
            return x
        raise ValueError(f"{name} must be finite, got {x!r}")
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


def floats(values: Iterable[float] | Array) -> list[float]:
    """``values`` as a list of Python floats (an array's or a sequence's)."""
    return [float(v) for v in values]


def _log_abs(v: float) -> float:
    """``ln|v|``, or 0.0 at ``v = 0`` (never used there: no log segment ends at 0)."""
    return math.log(abs(v)) if v != 0.0 else 0.0


def _bracket(d: Sequence[float], x: float) -> int:
    j = bisect_right(d, x) - 1
    n2 = len(d) - 2
    return 0 if j < 0 else (n2 if j > n2 else j)


def bracket(d: Array, x: float) -> int:
    """Eq. 37: the largest ``j`` with ``d_j <= x``, held to ``0..n-2``."""
    return _bracket(floats(d), x)


def _locate(
    d: Sequence[float], log_d: Sequence[float], x: float, interp: str
) -> tuple[int, float, bool]:
    """``(j, ξ, log)``: bracket, fraction and whether the log-log formula applies there."""
    j = _bracket(d, x)
    d0 = d[j]
    d1 = d[j + 1]
    if interp == "loglog" and d0 != 0.0 and d1 != 0.0 and x != 0.0 and (x > 0) == (d0 > 0):
        l0 = log_d[j]
        return j, (math.log(abs(x)) - l0) / (log_d[j + 1] - l0), True
    return j, (x - d0) / (d1 - d0), False


def fraction(d: Array, x: float, interp: Interp) -> tuple[int, float]:
    """``(j, ξ)``: the bracket and the interpolation variable the lookup uses at ``x``.

    ``ξ`` is the log fraction on log-log segments and the linear one everywhere else.
    Beyond the table ends ``ξ`` is outside [0, 1].
    """
    dl = floats(d)
    j, xi, _ = _locate(dl, [_log_abs(v) for v in dl], x, interp)
    return j, xi


def _pchip_slopes(d: Sequence[float], p: Sequence[float]) -> list[float]:
    n = len(d)
    h = [d[k + 1] - d[k] for k in range(n - 1)]
    delta = [(p[k + 1] - p[k]) / h[k] for k in range(n - 1)]
    if n == 2:
        return [delta[0], delta[0]]
    m = [0.0] * n
    for k in range(1, n - 1):
        if delta[k - 1] * delta[k] > 0.0:
            w1 = 2.0 * h[k] + h[k - 1]
            w2 = h[k] + 2.0 * h[k - 1]
            m[k] = (w1 + w2) / (w1 / delta[k - 1] + w2 / delta[k])
    m[0] = _pchip_end(h[0], h[1], delta[0], delta[1])
    m[-1] = _pchip_end(h[-1], h[-2], delta[-1], delta[-2])
    return m


def pchip_slopes(d: Array, p: Array) -> Array:
    """Fritsch–Carlson slopes (µs/count) at every knot, as Matlab ``pchip``."""
    return np.array(_pchip_slopes(floats(d), floats(p)), dtype=np.float64)


def _pchip_end(h0: float, h1: float, m0: float, m1: float) -> float:
    s = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if math.copysign(1.0, s) != math.copysign(1.0, m0):
        return 0.0
    if math.copysign(1.0, m0) != math.copysign(1.0, m1) and abs(s) > abs(3.0 * m0):
        return 3.0 * m0
    return s


def _pchip_eval(
    d: Sequence[float], p: Sequence[float], m: Sequence[float], j: int, x: float
) -> float:
    if x < d[0]:
        return p[0] + m[0] * (x - d[0])
    if x > d[-1]:
        return p[-1] + m[-1] * (x - d[-1])
    h = d[j + 1] - d[j]
    t = (x - d[j]) / h
    h00 = (1.0 + 2.0 * t) * (1.0 - t) ** 2
    h10 = t * (1.0 - t) ** 2
    h01 = t * t * (3.0 - 2.0 * t)
    h11 = t * t * (t - 1.0)
    return h00 * p[j] + h10 * h * m[j] + h01 * p[j + 1] + h11 * h * m[j + 1]


class Table:
    """A validated table as plain floats, with the caches the lookup uses.

    ``d`` never changes; :meth:`set_p` replaces ``p`` (refreshing ``ln|p_j|`` at the
    indices given, or everywhere, and dropping the pchip slopes). The lists are owned
    by the table: callers read them and never modify them in place.
    """

    __slots__ = ("_slopes", "d", "log_d", "log_p", "p")

    def __init__(self, d: Iterable[float] | Array, p: Iterable[float] | Array) -> None:
        self.d = floats(d)
        self.p = floats(p)
        self.log_d = [_log_abs(v) for v in self.d]
        self.log_p = [_log_abs(v) for v in self.p]
        self._slopes: list[float] | None = None

    def set_p(self, p: list[float], changed: Iterable[int] | None = None) -> None:
        """Take ``p`` as the new pulses; ``changed``: the indices that differ (None: any)."""
        log_p = list(self.log_p)
        for i in range(len(p)) if changed is None else changed:
            log_p[i] = _log_abs(p[i])
        self.p = p
        self.log_p = log_p
        self._slopes = None

    def slopes(self) -> list[float]:
        """The pchip slopes of the current table (computed once per table)."""
        if self._slopes is None:
            self._slopes = _pchip_slopes(self.d, self.p)
        return self._slopes

    def locate(self, x: float, interp: str) -> tuple[int, float, bool]:
        """``(j, ξ, log)`` as :func:`fraction`, plus whether the log-log formula applies."""
        return _locate(self.d, self.log_d, x, interp)

    def lookup(self, x: float, interp: str) -> tuple[int, float, float]:
        """``(j, ξ, p)``: :func:`fraction` and :func:`interpolate` at ``x`` together."""
        d = self.d
        p = self.p
        j, xi, log = _locate(d, self.log_d, x, interp)
        if interp == "nearest":
            best = 0
            dist = abs(d[0] - x)
            for k in range(1, len(d)):
                v = abs(d[k] - x)
                if v < dist:  # strict: ties keep the lower d
                    best = k
                    dist = v
            return j, xi, p[best]
        if interp == "pchip":
            return j, xi, _pchip_eval(d, p, self.slopes(), j, x)
        if xi == 0.0:  # at a knot: the stored value, exactly
            return j, xi, p[j]
        if xi == 1.0:
            return j, xi, p[j + 1]
        if log:
            lp = (1.0 - xi) * self.log_p[j] + xi * self.log_p[j + 1]
            return j, xi, math.copysign(math.exp(lp), d[j])
        return j, xi, p[j] + xi * (p[j + 1] - p[j])


def interpolate(d: Array, p: Array, x: float, interp: Interp, slopes: Array | None = None) -> float:
    """The pulse (µs) the table gives for displacement ``x`` counts (module doc)."""
    t = Table(d, p)
    if slopes is not None:
        t._slopes = floats(slopes)
    return t.lookup(x, interp)[2]
