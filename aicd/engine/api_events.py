"""The engine's events as TypedDicts, and the builders of ``done`` (the keys of every
event are described in :mod:`aicd.engine.api`, which re-exports these)."""

from __future__ import annotations

from typing import Any, Literal, NotRequired, TypedDict


class DoneEvent(TypedDict):
    """The end of one reference (a move), or of a training or pulse list."""

    ev: Literal["done"]
    cmd_id: Any
    met: bool
    reason: str
    pulses: int
    reference: NotRequired[int | None]
    tolerance: NotRequired[float]
    y: NotRequired[int]
    settling_s: NotRequired[float | None]
    method: NotRequired[str]
    index: NotRequired[int]
    last: NotRequired[bool]
    training: NotRequired[dict[str, Any]]
    t: NotRequired[float]


class PulseEvent(TypedDict):
    ev: Literal["pulse"]
    cmd_id: Any
    r: int
    y_i: int
    e_i: float
    p_us: float
    delta: int
    e_f: float | None
    y_f: int
    t_f_s: float
    t_s: float
    late: bool
    edge_error_us: float
    start_delay_us: float
    settle_timeout: bool
    clamped: bool
    training: bool
    open_loop: bool
    method: str
    #: a plan's (PlanningLaw) event only: its brake and the measured PulseOutcome
    brake: NotRequired[dict[str, Any]]
    outcome: NotRequired[dict[str, float]]


class LawStateEvent(TypedDict):
    ev: Literal["law_state"]
    method: str
    fingerprint: str
    state: dict[str, Any] | None


def move_done(
    cmd_id: Any, *, met: bool, reason: str, reference: int | None, tolerance: float | None,
    y: int, pulses: int, settling_s: float | None, method: str, index: int, last: bool,
) -> DoneEvent:  # fmt: skip
    """A reference's ``done`` (``tolerance`` None: an aborted one, which has none)."""
    ev: DoneEvent = {
        "ev": "done", "cmd_id": cmd_id, "met": bool(met), "reference": reference,
        "tolerance": 0.0 if tolerance is None else tolerance, "y": y, "pulses": pulses,
        "settling_s": settling_s, "reason": reason, "method": method, "index": index,
        "last": last,
    }  # fmt: skip
    if tolerance is None:
        del ev["tolerance"]
    return ev


def training_done(
    cmd_id: Any, *, met: bool, reason: str, pulses: int, training: dict[str, Any]
) -> DoneEvent:
    """A training's or a pulse list's ``done``."""
    return {
        "ev": "done", "cmd_id": cmd_id, "met": bool(met), "reason": reason, "pulses": pulses,
        "training": training,
    }  # fmt: skip
