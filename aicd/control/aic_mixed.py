"""``aic-mixed``: AIC pulses superimposed on an integral effort held between pulses.

Source 7.2: a mixed law "when steady forces from gravity or a return spring are present".
A steady load pulls the resting load away from the target (it creeps back between
pulses, or rests off target where the load beats the static friction); AIC's map, which
learns a displacement per pulse, cannot hold against it. The engine holds an effort
between this law's pulses (:class:`~aicd.control.protocols.HoldingLaw`; pulses stay full
voltage of their sign). The hold is an integral of the resting errors, kept per position
because a steady load depends on where the load rests (a spring's torque grows with the
distance from its rest, gravity's with the angle). Errors in counts, pulses in signed µs,
efforts signed fractions of full scale, ``B`` = ``hold_bin_counts``::

    h(x) = (1-f)·H[k] + f·H[k+1]         k = floor(x/B), f = x/B - k; a knot never
                                          learned holds 0 (B = 0 = off: one knot, H[0])
    decision at rest:  p = map.lookup(e_i)              AIC's map (aicd.control.aic)
                       hold_effort(ctx) = h(r)          r = ctx.r_counts: the hold for
                                                        where the pulse will leave it
    after the settle:  map.update(e_i, e_f, lam)        the map learns with the hold on
                       c = clamp(e_f, ±error_clamp)     (0 = off: c = e_f) [counts]
                       H[k]   += k_i·(1-f)·c            (k, f of r; k_i: effort/count)
                       H[k+1] += k_i·f·c
                       if hold_limit > 0: each H clamped to ±hold_limit  (0 = off: the
                                          clamp is off, only full scale bounds it: ±1)

A steady load shows as resting errors of one sign near one place; that place's knots
grow until they cancel the part the static friction does not, and AIC's two-signed
scatter averages out. The error clamp (20 counts) keeps a landing error of a long move
(hundreds of counts, AIC's, not the load's) from winding the hold up in one step: a
lesson moves a knot by at most k_i·20 = 0.04. One hold for every position (B = 0) winds up
where the load is strong and then pushes the load off a target where it is weak (measured:
docs/laws.md). The table is kept across references and in the state; the engine drops its
output to 0 on stop, disable, fault, watchdog, a change of method and every exit, and
clamps it to its own ``engine.hold_max``. Two "0 = off" rules, two meanings: this law's
``hold_limit`` is a clamp, and 0 turns the clamp off (as LinuxCNC's pid does); the
engine's ``hold_max`` 0 turns holding off (its safe default: a law's hold is not output).
The law does not see ``hold_max``: at 0 it still integrates its table and asks for its
hold (kept in the state, shown in status), but none is output, so its pulses, rests and
map are AIC's (tests/laws/test_mixed_spring.py); a later ``hold_max`` > 0 applies the
table learned so far.

Cold start: AIC's open-loop training (the hold is 0 while it runs), every knot 0. State:
``{"law": "aic-mixed", "version": 1, "map": AICMap.to_dict(), "holds": [[k, H[k]], ...]
(learned knots, by k), "hold_updates": n}``; fingerprint
``aic-mixed/state-v1/d_grid=.../hold_bin_counts=B``. ``hold_limit`` is not part of the
fingerprint (it may change between runs): a stored knot beyond this run's limit is
clamped to it on load; what is malformed (a non-finite hold, one outside [-1, 1], a knot
twice or not an integer, a knot other than 0 with B = 0) refuses the state. Memory:
AIC's map and one number per learned knot (17 over ±8000 counts at B = 1000); cost:
AIC's plus a few operations.
``status()``: the settings, the knots, the updates, the last lesson and AIC's status.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from aicd.control import lawstate
from aicd.control.aic import AICController, map_field
from aicd.control.aicmap import AICMap
from aicd.control.config import AICConfig
from aicd.control.interpolation import check_finite
from aicd.control.protocols import LawContext
from aicd.control.registry import LawPlugin


class MixedParams(BaseModel):
    """``controller.laws.aic-mixed``: the integral hold and AIC's settings."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    k_i: float = Field(2e-3, ge=0.0, le=1.0, description="hold per count of resting error")
    hold_limit: float = Field(0.6, ge=0.0, le=1.0, description="|hold| clamp; 0 = off (1)")
    error_clamp_counts: float = Field(
        20.0, ge=0.0, description="|e_f| integrated at most [counts]; 0 = off"
    )
    hold_bin_counts: float = Field(
        1000.0, ge=0.0, description="knot spacing of the hold over position; 0 = one hold"
    )
    aic: AICConfig = Field(default_factory=AICConfig)


