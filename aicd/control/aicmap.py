"""The AIC control map: log-spaced displacements → learned pulses (chapter 4).

Units: displacements and errors in counts, pulses in signed µs, ``µ`` in µs/count,
``A`` in µs/sqrt(count), ``B`` in counts/µs².

Table: ``d`` strictly increasing and finite, ``p`` the same length, finite and strictly
increasing along ``d`` (a monotone map, so ``sgn(p_j) = sgn(d_j)``), ``p = 0`` at
``d = 0``. The point (0, 0) always belongs to the table: when ``d`` has no 0 it is added
as a *virtual* point (used by lookups, never shown in ``d``/``p`` nor persisted).
It is pinned: no update moves it (no pulse, no motion).

``lookup(e)``: ``p = interpolate(d, p, e, interp)`` (:mod:`aicd.control.interpolation`);
``lookup(0) = 0``. Stability clamp (eq. 27, 116–117; ``B = 0`` = off): with ``B > 0``,
``|p| ← min(|p|, 2·sqrt(|e|/B))`` and ``sgn(p) ← sgn(e)``.

``update(e_i, e_f, lam, distribution)``, once per delivered pulse:

1. ``A_k = (1-α)A_{k-1} + α·mean(|p_j|/sqrt|d_j|)`` and ``µ = µ(e_i)``
   (:mod:`aicd.control.sensitivity`); ``Υ = µ·e_f`` (eq. 31).
2. ``Δp`` from ``λΥ`` by the distribution (:mod:`aicd.control.distribution`).
3. Guard: the new table must stay strictly monotone, every gap ``p_{i+1} - p_i`` at
   least ``MIN_GAP_US`` (1 ns, the engine's pulse resolution). If ``p + Δp`` would not, the
   ``guard`` decides: ``"raise"`` (default; ``MapUpdateError``, nothing changes),
   ``"skip"`` (nothing changes, counted), ``"limit"`` (apply ``s·Δp`` with ``s`` half
   the scale at which a gap would reach the floor; counted, ``s`` reported). The floor
   keeps repeated halving from making two points equal in floating point.
4. With ``B > 0`` every ``p_j`` is then clamped to the envelope at ``d_j`` (eq. 116;
   the minimum of two increasing sequences, so the table stays monotone).

A failed call (bad argument, or ``guard="raise"`` refusing) changes no state.

Implementation (the per-pulse path): the table is kept as plain floats
(:class:`~aicd.control.interpolation.Table`, with ``ln|d|`` and ``ln|p|`` cached), with
the fit terms ``|p_j|/sqrt|d_j|`` and their mean kept for the current table; an update
computes ``Δp`` only where the distribution puts it, checks only the gaps next to those
points, and refreshes the caches there. The constructor validates the table once;
what the map computes from it afterwards is not validated again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from aicd.control.config import DEFAULT_D_GRID
from aicd.control.distribution import (
    MIN_GAP_US,
    check_distribution,
    deltas,
    gap_range,
    monotone_limit_range,
    split_fraction,
)
from aicd.control.interpolation import (
    Table,
    as_finite_vector,
    check_choice,
    check_finite,
    check_mode,
    validate_table,
)
from aicd.control.sensitivity import SqrtSensitivity, fit_term, mean_fit, mu_of
from aicd.control.stability import clamp_pulse
from aicd.control.training import training_table

Array = npt.NDArray[np.float64]
MAP_FORMAT = "aicd.aicmap"
MAP_VERSION = 1
GUARDS: tuple[str, ...] = ("raise", "skip", "limit")


class MapUpdateError(ValueError):
    """An update would make the map non-monotone (``guard="raise"``); nothing changed."""


@dataclass(frozen=True)
class UpdateResult:
    """What one update did (plain values; the bracket is given by its displacements)."""

    e_i: float
    e_f: float
    lam: float
    distribution: str
    a: float
    mu_us_per_count: float
    upsilon_us: float
    p_gamma_us: float
    d_left_counts: float
    d_right_counts: float
    xi: float
    scale: float
    outcome: str  # "applied" | "limited" | "skipped"
    clamped: bool
    delta_us: list[float] = field(default_factory=list)


def _check_b(b: float) -> float:
    v = check_finite("stability_b", b)
    if v < 0.0:
        raise ValueError(f"stability_b must be >= 0 counts/µs² (0 = off), got {b!r}")
    return v


class AICMap:
    """Displacement→pulse map with lookup, sensitivity and update (module doc)."""

    def __init__(
        self,
        d: Sequence[float] | Array,
        p: Sequence[float] | Array,
        interp: str = "loglog",
        *,
        alpha: float = 1.0,
        stability_b: float = 0.0,
        a: float | None = None,
    ) -> None:
        dv = as_finite_vector("d", d)
        pv = as_finite_vector("p", p)
        if dv.shape != pv.shape:
            raise ValueError(f"d and p must have the same length, got {dv.size} and {pv.size}")
        self._virtual_zero = not bool((dv == 0.0).any())
        if self._virtual_zero:
            k = int(np.searchsorted(dv, 0.0))
            dv = np.insert(dv, k, 0.0)
            pv = np.insert(pv, k, 0.0)
        validate_table(dv, pv)
        self.interp = check_mode(interp)
        self.stability_b = _check_b(stability_b)
        self._t = Table(dv, pv)
        self._zero = self._t.d.index(0.0)
        self._terms = [fit_term(dj, pj) for dj, pj in zip(self._t.d, self._t.p, strict=True)]
        self._fit = mean_fit(self._terms, len(self._terms) - 1)
        a0 = self._fit if a is None else check_finite("a", a)
        self._sens = SqrtSensitivity(alpha, a0)
        self.counters = {"applied": 0, "limited": 0, "skipped": 0, "clamped": 0}
        self.last_update: UpdateResult | None = None

    # ----- views -------------------------------------------------------------------
    def _shown(self, values: list[float]) -> list[float]:
        if self._virtual_zero:
            return values[: self._zero] + values[self._zero + 1 :]
        return list(values)

    def _visible(self, values: list[float]) -> Array:
        return np.array(self._shown(values), dtype=np.float64)

    @property
    def d(self) -> Array:
        """Displacements [counts] as given (copy; no virtual zero)."""
        return self._visible(self._t.d)

    @property
    def p(self) -> Array:
        """Pulses [µs] matching :attr:`d` (copy)."""
        return self._visible(self._t.p)

    @property
    def alpha(self) -> float:
        return self._sens.alpha

    @property
    def a(self) -> float:
        """The sensitivity filter state ``A_k`` [µs/sqrt(count)]."""
        return self._sens.a

    # ----- lookup ------------------------------------------------------------------
    def lookup_unclamped(self, e: float) -> float:
        x = check_finite("e", e)
        if x == 0.0:
            return 0.0
        return self._t.lookup(x, self.interp)[2]

    def lookup(self, e: float) -> float:
        """Pulse [µs] meant to move the axis by ``e`` counts (clamped if ``B > 0``)."""
        p = self.lookup_unclamped(e)
        b = self.stability_b
        return p if b <= 0.0 else clamp_pulse(p, float(e), b)

    def sensitivity(self, e: float) -> float:
        """µ(e) [µs/count] as the next update would use it (eq. 43–46)."""
        x = check_finite("e", e)
        return mu_of(self._sens.blend(self._fit), x)

    # ----- update ------------------------------------------------------------------
    def update(
        self,
        e_i: float,
        e_f: float,
        lam: float,
        distribution: str = "enhanced",
        *,
        guard: str = "raise",
    ) -> UpdateResult:
        """Learn from one pulse: error before ``e_i`` and after ``e_f`` [counts]."""
        ei = check_finite("e_i", e_i)
        ef = check_finite("e_f", e_f)
        lv = check_finite("lam", lam)
        if not (0.0 <= lv <= 1.0):
            raise ValueError(f"lam must be in [0, 1], got {lam!r}")
        dist = check_distribution(distribution)
        check_choice("guard", guard, GUARDS)
        if ei == 0.0:
            raise ValueError("e_i = 0: the pulse at d = 0 is pinned to 0, nothing to learn")
        t = self._t
        d, p = t.d, t.p
        a_next = self._sens.blend(self._fit)
        mu = mu_of(a_next, ei)
        upsilon = mu * ef
        j, xi_lookup, p_gamma = t.lookup(ei, self.interp)
        xi = split_fraction(d, j, xi_lookup, ei, dist)
        delta, touched = deltas(d, p, j, xi, ei, lv * upsilon, p_gamma, dist)
        n = len(p)
        s_crit = monotone_limit_range(p, delta, *gap_range(n, touched))
        scale, outcome = 1.0, "applied"
        if s_crit <= 1.0:
            if guard == "raise":
                raise MapUpdateError(
                    f"update Δp = {np.round(self._visible(delta), 3).tolist()} µs at "
                    f"e_i = {ei:g} would make the map non-monotone (a gap reaches "
                    f"the {MIN_GAP_US:g} µs floor at {s_crit:.3g} of the step); map unchanged"
                )
            scale, outcome = (0.0, "skipped") if guard == "skip" else (0.5 * s_crit, "limited")
        new_p = list(p)
        for i in range(n) if touched is None else touched:
            new_p[i] = p[i] + scale * delta[i]
        clamped = False
        b = self.stability_b
        if b > 0.0:
            limited = [clamp_pulse(pj, dj, b) for dj, pj in zip(d, new_p, strict=True)]
            clamped = limited != new_p
            new_p = limited
            touched = None
        # commit (nothing above changed state)
        self._sens.a = a_next
        t.set_p(new_p, touched)
        terms = list(self._terms)
        for i in range(n) if touched is None else touched:
            terms[i] = fit_term(d[i], new_p[i])
        self._terms = terms
        self._fit = mean_fit(terms, n - 1)
        self.counters[outcome] += 1
        self.counters["clamped"] += int(clamped)
        result = UpdateResult(
            e_i=ei,
            e_f=ef,
            lam=lv,
            distribution=dist,
            a=a_next,
            mu_us_per_count=mu,
            upsilon_us=upsilon,
            p_gamma_us=p_gamma,
            d_left_counts=d[j],
            d_right_counts=d[j + 1],
            xi=xi,
            scale=scale,
            outcome=outcome,
            clamped=clamped,
            delta_us=self._shown([scale * v for v in delta]),
        )
        self.last_update = result
        return result

    # ----- construction from training ----------------------------------------------
    @classmethod
    def from_training(
        cls,
        pulses: Sequence[float] | Array,
        displacements: Sequence[float] | Array,
        d_grid: Sequence[float] | Array = DEFAULT_D_GRID,
        interp: str = "loglog",
        **kwargs: Any,
    ) -> AICMap:
        """Initial map from open-loop training pulses (eq. 22–25; rules in
        :mod:`aicd.control.training`); ``interp`` and ``kwargs`` as for the constructor."""
        grid, p0 = training_table(pulses, displacements, d_grid)
        return cls(grid, p0, interp, **kwargs)

    # ----- persistence -------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON/YAML-safe form (versioned) of everything the map knows."""
        return {
            "format": MAP_FORMAT,
            "version": MAP_VERSION,
            "d_counts": [float(v) for v in self.d],
            "p_us": [float(v) for v in self.p],
            "interp": self.interp,
            "alpha": self.alpha,
            "a": self.a,
            "stability_b_counts_per_us2": self.stability_b,
            "counters": dict(self.counters),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AICMap:
        if not isinstance(data, dict):
            raise TypeError(f"a map dict is expected, got {type(data).__name__}")
        keys = {
            "format", "version", "d_counts", "p_us", "interp", "alpha", "a",
            "stability_b_counts_per_us2", "counters",
        }  # fmt: skip
        unknown = sorted(set(data) - keys)
        missing = sorted(keys - set(data) - {"counters"})
        if unknown or missing:
            raise ValueError(f"map dict: unknown keys {unknown}, missing keys {missing}")
        if data["format"] != MAP_FORMAT or data["version"] != MAP_VERSION:
            raise ValueError(
                f"map dict: expected format {MAP_FORMAT!r} version {MAP_VERSION}, "
                f"got {data['format']!r} version {data['version']!r}"
            )
        m = cls(
            data["d_counts"],
            data["p_us"],
            data["interp"],
            alpha=data["alpha"],
            stability_b=data["stability_b_counts_per_us2"],
            a=data["a"],
        )
        counters = data.get("counters", {})
        if not isinstance(counters, dict) or set(counters) - set(m.counters):
            raise ValueError(f"map dict: counters must have keys {sorted(m.counters)}")
        for key, val in counters.items():
            if isinstance(val, bool) or not isinstance(val, int) or val < 0:
                raise ValueError(f"map dict: counters.{key} must be an int >= 0, got {val!r}")
            m.counters[key] = val
        return m

    def status(self) -> dict[str, Any]:
        st = self.to_dict()
        st["last_update"] = None if self.last_update is None else asdict(self.last_update)
        return st

    def copy(self) -> AICMap:
        return AICMap.from_dict(self.to_dict())
