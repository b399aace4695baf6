"""``aic-pos``: AIC with the load angle and the previous pulse's direction as map dimensions.

Source 7.2 names position as a second dependent variable: the ECP 220's load friction
varies over the revolution (two harmonics and a texture, docs/plant.md), so one pulse
length cannot fit every angle. The map is a grid of full decade maps
(:class:`~aicd.control.aicmap.AICMap`, all on one ``d_grid``)::

    maps[s][b]   s = 0..S-1 the rest state, b = 0..N-1 the angle bin     (S·N AIC maps)

Per positioning pulse (errors in counts, pulses in signed µs, ``cpr`` = load counts per
revolution, ``N`` = ``n_bins``)::

    angle  a = (y + e_i/2) mod cpr         the middle of the move [counts]
    bin    b = floor(a·N/cpr)              (0..N-1)
    state  s = 1 if directions and last_p·e_i < 0 else 0
                                           last_p = ctx.last_p_us, the previous pulse
                                           applied by anything (0 = none: s = 0):
                                           s = 1 "reversal" (the belt's pre-load and the
                                           bristles are the other way), s = 0 "same way"
    p = maps[s][b].lookup(e_i)             (the map's own interp and stability clamp)

    observe(e_i, p, e_f), if lam > 0 and e_i != 0, for every bin k and state t:
        w = exp(-(dist(k, b)/sigma)²/2)    dist: bins apart around the circle;
                                            sigma = kernel_bins (0 = the bin alone);
                                            only dist <= ceil(2·sigma)
        w = w·direction_share if t != s     (0 = the states learn apart, 1 = together)
        if w > 0: maps[t][k].update(e_i, e_f, lam·w, distribution, guard)
                                           (AICMap.update: eq. 31 and the source's split)

The kernel shares each lesson with the neighbouring angles and the other rest state so
that the grid learns nearly as fast as one 1-D map while each bin is pulled towards its
own plant. ``guard`` is ``limit`` or ``skip`` (never ``raise``: an update of several maps
must not stop half way); inputs are checked before any map changes.

Cold start: the 1-D training (``training_pulses_us``, open loop) and every map = the
trained 1-D map (``AICMap.from_training``).

Memory: ``S·N`` tables of ``len(d_grid)`` pulses and one ``A`` each, one shared d grid:
``8·(S·N·(len(d_grid)+1) + len(d_grid))`` bytes as float64 (default 2·16·14 + 13
floats = 3 688 bytes; half as float32 on a microcontroller); the Python objects are
larger (docs/laws.md gives both and the per-pulse cost).

State: ``{"law": "aic-pos", "version": 1, "maps": [[AICMap.to_dict()]*N]*S}``, None
while untrained; fingerprint ``aic-pos/state-v1/d_grid=.../bins=N/counts_per_rev=cpr/
states=S``. ``status()``: the settings, the last decision (bin, state, weights), updates
per bin and state, and every map's pulses and ``A``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from aicd.control import lawstate
from aicd.control.aic import AICController
from aicd.control.aicmap import AICMap
from aicd.control.config import DEFAULT_D_GRID, DEFAULT_TRAINING_PULSES_US, AICConfig
from aicd.control.interpolation import check_choice, check_finite
from aicd.control.protocols import LawContext
from aicd.control.registry import LawPlugin

GUARDS = ("limit", "skip")
#: the AIC settings every map shares (shown in status)
SETTINGS = ("lam", "distribution", "interp", "alpha", "stability_b", "update_guard", "d_grid",
            "training_pulses_us")  # fmt: skip


class AICPosParams(BaseModel):
    """``controller.laws.aic-pos``: the grid and kernel, and the AIC settings of each map."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    n_bins: int = Field(16, ge=1, le=1024, description="angle bins over one revolution")
    counts_per_rev: int = Field(16000, ge=1, description="load encoder counts per revolution")
    kernel_bins: float = Field(
        2.0, ge=0.0, le=64.0, description="sigma of the Gaussian kernel over angle [bins]; 0 = off"
    )
    directions: bool = Field(True, description="a second map set after a reversal")
    direction_share: float = Field(
        0.8, ge=0.0, le=1.0, description="weight of a lesson in the other rest state"
    )
    aic: AICConfig = Field(default_factory=AICConfig)