class AICMixed:
    """AIC plus an integral hold (a HoldingLaw, TrainableLaw and StatefulLaw)."""

    name = "aic-mixed"
    STATE_VERSION = 1

    def __init__(self, params: MixedParams | None = None) -> None:
        self.params = params if params is not None else MixedParams()
        self.aic = AICController(**self.params.aic.law_kwargs())
        self.holds: dict[int, float] = {}
        self.hold_updates = 0
        self.last: dict[str, float] = {}

    @property
    def map(self) -> AICMap | None:
        return self.aic.map

    def _clamp(self, h: float) -> float:
        lim = self.params.hold_limit if self.params.hold_limit > 0.0 else 1.0
        return min(max(h, -lim), lim)

    def knots(self, x_counts: float) -> tuple[int, float]:
        """``(k, f)`` of a position: the knot below and the fraction towards the next."""
        b = self.params.hold_bin_counts
        if b <= 0.0:
            return 0, 0.0
        u = x_counts / b
        k = math.floor(u)
        return k, u - k

    def hold_at(self, x_counts: float) -> float:
        """``h(x)``, the learned hold at position ``x`` [counts] (module doc)."""
        k, f = self.knots(x_counts)
        h = self.holds
        return (1.0 - f) * h.get(k, 0.0) + f * h.get(k + 1, 0.0)

    # ---- HoldingLaw ---------------------------------------------------------------------
    def hold_effort(self, ctx: LawContext) -> float:
        return self.hold_at(ctx.r_counts)

    # ---- TrainableLaw -------------------------------------------------------------------
    def needs_training(self) -> bool:
        return self.aic.needs_training()

    def training_pulses(self) -> list[float]:
        return self.aic.training_pulses()

    def train(self, pulses: Sequence[float], displacements: Sequence[float]) -> AICMap:
        self.holds, self.hold_updates = {}, 0
        return self.aic.train(pulses, displacements)

    # ---- ImpulseLaw ---------------------------------------------------------------------
    def next_pulse(self, ctx: LawContext) -> float:
        return self.aic.next_pulse(ctx)

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        ef = check_finite("e_f", e_f)
        self.aic.observe(ctx, p_us, ef)  # checks e_i and p_us before anything changes
        k, f = self.knots(ctx.r_counts)
        c = self.params.error_clamp_counts
        step = self.params.k_i * (min(max(ef, -c), c) if c > 0.0 else ef)
        for knot, w in ((k, 1.0 - f), (k + 1, f)):
            if w > 0.0:
                self.holds[knot] = self._clamp(self.holds.get(knot, 0.0) + step * w)
        self.hold_updates += 1
        self.last = {"e_f": ef, "r": float(ctx.r_counts), "knot": k, "fraction": f,
                     "hold_now": self.hold_at(ctx.r_counts)}  # fmt: skip

    # ---- StatefulLaw --------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any] | None:
        m = self.aic.map
        if m is None:
            return None
        return lawstate.make_state(
            self.name, self.STATE_VERSION, map=m.to_dict(),
            holds=[[k, self.holds[k]] for k in sorted(self.holds)],
            hold_updates=self.hold_updates,
        )  # fmt: skip

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.aic.load_state(None)
            self.holds, self.hold_updates = {}, 0
            return

        def a_table(name: str, v: Any) -> dict[int, float]:
            if not isinstance(v, list):
                raise ValueError(f"state field {name!r}: expected a list of [knot, effort]")
            out: dict[int, float] = {}
            for i, pair in enumerate(v):
                where = f"{name}[{i}]"
                if not isinstance(pair, list) or len(pair) != 2:
                    raise ValueError(f"state field {where!r}: expected [knot, effort]")
                k = pair[0]
                if isinstance(k, bool) or not isinstance(k, int) or k in out:
                    raise ValueError(f"state field {where!r}: knot {k!r} is not a new integer")
                if self.params.hold_bin_counts <= 0.0 and k != 0:
                    raise ValueError(f"state field {where!r}: one hold (bin 0 = off) has knot 0")
                h = lawstate.finite(where, pair[1])
                if abs(h) > 1.0:
                    raise ValueError(f"state field {where!r}: {h!r} is not an effort in [-1, 1]")
                # hold_limit is not in the fingerprint: a lower one this run clamps the
                # stored knot, as the next lesson would, rather than losing the state
                out[k] = self._clamp(h)
            return out

        rules = {"map": map_field, "holds": a_table, "hold_updates": lawstate.count}
        f = lawstate.read_state(state, self.name, self.STATE_VERSION, rules)
        self.aic.map, self.holds, self.hold_updates = f["map"], f["holds"], f["hold_updates"]

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint(
            self.name, self.STATE_VERSION, d_grid=self.aic.d_grid,
            hold_bin_counts=f"{self.params.hold_bin_counts:g}",
        )  # fmt: skip

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "k_i": self.params.k_i,
            "hold_limit": self.params.hold_limit,
            "hold_bin_counts": self.params.hold_bin_counts,
            "holds": {str(k): self.holds[k] for k in sorted(self.holds)},
            "hold_updates": self.hold_updates,
            "last": dict(self.last),
            "aic": self.aic.status(),
        }


PLUGIN = LawPlugin.from_params(
    "aic-mixed",
    "AIC pulses on an integral effort held between pulses (steady loads)",
    "trainable",
    MixedParams,
    AICMixed,
)
