"""``aic-brake``: an AIC move pulse, then a reverse braking pulse timed to stop the load
without reversal (source 7.2: "a braking pulse"). A PlanningLaw and a TrainableLaw.

What it measures to place the brake: the engine's :class:`PulseOutcome` of each event,
its ``reversal_counts`` (how far the load came back from its furthest point: a brake that
reversed the load was too strong) and ``e_f_counts`` (the map's lesson, as AIC's).

Per positioning event (errors in counts, pulses in signed µs)::

    c = (sgn(e_i), k)   k = clamp(floor(log10|e_i|), 0, DECADES-1)      the table cell
    if |e_i| >= brake_from_counts (0 = every event) and beta[c] > 0:
        m     = brake_map.lookup(e_i)                the move of a braked event
        brake = -sgn(m)·beta[c]·|m|                  beta: brake length / move length
        gap   = gamma[c]·|m|                         gamma: gap after the move / move
    else: m = map.lookup(e_i), brake = 0, gap = 0    (a plain AIC pulse)

    learn, from the outcome of an event with a brake:
        brake_map.update(e_i, e_f, lam)              it learns the move with the brake on
        if reversal_counts > reversal_tol_counts:    too strong
            if beta[c] > beta_min: beta[c] = max(beta_min, beta[c]·(1 - k_down))
            else:                  gamma[c] = min(gamma_max, gamma[c]·(1 + k_gap) + 0.01)
                                   (reached only when beta_min > 0: see below)
        else:                                        no reversal: brake a little harder
            if beta[c] < beta_max: beta[c] = min(beta_max, beta[c]·(1 + k_up))
            else:                  gamma[c] = gamma[c]·(1 - k_gap)
    an event without a brake: map.update(e_i, e_f, lam) only (beta, gamma unchanged)

Two AIC maps (aicd.control.aic), because a brake takes back part of its move: with one
map shared by braked and unbraked events, the grid point between them (d = 100) learned
the braked moves' longer pulses and the unbraked moves just below it overshot (a limit
cycle of ±70-85 counts at tol 5, 240 of 1000 references unmet in the study).

So (beta, gamma) move along one axis of braking strength: a longer brake first, and
only once it is at its clamp an earlier one (or, at beta_min > 0, a later one). With
beta_min = 0 (the default) the later gap is unreachable: an event with a brake has
beta[c] > 0 = beta_min, and beta·(1 - k_down) (k_down < 1) never reaches 0 (in floats it
stops at the smallest one, 5e-324), so a cell that keeps reversing brakes ever shorter
while its gap only ever shrinks (at beta_max); a cell whose beta is 0 (beta0 = 0) plans
no brake and its tables never change. In log terms
beta is a random walk that goes up by ln(1+k_up) without a reversal and down by
-ln(1-k_down) with one; it settles where reversals happen in a fraction of about
k_up/(k_up + k_down) of the events (defaults 0.05 and 0.3: 1 in 7), i.e. at the edge of
reversal, where the coast is shortest. Clamps: beta in [beta_min, beta_max] (beta_min
may be 0: see above), gamma in [0, gamma_max].

Cold start: both maps from AIC's open-loop training; beta = beta0, gamma = gamma0 in every
cell. State: ``{"law": "aic-brake", "version": 2, "map": ..., "brake_map": ..., "beta":
[[...]*DECADES]*2, "gamma": [...], "events": [...], "reversals": [...]}`` (row 0 for
e_i < 0, row 1 for e_i > 0); fingerprint ``aic-brake/state-v2/d_grid=.../decades=6``.
The clamps (beta_min, beta_max, gamma_max) are not part of the fingerprint (they may
change between runs): a stored beta or gamma outside this run's clamps is clamped into
them on load; what is malformed (a non-finite value, beta outside [0, 1], a negative
gamma, a count that is not an integer >= 0, a wrong shape) refuses the state.
Memory: two AIC maps plus 4·2·DECADES numbers (48 floats). ``status()``: the settings,
the tables, the counters, the last plan and outcome.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from aicd.control import lawstate
from aicd.control.aic import AICController, map_field
from aicd.control.aicmap import AICMap
from aicd.control.config import AICConfig
from aicd.control.interpolation import check_finite
from aicd.control.protocols import LawContext, PulseOutcome, PulsePlan
from aicd.control.registry import LawPlugin

DECADES = 6  # |e| in [1, 10), [10, 100), ... [1e5, inf) counts


class BrakeParams(BaseModel):
    """``controller.laws.aic-brake``: the brake tables' start, steps and clamps."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    brake_from_counts: float = Field(
        100.0, ge=0.0, description="no brake below this |e_i| [counts]; 0 = every event"
    )
    beta0: float = Field(0.1, ge=0.0, le=1.0, description="initial brake / move length")
    gamma0: float = Field(0.2, ge=0.0, description="initial gap / move length")
    beta_min: float = Field(0.0, ge=0.0, le=1.0, description="brake / move floor")
    beta_max: float = Field(0.5, ge=0.0, le=1.0, description="brake / move ceiling")
    gamma_max: float = Field(2.0, ge=0.0, description="gap / move ceiling")
    k_up: float = Field(0.05, ge=0.0, lt=1.0, description="beta step up without a reversal")
    k_down: float = Field(0.3, ge=0.0, lt=1.0, description="beta step down after a reversal")
    k_gap: float = Field(0.1, ge=0.0, lt=1.0, description="gamma step once beta is clamped")
    reversal_tol_counts: float = Field(
        2.0, ge=0.0, description="a reversal up to this [counts] does not count; 0 = any"
    )
    aic: AICConfig = Field(default_factory=AICConfig)

    @model_validator(mode="after")
    def _ordered(self) -> BrakeParams:
        if not self.beta_min <= self.beta0 <= self.beta_max:
            raise ValueError("beta0 must be within [beta_min, beta_max]")
        if self.gamma0 > self.gamma_max:
            raise ValueError("gamma0 must be <= gamma_max")
        return self


