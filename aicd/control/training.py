"""Initial AIC map from open-loop training pulses (chapter 4, eq. 22–25).

``training_table(pulses, displacements, d_grid)``: the (displacement [counts],
pulse [µs]) pairs, plus the anchor (0, 0), sorted by displacement and interpolated
**linearly** onto ``d_grid``; beyond the outermost pairs the end segments are
extrapolated linearly (eq. 37–39 with ξ outside [0, 1]).

* A pair that did not move (displacement 0) is dropped: it says only that the pulse
  was below break-away.
* Pairs with equal displacement are merged, their pulses averaged.
* Refused (``ValueError``): NaN/inf, unequal lengths, a pair that moved against its
  pulse's sign, data that is not monotone (a longer pulse moving less), a side of the
  grid (negative or positive) with no training pair on it.

With the source's session (eq. 22 pulses, the consistent pairing of SPEC.md) this
gives eq. 24 to within 0.5 µs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from aicd.control.interpolation import as_finite_vector

Array = npt.NDArray[np.float64]


def training_table(
    pulses: Sequence[float] | Array,
    displacements: Sequence[float] | Array,
    d_grid: Sequence[float] | Array,
) -> tuple[Array, Array]:
    """``(d_grid, p0)``: the grid as an array and the interpolated pulses [µs] on it."""
    pt = as_finite_vector("pulses", pulses)
    dt = as_finite_vector("displacements", displacements)
    if pt.shape != dt.shape:
        raise ValueError(f"pulses and displacements must pair up, got {pt.size} and {dt.size}")
    moved = dt != 0.0
    wrong = np.flatnonzero(moved & (np.sign(pt) != np.sign(dt)))
    if wrong.size:
        i = int(wrong[0])
        raise ValueError(
            f"training pair {i}: pulse {pt[i]:g} µs moved {dt[i]:g} counts, "
            "against the pulse's sign"
        )
    dd, inv = np.unique(dt[moved], return_inverse=True)
    pp = np.bincount(inv, weights=pt[moved]) / np.bincount(inv)
    k = int(np.searchsorted(dd, 0.0))
    dd = np.insert(dd, k, 0.0)
    pp = np.insert(pp, k, 0.0)
    steps = np.diff(pp)
    if (steps <= 0.0).any():
        i = int(np.flatnonzero(steps <= 0.0)[0])
        raise ValueError(
            "training data is not monotone: displacement "
            f"{dd[i]:g} came from pulse {pp[i]:g} µs but {dd[i + 1]:g} from {pp[i + 1]:g} µs"
        )
    grid = as_finite_vector("d_grid", d_grid)
    if (grid < 0).any() and k == 0:
        raise ValueError("d_grid has negative points but no training pair moved negative")
    if (grid > 0).any() and k == dd.size - 1:
        raise ValueError("d_grid has positive points but no training pair moved positive")
    idx = np.clip(np.searchsorted(dd, grid, side="right") - 1, 0, dd.size - 2)
    xi = (grid - dd[idx]) / (dd[idx + 1] - dd[idx])
    p0 = pp[idx] + xi * (pp[idx + 1] - pp[idx])
    return grid, p0
