"""What every part of the engine shares: its fields, declared once, and the operations
one part calls on another (each defined in the part named beside it).

The engine is one class, :class:`aicd.engine.engine.Engine`, assembled from parts by
job: life cycle and publication (engine.py), the loops (loops.py), the figure-17 jobs
(motion.py) and the command handlers (commands.py).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from enum import Enum
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from aicd.config import AicdConfig
    from aicd.engine.channels import Channels
    from aicd.engine.clock import MonotonicClock, VirtualClock
    from aicd.engine.config import EngineConfig
    from aicd.engine.edge_phase import EdgePhaseMap
    from aicd.engine.jobs import Job
    from aicd.engine.lawbook import LawBook
    from drivers.base import CompiledPlant, Driver

FArray = npt.NDArray[np.float64]
IArray = npt.NDArray[np.int64]


class EventSink(Protocol):
    def push(self, ev: dict[str, Any]) -> bool: ...


class CommandSource(Protocol):
    def pending(self) -> bool: ...

    def pop_all(self) -> list[dict[str, Any]]: ...


class Pacing(Enum):
    """When the engine does its per-event Python work.

    ``AT_ONCE`` (virtual time): events are pushed and the next pulse decided in the
    sample that settled. ``SPARE_TIME`` (real time): events wait and are pushed one per
    sample with time to spare, and the next pulse is decided in the sample after the
    settle, so that observe and next_pulse never run in one sample; the pulse still
    starts at the settle sample + pulse_lead_samples, as in virtual time.
    """

    AT_ONCE = "at_once"
    SPARE_TIME = "spare_time"


class EngineState:
    """The engine's fields (set in ``Engine.__init__``) and its shared operations."""

    config: AicdConfig
    ecfg: EngineConfig
    driver: Driver
    clock: MonotonicClock | VirtualClock
    ch: Channels
    si: IArray
    sf: FArray
    ring: FArray
    laws: LawBook
    method: str
    n_max: int
    period_ns: int
    virtual: bool
    fast: bool
    started: bool
    exit_reason: str
    edge_phase: EdgePhaseMap | None
    parent_pid: int
    pacing: Pacing
    _cmds: CommandSource
    _events: EventSink
    _queue: deque[Job]
    _job: Job | None
    #: SPARE_TIME: a settled pulse's next decision waits for the next sample; the
    #: settle sample [engine ns] it is timed from (None: no decision waits)
    _pending_decision_ns: int | None
    #: the sample [engine ns] the decision being made is timed from (None: this sample)
    _timed_from_ns: int | None
    _stop_loop: bool
    _signal: int | None
    _deferred: deque[dict[str, Any]]
    _guard_ns: int
    _start_offset_ns: int
    _pid_s: FArray
    _pid_p: FArray
    _rbuf: FArray
    _vrun: Callable[..., int] | None
    _plant: tuple[Any, Any, Any, Any] | None
    _compiled: CompiledPlant | None
    _map_dirty: bool
    _disabled: bool
    _last_pulse_arm_ns: int
    _last_p_us: float
    #: the method whose law holds an effort now (None: no hold)
    _hold_method: str | None

    # ---- engine.py ----------------------------------------------------------------------
    def _emit(self, ev: dict[str, Any]) -> None:
        raise NotImplementedError

    def _publish_map(self, force: bool = False) -> None:
        raise NotImplementedError

    def flush_map(self) -> None:
        raise NotImplementedError

    def _publish_info(self) -> None:
        raise NotImplementedError

    def _publish_law_state(self, method: str) -> None:
        raise NotImplementedError

    def _use_law(self, method: str) -> None:
        raise NotImplementedError

    def zero_and_close(self) -> None:
        raise NotImplementedError

    def mode_name(self) -> str:
        raise NotImplementedError

    def idle(self) -> bool:
        raise NotImplementedError

    # ---- commands.py --------------------------------------------------------------------
    def _poll_commands(self) -> None:
        raise NotImplementedError

    # ---- motion.py, references.py, openloop.py --------------------------------------------
    def _on_event(self, ev: int) -> None:
        raise NotImplementedError

    def run_pending_decision(self) -> None:
        raise NotImplementedError

    def _start_next_job(self) -> None:
        raise NotImplementedError

    def _abort(self, reason: str) -> None:
        raise NotImplementedError

    def _zero_now(self) -> None:
        raise NotImplementedError

    def _drop_hold(self) -> None:
        raise NotImplementedError

    def _finish(self, met: bool, reason: str) -> None:
        raise NotImplementedError

    def _check_ref(self, v: int) -> int | str:
        raise NotImplementedError

    def _outside_limits(self) -> str | None:
        raise NotImplementedError