def kernel_weights(n_bins: int, sigma_bins: float) -> list[tuple[int, float]]:
    """``(offset, weight)`` pairs of the kernel over angle (offset in bins, circular)."""
    if sigma_bins <= 0.0 or n_bins == 1:
        return [(0, 1.0)]
    radius = min(math.ceil(2.0 * sigma_bins), n_bins // 2)
    offsets = range(-radius, radius + 1)
    if n_bins % 2 == 0 and radius == n_bins // 2:
        offsets = range(-radius + 1, radius + 1)  # the opposite bin once, not twice
    return [(k, math.exp(-0.5 * (k / sigma_bins) ** 2)) for k in offsets]


class AICPos:
    """Position- and direction-aware AIC (a TrainableLaw and a StatefulLaw; module doc)."""

    name = "aic-pos"
    STATE_VERSION = 1

    def __init__(
        self,
        *,
        n_bins: int = 16,
        counts_per_rev: int = 16000,
        kernel_bins: float = 2.0,
        directions: bool = True,
        direction_share: float = 0.8,
        lam: float = 0.1,
        distribution: str = "enhanced",
        interp: str = "loglog",
        alpha: float = 1.0,
        stability_b: float = 0.0,
        update_guard: str = "limit",
        d_grid: Sequence[float] = DEFAULT_D_GRID,
        training_pulses_us: Sequence[float] = DEFAULT_TRAINING_PULSES_US,
    ) -> None:
        for key, v in (("n_bins", n_bins), ("counts_per_rev", counts_per_rev)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key} must be an integer >= 1, got {v!r}")
        if check_finite("kernel_bins", kernel_bins) < 0.0:
            raise ValueError(f"kernel_bins must be >= 0 (0 = off), got {kernel_bins!r}")
        share = check_finite("direction_share", direction_share)
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"direction_share must be in [0, 1], got {direction_share!r}")
        check_choice("update_guard", update_guard, GUARDS)
        # one AIC law checks the settings every map shares and trains the 1-D map
        self._aic = AICController(
            lam=lam,
            distribution=distribution,
            interp=interp,
            alpha=alpha,
            stability_b=stability_b,
            update_guard=update_guard,
            d_grid=d_grid,
            training_pulses_us=training_pulses_us,
        )
        self.lam = self._aic.lam
        self.distribution = self._aic.distribution
        self.update_guard = update_guard
        self.d_grid = self._aic.d_grid
        self.n_bins = n_bins
        self.counts_per_rev = counts_per_rev
        self.kernel_bins = float(kernel_bins)
        self.directions = bool(directions)
        self.n_states = 2 if self.directions else 1
        self.direction_share = share
        self._kernel = kernel_weights(n_bins, self.kernel_bins)
        self.maps: list[list[AICMap]] | None = None
        self.updates = [[0] * n_bins for _ in range(self.n_states)]
        self.pulses = 0
        self.last: dict[str, Any] = {}

    @classmethod
    def from_params(cls, params: AICPosParams) -> AICPos:
        return cls(
            n_bins=params.n_bins,
            counts_per_rev=params.counts_per_rev,
            kernel_bins=params.kernel_bins,
            directions=params.directions,
            direction_share=params.direction_share,
            **params.aic.law_kwargs(),
        )

    # ---- where a pulse belongs -------------------------------------------------------
    def cell(self, ctx: LawContext) -> tuple[int, int]:
        """``(state, bin)`` of a decision (module doc)."""
        e = check_finite("e_i", ctx.e_i_counts)
        angle = (ctx.y_counts + 0.5 * e) % self.counts_per_rev
        b = min(int(angle * self.n_bins // self.counts_per_rev), self.n_bins - 1)
        s = 1 if self.directions and ctx.last_p_us * e < 0.0 else 0
        return s, b

    # ---- TrainableLaw ------------------------------------------------------------------
    def needs_training(self) -> bool:
        return self.maps is None

    def training_pulses(self) -> list[float]:
        return self._aic.training_pulses()

    def train(self, pulses: Sequence[float], displacements: Sequence[float]) -> AICMap:
        """Every map = the 1-D map trained on ``(pulses, displacements)``; returns it."""
        one = self._aic.train(pulses, displacements)
        self._aic.map = None
        self.maps = [[one.copy() for _ in range(self.n_bins)] for _ in range(self.n_states)]
        self.updates = [[0] * self.n_bins for _ in range(self.n_states)]
        return one

    def _need_maps(self) -> list[list[AICMap]]:
        if self.maps is None:
            raise RuntimeError("aic-pos has no maps: train it (training_pulses/train) or load them")
        return self.maps

    # ---- ImpulseLaw ---------------------------------------------------------------------
    def next_pulse(self, ctx: LawContext) -> float:
        maps = self._need_maps()
        s, b = self.cell(ctx)
        p = maps[s][b].lookup(ctx.e_i_counts)
        self.last = {"e_i": float(ctx.e_i_counts), "p_us": p, "state": s, "bin": b}
        return p

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        maps = self._need_maps()
        ei = check_finite("e_i", ctx.e_i_counts)
        pv = check_finite("p_us", p_us)
        ef = check_finite("e_f", e_f)
        s, b = self.cell(ctx)
        touched = 0
        if self.lam > 0.0 and ei != 0.0:
            for t in range(self.n_states):
                share = 1.0 if t == s else self.direction_share
                if share <= 0.0:
                    continue
                for offset, w in self._kernel:
                    k = (b + offset) % self.n_bins
                    maps[t][k].update(ei, ef, self.lam * w * share, self.distribution,
                                      guard=self.update_guard)  # fmt: skip
                    touched += 1
            self.updates[s][b] += 1
        self.pulses += 1
        self.last = {
            "e_i": ei,
            "p_us": pv,
            "e_f": ef,
            "state": s,
            "bin": b,
            "maps_updated": touched,
        }

    # ---- StatefulLaw -------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any] | None:
        if self.maps is None:
            return None
        maps = [[m.to_dict() for m in row] for row in self.maps]
        return lawstate.make_state(self.name, self.STATE_VERSION, maps=maps)

    def _read_maps(self, name: str, v: Any) -> list[list[AICMap]]:
        shape = f"{self.n_states} lists of {self.n_bins} maps"
        if not isinstance(v, list) or len(v) != self.n_states:
            raise ValueError(f"state field {name!r}: expected {shape}")
        out: list[list[AICMap]] = []
        for s, row in enumerate(v):
            if not isinstance(row, list) or len(row) != self.n_bins:
                raise ValueError(f"state field '{name}[{s}]': expected {self.n_bins} maps")
            maps = []
            for b, data in enumerate(row):
                where = f"{name}[{s}][{b}]"
                try:
                    m = AICMap.from_dict(data)
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"state field {where!r}: {exc}") from None
                if tuple(float(x) for x in m.d) != self.d_grid:
                    raise ValueError(f"state field {where!r}: its d grid is not {self.d_grid}")
                maps.append(m)
            out.append(maps)
        return out

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.maps = None
            return
        fields = lawstate.read_state(
            state, self.name, self.STATE_VERSION, {"maps": self._read_maps}
        )
        self.maps = fields["maps"]

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint(
            self.name,
            self.STATE_VERSION,
            d_grid=self.d_grid,
            bins=str(self.n_bins),
            counts_per_rev=str(self.counts_per_rev),
            states=str(self.n_states),
        )

    def status(self) -> dict[str, Any]:
        maps = self.maps
        return {
            "name": self.name,
            "n_bins": self.n_bins,
            "counts_per_rev": self.counts_per_rev,
            "kernel_bins": self.kernel_bins,
            "kernel": [list(kw) for kw in self._kernel],
            "directions": self.directions,
            "direction_share": self.direction_share,
            **{k: v for k, v in self._aic.status().items() if k in SETTINGS},
            "needs_training": self.needs_training(),
            "pulses": self.pulses,
            "updates": [list(row) for row in self.updates],
            "last": dict(self.last),
            "p_us": None if maps is None else [[m.p.tolist() for m in row] for row in maps],
            "a": None if maps is None else [[m.a for m in row] for row in maps],
        }


PLUGIN = LawPlugin.from_params(
    "aic-pos",
    "AIC with the load angle and the previous pulse's direction as map dimensions",
    "trainable",
    AICPosParams,
    AICPos.from_params,
)
