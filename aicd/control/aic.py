"""The AIC impulse controller (chapter 4.6): an :class:`AICMap` plus its learning loop.

Per positioning pulse (errors in counts, pulses in signed µs):

1. ``next_pulse(e_i)``: ``p = map.lookup(e_i)`` (log-log by default; clamped to the
   stability envelope when ``stability_b > 0``; ``0`` for ``e_i = 0``).
2. The engine applies ``sgn(p)·Vsat`` for ``|p|`` µs and waits for the settle.
3. ``observe(e_i, p_us, e_f)``: if ``lam > 0`` and ``e_i ≠ 0``,
   ``map.update(e_i, e_f, lam, distribution, guard=update_guard)``: ``Υ = µ(e_i)·e_f``
   spread by the distribution (by default ``enhanced``, the source's split: eq. 61–62
   with ξ linear in d, eq. 55–57; ``enhanced-lookup-xi`` is the same split with the
   log-log lookup's own fraction, a variant; see :mod:`aicd.control.distribution`).
   ``p_us`` is recorded; the update locates the points by ``e_i`` as the source does
   (eq. 55).

``update_guard`` (default ``"limit"``) says what an update that would make the map
non-monotone does: ``"limit"`` applies half of the largest step that keeps it
monotone, ``"skip"`` drops it, ``"raise"`` raises :class:`MapUpdateError` out of
``observe``. Limited and skipped updates are counted in ``status()``.

Cold start: the map is built from open-loop training (``training_pulses()``, default
``±100, ±1000, ±1e4, ±1e5, ±1e6`` µs) with :meth:`train`; until then
``needs_training()`` is true and ``next_pulse`` raises ``RuntimeError``.

State (:class:`~aicd.control.protocols.StatefulLaw`): ``{"law": "aic", "version": 1,
"map": AICMap.to_dict()}`` or None while untrained; the fingerprint names the d grid the
law trains on (``aic/state-v1/d_grid=...``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from aicd.control import lawstate
from aicd.control.aicmap import GUARDS, AICMap
from aicd.control.config import DEFAULT_D_GRID, DEFAULT_TRAINING_PULSES_US
from aicd.control.distribution import check_distribution
from aicd.control.interpolation import (
    as_finite_vector,
    check_choice,
    check_finite,
    check_mode,
)
from aicd.control.protocols import LawContext
from aicd.control.sensitivity import check_alpha


def map_field(name: str, v: Any) -> AICMap:
    """A state field that holds an :meth:`AICMap.to_dict` (a lawstate rule)."""
    try:
        return AICMap.from_dict(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"state field {name!r}: {exc}") from None


class AICController:
    """Adaptive Impulse Control (an :class:`~aicd.control.protocols.ImpulseLaw`).

    ``interp``, ``alpha``, ``stability_b`` and ``d_grid`` shape the maps :meth:`train`
    builds; a map given (``aic_map``) or assigned to ``.map`` keeps its own settings.
    """

    name = "aic"
    STATE_VERSION = 1

    def __init__(
        self,
        aic_map: AICMap | None = None,
        *,
        lam: float = 0.1,
        distribution: str = "enhanced",
        interp: str = "loglog",
        alpha: float = 1.0,
        stability_b: float = 0.0,
        update_guard: str = "limit",
        d_grid: Sequence[float] = DEFAULT_D_GRID,
        training_pulses_us: Sequence[float] = DEFAULT_TRAINING_PULSES_US,
    ) -> None:
        lv = check_finite("lam", lam)
        if not (0.0 <= lv <= 1.0):
            raise ValueError(f"lam must be in [0, 1], got {lam!r}")
        check_choice("update_guard", update_guard, GUARDS)
        if aic_map is not None and not isinstance(aic_map, AICMap):
            raise TypeError(f"aic_map must be an AICMap, got {type(aic_map).__name__}")
        self.lam = lv
        self.distribution = check_distribution(distribution)
        self.interp = check_mode(interp)
        self.alpha = check_alpha(alpha)
        self.stability_b = check_finite("stability_b", stability_b)
        if self.stability_b < 0.0:
            raise ValueError(f"stability_b must be >= 0 (0 = off), got {stability_b!r}")
        self.update_guard = update_guard
        grid = as_finite_vector("d_grid", d_grid)
        if (np.diff(grid) <= 0).any():
            raise ValueError("d_grid must be strictly increasing")
        self.d_grid = tuple(float(v) for v in grid)
        pulses = as_finite_vector("training_pulses_us", training_pulses_us)
        if (pulses == 0.0).any():
            raise ValueError("training_pulses_us must be nonzero")
        self._training = tuple(float(v) for v in pulses)
        self.map = aic_map
        self.last: dict[str, float] = {}
        self.pulses = 0

    def needs_training(self) -> bool:
        return self.map is None

    def training_pulses(self) -> list[float]:
        """The open-loop pulses [µs] to apply, in order, for a cold start."""
        return list(self._training)

    def train(self, pulses: Sequence[float], displacements: Sequence[float]) -> AICMap:
        """Build the map from training results (``AICMap.from_training`` on ``d_grid``)."""
        self.map = AICMap.from_training(
            pulses,
            displacements,
            self.d_grid,
            self.interp,
            alpha=self.alpha,
            stability_b=self.stability_b,
        )
        return self.map

    def _need_map(self) -> AICMap:
        if self.map is None:
            raise RuntimeError("AIC has no map: train it (training_pulses/train) or load one")
        return self.map

    def next_pulse(self, ctx: LawContext) -> float:
        p = self._need_map().lookup(ctx.e_i_counts)
        self.last = {"e_i": float(ctx.e_i_counts), "p_us": p}
        return p

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        m = self._need_map()
        ei = check_finite("e_i", ctx.e_i_counts)
        pv = check_finite("p_us", p_us)
        ef = check_finite("e_f", e_f)
        if self.lam > 0.0 and ei != 0.0:
            m.update(ei, ef, self.lam, self.distribution, guard=self.update_guard)
        self.pulses += 1
        self.last = {"e_i": ei, "p_us": pv, "e_f": ef}

    def state_dict(self) -> dict[str, Any] | None:
        if self.map is None:
            return None
        return lawstate.make_state("aic", self.STATE_VERSION, map=self.map.to_dict())

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.map = None
            return

        self.map = lawstate.read_state(state, "aic", self.STATE_VERSION, {"map": map_field})["map"]

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint("aic", self.STATE_VERSION, d_grid=self.d_grid)

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "lam": self.lam,
            "distribution": self.distribution,
            "interp": self.interp,
            "alpha": self.alpha,
            "stability_b": self.stability_b,
            "update_guard": self.update_guard,
            "d_grid": list(self.d_grid),
            "training_pulses_us": list(self._training),
            "needs_training": self.needs_training(),
            "pulses": self.pulses,
            "last": dict(self.last),
            "map": None if self.map is None else self.map.status(),
        }
