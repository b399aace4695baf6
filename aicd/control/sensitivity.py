"""Pulse sensitivity µ = ∂p/∂d from the square-root fit of the map (chapter 4.4).

Fit (eq. 43–44): ``p(d) = A·sgn(d)·sqrt|d|`` with ``A = mean_j(|p_j|/sqrt|d_j|)`` over
the map's nonzero displacements [µs/sqrt(count)].

Filter (eq. 46, optional): at each update ``A_k = (1-α)·A_{k-1} + α·mean_j(...)``
with ``α ∈ [0, 1]``; ``α = 1`` (the default) is the unfiltered fit of eq. 44.
``A_0`` is the fit of the map the estimator starts with.

Sensitivity (eq. 45) [µs/count]: ``µ(d) = A/(2·sqrt|d|)`` for ``|d| ≥ 1`` and
``µ = A/2`` for ``|d| < 1`` — ``µ(0) = A/2`` is the mean of ``µ(-1)`` and ``µ(1)``
(one count is the smallest measurable displacement), and the same value is used for
fractional errors below one count, where the formula would grow without bound.

The mean is a correctly rounded sum (``math.fsum``) of the per-point terms
(:func:`fit_term`), so a caller that keeps the terms of an unchanged table (the map
does, refreshing only the points an update moved) gets the same float.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


def fit_term(d: float, p: float) -> float:
    """One point's ``|p_j|/sqrt|d_j|`` [µs/sqrt(count)]; 0 at ``d_j = 0`` (not fitted)."""
    return abs(p) / math.sqrt(abs(d)) if d != 0.0 else 0.0


def mean_fit(terms: Iterable[float], count: int) -> float:
    """Eq. 44 from the terms of :func:`fit_term` (``count`` = the nonzero d's)."""
    return math.fsum(terms) / count


def sqrt_fit(d: Array | Iterable[float], p: Array | Iterable[float]) -> float:
    """Eq. 44: ``A = mean(|p_j|/sqrt|d_j|)`` over ``d_j ≠ 0`` [µs/sqrt(count)]."""
    dl = [float(v) for v in d]
    count = sum(1 for v in dl if v != 0.0)
    if count == 0:
        raise ValueError("the square-root fit needs at least one nonzero displacement")
    return mean_fit((fit_term(dv, float(pv)) for dv, pv in zip(dl, p, strict=True)), count)


def mu_of(a: float, d: float) -> float:
    """Eq. 45 with coefficient ``a``: ``a/(2 sqrt|d|)``, ``a/2`` for ``|d| < 1`` [µs/count]."""
    return a / (2.0 * math.sqrt(abs(d))) if abs(d) >= 1.0 else a / 2.0


def check_alpha(alpha: float) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, int | float):
        raise TypeError(f"alpha must be a real number in [0, 1], got {type(alpha).__name__}")
    a = float(alpha)
    if not (0.0 <= a <= 1.0):
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    return a


class SqrtSensitivity:
    """The square-root-fit sensitivity estimator with the optional filter of eq. 46.

    ``a`` is the filter state ``A_{k}`` (the coefficient used by the last update, or
    ``A_0``). :meth:`peek` gives the coefficient the next update would use without
    changing anything; :meth:`advance` commits it (called once per update).
    """

    def __init__(self, alpha: float, a0: float) -> None:
        self.alpha = check_alpha(alpha)
        if not (math.isfinite(a0) and a0 > 0.0):
            raise ValueError(f"A must be finite and > 0, got {a0!r}")
        self.a = float(a0)

    def blend(self, fit: float) -> float:
        """``(1-α)·A_k + α·fit``: the next coefficient given the map's current fit."""
        return (1.0 - self.alpha) * self.a + self.alpha * fit

    def peek(self, d: Array, p: Array) -> float:
        return self.blend(sqrt_fit(d, p))

    def advance(self, d: Array, p: Array) -> float:
        self.a = self.peek(d, p)
        return self.a

    def mu(self, d_grid: Array, p: Array, e: float) -> float:
        """µ(e) [µs/count] with the coefficient the next update would use."""
        return mu_of(self.peek(d_grid, p), e)
