"""The fixed (non-adaptive) pulse law of the study: ``t_p = sqrt(|e|/b)``.

``p = sgn(e)·sqrt(|e|/b)`` [µs] for error ``e`` [counts], ``b`` [counts/µs²] fixed.
``observe`` learns nothing (it records the last pulse for ``status()``).

State (:class:`~aicd.control.protocols.StatefulLaw`): ``{"law": "fixed", "version": 1,
"b": b, "b_source": "config" | "aic map", "steps": n}``; fingerprint ``fixed/state-v1``.

The source's ``b`` (chapter 5): run the Yang & Tomizuka output-error STR for 1000
iterations and take the mean of ``b_k`` over the last 100. :func:`fixed_b_from_output_str`
does that from data the caller supplies — either recorded ``(u, δ)`` pairs
(``u = p·|p|`` µs², ``δ`` counts), or a callable ``move(p_us) -> δ_counts`` plus the
errors to command — and never builds or runs a plant itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from aicd.control import lawstate
from aicd.control.interpolation import check_finite
from aicd.control.protocols import LawContext
from aicd.control.yang_tomizuka import OutputSTR, pulse_from_u


class FixedLaw:
    """``p = sgn(e)·sqrt(|e|/b)`` (an :class:`~aicd.control.protocols.ImpulseLaw`)."""

    name = "fixed"
    STATE_VERSION = 1
    _STATE_RULES: ClassVar[Mapping[str, lawstate.Rule]] = {
        "b": lawstate.positive,
        "b_source": lawstate.one_of("config", "aic map"),
        "steps": lawstate.count,
    }

    def __init__(self, b: float) -> None:
        v = check_finite("b", b)
        if v <= 0.0:
            raise ValueError(f"b must be > 0 counts/µs², got {b!r}")
        self.b = v
        #: where b came from: "config", or "aic map" (fixed_b_from_map)
        self.b_source = "config"
        self.steps = 0
        self.last: dict[str, float] = {}

    def next_pulse(self, ctx: LawContext) -> float:
        e = check_finite("e_i", ctx.e_i_counts)
        return math.copysign(math.sqrt(abs(e) / self.b), e) if e != 0.0 else 0.0

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        pairs = (("e_i", ctx.e_i_counts), ("p_us", p_us), ("e_f", e_f))
        vals = {k: check_finite(k, v) for k, v in pairs}
        self.steps += 1
        self.last = vals

    def state_dict(self) -> dict[str, Any]:
        return lawstate.make_state(
            "fixed", self.STATE_VERSION, b=self.b, b_source=self.b_source, steps=self.steps
        )

    def load_state(self, state: dict[str, Any] | None) -> None:
        """A state from :meth:`state_dict`; None keeps ``b`` (the law has no cold start)."""
        if state is None:
            return
        v = lawstate.read_state(state, "fixed", self.STATE_VERSION, self._STATE_RULES)
        self.b, self.b_source, self.steps = v["b"], v["b_source"], v["steps"]

    def state_fingerprint(self) -> str:
        return lawstate.fingerprint("fixed", self.STATE_VERSION)

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "b": self.b,
            "b_source": self.b_source,
            "steps": self.steps,
            "last": dict(self.last),
        }


@dataclass(frozen=True)
class FixedInit:
    b: float  # mean of the last n_last estimates [counts/µs²]
    history: list[float]  # b_k after each iteration


def fixed_b_from_output_str(
    source: Sequence[tuple[float, float]] | Callable[[float], float],
    *,
    errors: Iterable[float] | None = None,
    n_iter: int = 1000,
    n_last: int = 100,
    **str_params: Any,
) -> FixedInit:
    """``b`` for :class:`FixedLaw`: mean of the last ``n_last`` of ``n_iter`` STR estimates.

    ``source`` is a sequence of ``(u_us2, delta_counts)`` pairs (the first ``n_iter`` are
    used), or a callable ``move(p_us) -> delta_counts``; with a callable, ``errors``
    gives the desired displacement [counts] of each iteration and the STR's own pulse
    ``p = next_pulse(e)`` is passed to ``move``. ``str_params`` go to :class:`OutputSTR`.
    """
    if isinstance(n_iter, bool) or not isinstance(n_iter, int) or n_iter < 1:
        raise ValueError(f"n_iter must be an int >= 1, got {n_iter!r}")
    if isinstance(n_last, bool) or not isinstance(n_last, int) or not 1 <= n_last <= n_iter:
        raise ValueError(f"n_last must be an int in [1, n_iter={n_iter}], got {n_last!r}")
    law = OutputSTR(**str_params)
    history: list[float] = []
    if callable(source):
        if errors is None:
            raise ValueError("a callable source needs errors= (the displacement to command)")
        for e in errors:
            if len(history) == n_iter:
                break
            p = law.next_pulse(LawContext.at_error(e))
            delta = check_finite("move(p_us) result", source(p))
            law.observe(LawContext.at_error(e), p, e - delta)
            history.append(law.b)
    else:
        if errors is not None:
            raise ValueError("errors= is only for a callable source")
        for i, pair in enumerate(source):
            if len(history) == n_iter:
                break
            if not (isinstance(pair, tuple | list) and len(pair) == 2):
                raise ValueError(f"source[{i}] must be a (u_us2, delta_counts) pair")
            u = check_finite(f"source[{i}] u", pair[0])
            delta = check_finite(f"source[{i}] delta", pair[1])
            law.observe(LawContext.at_error(delta), pulse_from_u(u), 0.0)
            history.append(law.b)
    if len(history) < n_iter:
        raise ValueError(f"need {n_iter} iterations, the source gave {len(history)}")
    tail = history[-n_last:]
    return FixedInit(b=sum(tail) / len(tail), history=history)


#: the step the source's fixed law was initialised near (its b came from 2000-count steps)
FIXED_B_STEP_COUNTS = 2000.0


def fixed_b_from_map(aic_map: Any, step_counts: float = FIXED_B_STEP_COUNTS) -> float:
    """``b`` [counts/µs²] for the fixed law from a learned AIC map, without moving.

    ``b = mean(|d| / p(d)²)`` over ``d = +step_counts`` and ``d = -step_counts``, with
    ``p(d)`` the map's own lookup (``aic_map.lookup``). This is the single-parameter fit
    of the map where the source tuned its fixed law (its b, ≈ 9.8e-7, came from
    2000-count steps), so a daemon with a map needs no 1000-pulse STR run first.
    """
    if aic_map is None:
        raise ValueError(
            "controller.fixed.b is null and there is no AIC map to derive it from: "
            "train a map first (aicctl map train) or set controller.fixed.b"
        )
    d = check_finite("step_counts", step_counts)
    if d <= 0.0:
        raise ValueError(f"step_counts must be > 0, got {step_counts!r}")
    bs = []
    for sign in (1.0, -1.0):
        p = float(aic_map.lookup(sign * d))
        if not math.isfinite(p) or p == 0.0:
            raise ValueError(f"the AIC map gives no usable pulse for {sign * d:g} counts: {p!r}")
        bs.append(d / (p * p))
    return sum(bs) / len(bs)
