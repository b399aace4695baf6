"""``hybrid``: a PID approach at the sample rate, then AIC pulses for the final positioning.

A :class:`~aicd.control.protocols.HybridLaw` on the engine's hand-over (source 7.2: "a
hybrid of PID and AIC"). Per reference ``r`` (errors ``e = r - y`` in counts)::

    sample phase (kernel, every sample T = 1/sample_rate s):
        u = pid_step(e, T)                     aicd.control.pid (K, Ti, Td, clamps)
        still = still + 1 if y == y_prev else 0
        hand over at the first sample where
            t - t_ref >= max_s                                  (time cap [s];
                                                                 0 = engine pid_max_s)
            or (band_counts > 0 and |e| <= band_counts          (band [counts]; 0 = off)
                and (stall_samples == 0 or still >= stall_samples))
                                                                (stall [samples]; 0 = off)
        at the hand-over: output 0, settle (like any pulse)
    impulse phase (one decision per rest, figure 17 of the source):
        p = map.lookup(e)  [µs]; apply; settle; map.update(e_i, e_f)   (aicd.control.aic)

Why this rule: the PID covers a long step in one smooth acceleration (at tol 10 ZN PID
settles most moves faster than AIC), but near the target the load sticks, the integrator
winds up through the break-away and the PID hunts (issue 14: its mean loses to AIC's
through that tail). The band says "close enough that a pulse or two finishes it"; the
stall says "and the PID has stopped making progress" (a load that has not moved for
``stall_samples`` samples is stuck in static friction: the PID's next move is a wound-up
integrator breaking it away, the start of a hunt); the time cap bounds whatever else
(the PID never reaching the band). At tolerance >= band the stall alone ends a reference
the PID has met. ``aicbench hybrid-sweep`` measures the band (docs/laws.md).

The AIC part is cold-started like AIC: the engine's lawbook finds the impulse phase a
:class:`~aicd.control.protocols.TrainableLaw` and ``law.train`` (``law.train`` /
``map.train method=hybrid``) trains it with its training pulses.

State (:class:`~aicd.control.protocols.StatefulLaw`): the AIC part's map,
``{"law": "hybrid", "version": 1, "map": AICMap.to_dict()}`` or None while untrained;
fingerprint ``hybrid/state-v1/d_grid=...``. The PID's integrator is per reference and not
persisted. ``status()``: the rule, the PID's status (every kernel state) and AIC's.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from aicd.control import lawstate
from aicd.control.aic import AICController
from aicd.control.config import AICConfig, PIDConfig
from aicd.control.pid import PID
from aicd.control.protocols import HandOver
from aicd.control.registry import LawPlugin

#: chosen by ``aicbench hybrid-sweep`` (docs/laws.md)
DEFAULT_BAND_COUNTS = 10.0
DEFAULT_STALL_SAMPLES = 20
DEFAULT_MAX_S = 1.0


class HybridParams(BaseModel):
    """``controller.laws.hybrid``: the hand-over rule and the two parts' parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    band_counts: float = Field(
        DEFAULT_BAND_COUNTS, ge=0.0, description="hand over once |e| <= this [counts]; 0 = off"
    )
    stall_samples: int = Field(
        DEFAULT_STALL_SAMPLES,
        ge=0,
        description="... and the load still for this many samples; 0 = off (band alone)",
    )
    max_s: float = Field(
        DEFAULT_MAX_S, ge=0.0, description="the PID phase's time cap [s]; 0 = engine pid_max_s"
    )
    pid: PIDConfig = Field(default_factory=PIDConfig)
    aic: AICConfig = Field(default_factory=AICConfig)


class Hybrid:
    """PID, then AIC (a HybridLaw and a StatefulLaw; see the module doc)."""

    name = "hybrid"
    STATE_VERSION = 1

    def __init__(self, pid: PID, aic: AICController, rule: HandOver) -> None:
        if not isinstance(pid, PID):
            raise TypeError(f"pid must be a PID, got {type(pid).__name__}")
        if not isinstance(aic, AICController):
            raise TypeError(f"aic must be an AICController, got {type(aic).__name__}")
        if rule.band_counts < 0 or rule.stall_samples < 0 or rule.max_s < 0:
            raise ValueError(f"hand-over values must be >= 0 (0 = off), got {rule}")
        self.pid = pid
        self.aic = aic
        self.rule = rule

    @classmethod
    def from_params(cls, params: HybridParams) -> Hybrid:
        rule = HandOver(params.band_counts, params.stall_samples, params.max_s)
        return cls(PID(**params.pid.model_dump()), AICController(**params.aic.law_kwargs()), rule)

    def sample_phase(self) -> PID:
        return self.pid

    def impulse_phase(self) -> AICController:
        return self.aic

    def hand_over(self) -> HandOver:
        return self.rule

    def state_dict(self) -> dict[str, Any] | None:
        m = self.aic.map
        return None if m is None else lawstate.make_state("hybrid", 1, map=m.to_dict())

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.aic.load_state(None)
            return
        fields = lawstate.read_state(state, "hybrid", self.STATE_VERSION, {"map": lambda _n, v: v})
        # AIC checks the map and names the field; nothing changes if it does not fit
        self.aic.load_state(lawstate.make_state("aic", AICController.STATE_VERSION, **fields))

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint("hybrid", self.STATE_VERSION, d_grid=self.aic.d_grid)

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "band_counts": self.rule.band_counts,
            "stall_samples": self.rule.stall_samples,
            "max_s": self.rule.max_s,
            "pid": self.pid.status(),
            "aic": self.aic.status(),
        }


PLUGIN = LawPlugin.from_params(
    "hybrid",
    "PID approach at the sample rate, then AIC pulses (hand-over: band, stall, time cap)",
    "hybrid",
    HybridParams,
    Hybrid.from_params,
)
