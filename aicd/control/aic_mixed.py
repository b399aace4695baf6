"""``aic-mixed``: AIC pulses superimposed on an integral effort held between pulses.

Source 7.2: a mixed law "when steady forces from gravity or a return spring are present".
A steady load pulls the resting load away from the target (it creeps back between
pulses, or rests off target where the load beats the static friction); AIC's map, which
learns a displacement per pulse, cannot hold against it. The engine holds an effort
between this law's pulses (:class:`~aicd.control.protocols.HoldingLaw`; pulses stay full
voltage of their sign). Per positioning event (errors in counts, pulses in signed µs,
efforts signed fractions of full scale)::

    decision at rest:  p = map.lookup(e_i)            AIC's map (aicd.control.aic)
                       hold_effort(ctx) = h            the engine applies h between pulses
    after the settle:  map.update(e_i, e_f, lam)      the map learns with the hold on
                       h = h + k_i·e_f                 [k_i: effort per count]
                       if hold_limit > 0: h = clamp(h, ±hold_limit)     (0 = off: ±1)

The hold is the integral of the resting errors: a steady load shows as errors of one
sign at rest, and the hold grows until it cancels the part the static friction does not;
AIC's scatter (errors of both signs) averages out when k_i is small. The hold is kept
across references (a steady load stays) and in the state; the engine drops its output to
0 on stop, disable, fault, watchdog, a change of method and every exit, and clamps it to
its own ``engine.hold_max`` (0 there = holding off: then this law is plain AIC).

Cold start: AIC's open-loop training (the hold is 0 while it runs); ``h = 0``. State:
``{"law": "aic-mixed", "version": 1, "map": AICMap.to_dict(), "hold_effort": h,
"hold_updates": n}``; fingerprint ``aic-mixed/state-v1/d_grid=...``. Memory: AIC's map
and two numbers; cost: AIC's plus one multiply-add. ``status()``: the settings, the hold,
its updates, the last lesson and AIC's status.
"""

from __future__ import annotations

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
    k_i: float = Field(5e-4, ge=0.0, le=1.0, description="hold per count of resting error")
    hold_limit: float = Field(0.6, ge=0.0, le=1.0, description="|hold| clamp; 0 = off (1)")
    aic: AICConfig = Field(default_factory=AICConfig)


class AICMixed:
    """AIC plus an integral hold (a HoldingLaw, TrainableLaw and StatefulLaw)."""

    name = "aic-mixed"
    STATE_VERSION = 1

    def __init__(self, params: MixedParams | None = None) -> None:
        self.params = params if params is not None else MixedParams()
        self.aic = AICController(**self.params.aic.model_dump())
        self.hold = 0.0
        self.hold_updates = 0
        self.last: dict[str, float] = {}

    @property
    def map(self) -> AICMap | None:
        return self.aic.map

    def _clamp(self, h: float) -> float:
        lim = self.params.hold_limit if self.params.hold_limit > 0.0 else 1.0
        return min(max(h, -lim), lim)

    # ---- HoldingLaw ---------------------------------------------------------------------
    def hold_effort(self, ctx: LawContext) -> float:
        return self.hold

    # ---- TrainableLaw -------------------------------------------------------------------
    def needs_training(self) -> bool:
        return self.aic.needs_training()

    def training_pulses(self) -> list[float]:
        return self.aic.training_pulses()

    def train(self, pulses: Sequence[float], displacements: Sequence[float]) -> AICMap:
        self.hold, self.hold_updates = 0.0, 0
        return self.aic.train(pulses, displacements)

    # ---- ImpulseLaw ---------------------------------------------------------------------
    def next_pulse(self, ctx: LawContext) -> float:
        return self.aic.next_pulse(ctx)

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        ef = check_finite("e_f", e_f)
        self.aic.observe(ctx, p_us, ef)  # checks e_i and p_us before anything changes
        before = self.hold
        self.hold = self._clamp(self.hold + self.params.k_i * ef)
        self.hold_updates += 1
        self.last = {"e_f": ef, "hold_before": before, "hold": self.hold}

    # ---- StatefulLaw --------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any] | None:
        m = self.aic.map
        if m is None:
            return None
        return lawstate.make_state(
            self.name, self.STATE_VERSION, map=m.to_dict(), hold_effort=self.hold,
            hold_updates=self.hold_updates,
        )  # fmt: skip

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.aic.load_state(None)
            self.hold, self.hold_updates = 0.0, 0
            return

        def a_hold(name: str, v: Any) -> float:
            h = lawstate.finite(name, v)
            if self._clamp(h) != h:
                raise ValueError(f"state field {name!r}: {h!r} is beyond the hold limit")
            return h

        rules = {"map": map_field, "hold_effort": a_hold, "hold_updates": lawstate.count}
        f = lawstate.read_state(state, self.name, self.STATE_VERSION, rules)
        self.aic.map, self.hold, self.hold_updates = f["map"], f["hold_effort"], f["hold_updates"]

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint(self.name, self.STATE_VERSION, d_grid=self.aic.d_grid)

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "k_i": self.params.k_i,
            "hold_limit": self.params.hold_limit,
            "hold_effort": self.hold,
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