def cell(e_i: float) -> tuple[int, int]:
    """``(row, decade)`` of an error: row 0 for e_i < 0, 1 for e_i > 0 (module doc)."""
    a = abs(e_i)
    k = 0 if a < 10.0 else min(math.floor(math.log10(a)), DECADES - 1)
    return (1 if e_i > 0 else 0), k


class AICBrake:
    """A move pulse from AIC's map and a learned braking pulse (module doc)."""

    name = "aic-brake"
    STATE_VERSION = 2

    def __init__(self, params: BrakeParams | None = None) -> None:
        self.params = params if params is not None else BrakeParams()
        self.aic = AICController(**self.params.aic.law_kwargs())
        # the moves of braked events have their own map: a brake takes back part of the
        # move, so one shared map drifts long where braked and unbraked events meet
        self.braked = AICController(**self.params.aic.law_kwargs())
        self._reset_tables()
        self.last_plan: dict[str, float] = {}
        self.last_outcome: dict[str, float] = {}

    def _reset_tables(self) -> None:
        p = self.params
        self.beta = [[p.beta0] * DECADES for _ in range(2)]
        self.gamma = [[p.gamma0] * DECADES for _ in range(2)]
        self.events = [[0] * DECADES for _ in range(2)]
        self.reversals = [[0] * DECADES for _ in range(2)]

    @property
    def map(self) -> AICMap | None:
        return self.aic.map

    # ---- TrainableLaw -----------------------------------------------------------------
    def needs_training(self) -> bool:
        return self.aic.needs_training()

    def training_pulses(self) -> list[float]:
        return self.aic.training_pulses()

    def train(self, pulses: Sequence[float], displacements: Sequence[float]) -> AICMap:
        self._reset_tables()
        one = self.aic.train(pulses, displacements)
        self.braked.map = one.copy()
        return one

    # ---- ImpulseLaw and PlanningLaw ----------------------------------------------------
    def next_pulse(self, ctx: LawContext) -> float:
        return self.aic.next_pulse(ctx)

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        self.aic.observe(ctx, p_us, e_f)

    def next_plan(self, ctx: LawContext) -> PulsePlan:
        e = float(ctx.e_i_counts)
        row, k = cell(e)
        beta = self.beta[row][k]
        if e == 0.0 or beta <= 0.0 or abs(e) < self.params.brake_from_counts:
            plan = PulsePlan(self.aic.next_pulse(ctx))
        else:
            m = self.braked.next_pulse(ctx)
            plan = PulsePlan(m, -math.copysign(beta * abs(m), m), self.gamma[row][k] * abs(m))
        self.last_plan = {"e_i": e, "move_us": plan.move_us, "brake_us": plan.brake_us,
                          "brake_gap_us": plan.brake_gap_us, "row": row, "decade": k}  # fmt: skip
        return plan

    def observe_plan(self, ctx: LawContext, plan: PulsePlan, outcome: PulseOutcome) -> None:
        ef = check_finite("e_f_counts", outcome.e_f_counts)
        for key in ("peak_counts", "reversal_counts"):
            if check_finite(key, getattr(outcome, key)) < 0.0:
                raise ValueError(f"{key} must be >= 0, got {getattr(outcome, key)!r}")
        move = check_finite("move_us", outcome.move_us)
        brake = check_finite("brake_us", outcome.brake_us)
        # the map of the event's kind learns (AIC's checks of e_i: before anything changes)
        (self.braked if brake != 0.0 else self.aic).observe(ctx, move, ef)
        self.last_outcome = {"e_f": ef, "peak_counts": outcome.peak_counts,
                             "reversal_counts": outcome.reversal_counts, "move_us": move,
                             "brake_us": brake, "rest_s": outcome.rest_s}  # fmt: skip
        if brake == 0.0:
            return
        row, k = cell(float(ctx.e_i_counts))
        p = self.params
        b, g = self.beta[row][k], self.gamma[row][k]
        reversed_ = outcome.reversal_counts > p.reversal_tol_counts
        if reversed_:
            if b > p.beta_min:
                b = max(p.beta_min, b * (1.0 - p.k_down))
            else:
                g = min(p.gamma_max, g * (1.0 + p.k_gap) + 0.01)
        elif b < p.beta_max:
            b = min(p.beta_max, b * (1.0 + p.k_up))
        else:
            g = g * (1.0 - p.k_gap)
        self.beta[row][k], self.gamma[row][k] = b, g
        self.events[row][k] += 1
        self.reversals[row][k] += int(reversed_)

    def _brake_map(self) -> AICMap:
        m = self.braked.map
        assert m is not None  # trained and loaded with the unbraked map
        return m

    # ---- StatefulLaw ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any] | None:
        m = self.aic.map
        if m is None:
            return None
        return lawstate.make_state(
            self.name, self.STATE_VERSION, map=m.to_dict(), brake_map=self._brake_map().to_dict(),
            beta=[list(r) for r in self.beta], gamma=[list(r) for r in self.gamma],
            events=[list(r) for r in self.events], reversals=[list(r) for r in self.reversals],
        )  # fmt: skip

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.aic.load_state(None)
            self.braked.load_state(None)
            self._reset_tables()
            return
        p = self.params

        def table(
            rule: lawstate.Rule,
            valid: tuple[float, float] = (-math.inf, math.inf),
            clamp: tuple[float, float] = (-math.inf, math.inf),
        ) -> Any:
            """2 rows of DECADES values by ``rule``, each within ``valid`` (else the state
            is malformed), then clamped into ``clamp`` (this run's params' bounds)."""
            lo, hi = valid

            def check(name: str, v: Any) -> list[list[Any]]:
                if not isinstance(v, list) or len(v) != 2:
                    raise ValueError(f"state field {name!r}: expected 2 rows of {DECADES}")
                out = []
                for i, row in enumerate(v):
                    if not isinstance(row, list) or len(row) != DECADES:
                        raise ValueError(f"state field '{name}[{i}]': expected {DECADES} values")
                    vals = [rule(f"{name}[{i}][{j}]", x) for j, x in enumerate(row)]
                    for j, x in enumerate(vals):
                        if not lo <= x <= hi:
                            raise ValueError(
                                f"state field '{name}[{i}][{j}]': {x!r} outside [{lo}, {hi}]"
                            )
                    out.append([min(max(x, clamp[0]), clamp[1]) for x in vals])
                return out

            return check

        rules = {
            "map": map_field,
            "brake_map": map_field,
            # the clamps are params, not in the fingerprint: a state of a run with other
            # clamps is brought into this run's, not refused
            "beta": table(lawstate.finite, (0.0, 1.0), (p.beta_min, p.beta_max)),
            "gamma": table(lawstate.finite, (0.0, math.inf), (0.0, p.gamma_max)),
            "events": table(lawstate.count),
            "reversals": table(lawstate.count),
        }
        f = lawstate.read_state(state, self.name, self.STATE_VERSION, rules)
        self.aic.map, self.braked.map = f["map"], f["brake_map"]
        self.beta, self.gamma = f["beta"], f["gamma"]
        self.events, self.reversals = f["events"], f["reversals"]

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint(
            self.name, self.STATE_VERSION, d_grid=self.aic.d_grid, decades=str(DECADES)
        )

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            **self.params.model_dump(exclude={"aic"}),
            "beta": [list(r) for r in self.beta],
            "gamma": [list(r) for r in self.gamma],
            "events": [list(r) for r in self.events],
            "reversals": [list(r) for r in self.reversals],
            "last_plan": dict(self.last_plan),
            "last_outcome": dict(self.last_outcome),
            "aic": self.aic.status(),
            "braked": self.braked.status(),
        }


PLUGIN = LawPlugin.from_params(
    "aic-brake",
    "AIC move pulse, then a reverse braking pulse learned to stop without reversal",
    "trainable",
    BrakeParams,
    AICBrake,
)
