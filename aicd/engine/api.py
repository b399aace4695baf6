"""The contract between the supervisor (daemon) and the engine (real-time core).

The supervisor never touches the driver. It talks to the engine only through an
:class:`EngineLink`: commands go in (a ring in shared memory), events come out (another
ring), samples stream out (a third ring), and the current map and a status block are
readable at any time. In real time the engine is its own process; in virtual time
(tests, the study) the same engine runs in-process against the simulated plant.

Commands are plain JSON dicts on the ring. :func:`parse_command` is the one validator
(the supervisor checks with it before it posts, the engine again when it pops): it
returns the typed command (:data:`EngineCommand`, TypedDicts: still plain dicts) or
raises :class:`CommandError` naming the key, the value and what was expected. Keys not
listed are ignored. What depends on the engine's state (soft limits, a known method,
fault, busy) the engine checks and answers with an ``error`` event; nothing changes.

=============  ================================================================
``cmd``        other keys
=============  ================================================================
move           id, reference (counts, int), tolerance (counts, >= 0), method (str|None),
               max_pulse_us (a cap below engine.max_pulse_us; 0/absent = none)
run            id, references (list of int counts), tolerance, method, max_pulse_us
jog            id, counts (nonzero int: the target is y + counts at the job's start),
               tolerance, method, max_pulse_us
pulses         id, pulses_us (list of signed µs), edge_phase (bool, default true: place
               ends by the phase map; false: start at once)  -- open loop, one settle each
stop           id                      -- zero output now, abort the queue
method.set     id, method              -- refused while a move runs
law.train      id, method              -- a TrainableLaw's open-loop cold start
law.set_state  id, method, state (the law's state_dict | None), fingerprint (str: must
               be the law's state_fingerprint()) -- a StatefulLaw only; not while a move runs
map.set        id, map (AICMap dict | None)   -- AIC's alias of law.set_state
map.train      id, method (default aic)       -- AIC's alias of law.train
reset          id                      -- leave FAULT: re-activate the driver, idle
               (ack has was_fault: false when there was none)
disable        id                      -- zero, abort, driver INACTIVE; motion refused
enable         id                      -- driver ACTIVE again (not in FAULT), idle
position.set   id, position | offset (counts, int) -- idle only: reported position =
               driver count + offset (ack: offset_counts, position_counts)
shutdown       id                      -- zero output, deactivate, exit
=============  ================================================================

Events are dicts with ``ev`` one of (every event also has ``t``: engine time in s; the
TypedDicts below name every key):

* ``pulse``: cmd_id, r, y_i, e_i, p_us, delta, e_f, t_f_s, late (the source's per-pulse
  record ``[r, y_i, e_i, p, δ, e_f, t_f]`` plus whether the pulse end came late), and
  y_f, t_s, edge_error_us, start_delay_us (real time: samples the start waited so that
  the end misses the host's interference, see ``edge_phase.py``), settle_timeout,
  clamped, training, open_loop, method.
  A pulse that came late or did not settle is reported but not learned from.
* ``done``: cmd_id, met (bool), reference, tolerance, y, pulses, settling_s, reason
  (met, n_max, pid_cap, stopped, fault, shutdown, trained, applied, controller error:
  ...), method, index (position in a ``run``), last (the last reference of the command).
  One ``done`` per reference; a training or pulse list has met, reason, pulses and
  ``training`` (pulses, d) instead (:func:`move_done`, :func:`abort_done`,
  :func:`training_done` build them).
* ``fault``: reason (encoder_jump, watchdog, soft_limit, runaway, max_pulse, driver,
  exception, start), detail, y -- the engine has zeroed the output and deactivated
* ``error``: cmd_id, message -- a command was refused; nothing changed
* ``ack``: cmd_id, cmd -- stop, method.set, map.set, law.set_state, reset, enable,
  disable, position.set, shutdown took effect

A motion command is refused (``error``) before it is queued when its law cannot be built
(e.g. ``fixed`` with no ``controller.fixed.b`` and no AIC map to derive it from), when the
actuator is disabled, in a fault, or (training, pulses) outside the soft limits.
* ``map``: map (AICMap dict) -- after an update (throttled by the engine); AIC's alias
  of ``law_state``
* ``handover``: cmd_id, method, r, y -- a HybridLaw's sample phase ended at this sample
  (its HandOver rule, in the kernel): output zero, a settle, then pulses
* ``law_state``: method, fingerprint, state -- a StatefulLaw's state after an update
  (throttled with ``map``)
* ``state``: state -- engine state changes (idle, moving, training, pulsing, fault,
  stopped (with reason))

Implementations (:mod:`aicd.engine.link`): ``ProcessEngineLink(loaded_config)`` -- the
real-time engine process (what the daemon uses); ``LocalEngineLink(config)`` -- the same
engine in-process in virtual time, with ``run(seconds=None, until_idle=True)`` and
``move(reference, tolerance, method) -> done event`` for tests and the study.
"""

from __future__ import annotations

import math
from typing import Any, Literal, Protocol, TypedDict

import numpy as np

# the events' TypedDicts and builders live beside, re-exported here as part of the contract
from aicd.engine.api_events import (
    DoneEvent,
    LawStateEvent,
    PulseEvent,
    move_done,
    training_done,
)

__all__ = [
    "CLEAN_EXITS", "COMMANDS", "SAMPLE_COLUMNS", "Command", "CommandError", "DoneEvent",
    "EngineCommand", "EngineLink", "Event", "LawStateEvent", "PulseEvent", "move_done",
    "parse_command", "training_done",
]  # fmt: skip

#: a command on the wire (JSON object); :func:`parse_command` types it
Command = dict[str, Any]
#: engine process exit codes after which the engine had zeroed the output itself:
#: 0 (shutdown, signal), 3 (driver fault: zero_and_close ran)
CLEAN_EXITS = (0, 3)
Event = dict[str, Any]

#: columns of the sample stream (10 kS/s): time_s, load_counts, motor_counts,
#: current_a, command_effort, engine_state_code
SAMPLE_COLUMNS = ("t_s", "load_counts", "motor_counts", "current_a", "effort", "state")


# ---- commands ---------------------------------------------------------------------------
class MotionCommand(TypedDict):
    """move / run / jog: the reference(s) as absolute counts (jog: one offset)."""

    cmd: Literal["move", "run", "jog"]
    id: Any
    references: list[int]  # move: [reference]; jog: [counts]
    tolerance: float
    method: str | None
    max_pulse_us: float


class PulsesCommand(TypedDict):
    cmd: Literal["pulses"]
    id: Any
    pulses_us: list[float]
    edge_phase: bool


class TrainCommand(TypedDict):
    cmd: Literal["map.train", "law.train"]
    id: Any
    method: str | None  # law.train: never None
    max_pulse_us: float


class MethodCommand(TypedDict):
    cmd: Literal["method.set"]
    id: Any
    method: str


class MapSetCommand(TypedDict):
    cmd: Literal["map.set"]
    id: Any
    map: dict[str, Any] | None


class LawStateCommand(TypedDict):
    cmd: Literal["law.set_state"]
    id: Any
    method: str
    state: dict[str, Any] | None
    fingerprint: str


class PositionCommand(TypedDict):
    cmd: Literal["position.set"]
    id: Any
    position: int | None
    offset: int | None


class PlainCommand(TypedDict):
    cmd: Literal["stop", "shutdown", "reset", "enable", "disable"]
    id: Any


EngineCommand = (
    MotionCommand
    | PulsesCommand
    | TrainCommand
    | MethodCommand
    | MapSetCommand
    | LawStateCommand
    | PositionCommand
    | PlainCommand
)
COMMANDS = (
    "move", "run", "jog", "pulses", "stop", "method.set", "map.set", "map.train",
    "law.set_state", "law.train", "reset", "enable", "disable", "position.set", "shutdown",
)  # fmt: skip


class CommandError(ValueError):
    """A command that does not fit: ``key`` and ``value`` are what was wrong."""

    def __init__(self, key: str, value: Any, expected: str, message: str | None = None) -> None:
        self.key, self.value, self.expected = key, value, expected
        super().__init__(message or f"{key} must be {expected}, got {value!r}")


def _number(cmd: dict[str, Any], key: str, default: float, expected: str) -> float:
    v = cmd.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
        raise CommandError(key, v, expected)
    return float(v)


def _integer(cmd: dict[str, Any], key: str, expected: str) -> int | None:
    v = cmd.get(key)
    if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
        raise CommandError(key, v, expected)
    return v


def _method(cmd: dict[str, Any], required: bool) -> str | None:
    v = cmd.get("method")
    if v is None and not required:
        return None
    if not isinstance(v, str) or not v:
        raise CommandError("method", v, "a law's name (a non-empty string)")
    return v


def _reference(key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise CommandError(key, v, "a finite integer of counts")
    if int(v) != v:
        raise CommandError(key, v, "a whole number of counts")
    return int(v)


def _motion(cmd: dict[str, Any], name: Literal["move", "run", "jog"]) -> MotionCommand:
    method = _method(cmd, required=False)
    cap = _number(cmd, "max_pulse_us", 0.0, "a number of µs >= 0")
    tol = _number(cmd, "tolerance", 0, "a number of counts >= 0")
    if not math.isfinite(tol):
        raise CommandError("tolerance", cmd.get("tolerance"), "finite")
    if name == "jog":
        counts = cmd.get("counts")
        if isinstance(counts, bool) or not isinstance(counts, int) or counts == 0:
            raise CommandError("counts", counts, "a nonzero integer")
        refs = [counts]
    else:
        raw = [cmd.get("reference")] if name == "move" else cmd.get("references")
        if not isinstance(raw, list) or not raw:
            raise CommandError("references", raw, "a non-empty list of counts")
        refs = [_reference("reference", v) for v in raw]
    return {
        "cmd": name, "id": cmd.get("id"), "references": refs, "tolerance": tol,
        "method": method, "max_pulse_us": cap,
    }  # fmt: skip


def parse_command(obj: object) -> EngineCommand:
    """The typed command for a JSON object, or :class:`CommandError` (see the table)."""
    if not isinstance(obj, dict):
        raise CommandError("command", obj, "a JSON object")
    name = obj.get("cmd")
    cid = obj.get("id")
    if name in ("move", "run", "jog"):
        return _motion(obj, name)
    if name == "pulses":
        ps = obj.get("pulses_us")
        if (
            not isinstance(ps, list)
            or not ps
            or not all(
                isinstance(p, int | float) and not isinstance(p, bool) and math.isfinite(p)
                for p in ps
            )
        ):
            raise CommandError("pulses_us", ps, "a non-empty list of finite numbers of µs")
        place = obj.get("edge_phase", True)
        if not isinstance(place, bool):
            raise CommandError("edge_phase", place, "true or false")
        return {
            "cmd": "pulses",
            "id": cid,
            "pulses_us": [float(p) for p in ps],
            "edge_phase": place,
        }
    if name in ("map.train", "law.train"):
        method = _method(obj, required=name == "law.train")
        cap = _number(obj, "max_pulse_us", 0.0, "a number of µs >= 0")
        return {"cmd": name, "id": cid, "method": method, "max_pulse_us": cap}
    if name == "method.set":
        method = _method(obj, required=True)
        assert method is not None
        return {"cmd": "method.set", "id": cid, "method": method}
    if name == "map.set":
        data = obj.get("map")
        if data is not None and not isinstance(data, dict):
            raise CommandError("map", data, "an AICMap dict or null")
        return {"cmd": "map.set", "id": cid, "map": data}
    if name == "law.set_state":
        method = _method(obj, required=True)
        assert method is not None
        state, fp = obj.get("state"), obj.get("fingerprint")
        if state is not None and not isinstance(state, dict):
            raise CommandError("state", state, "an object (the law's state_dict) or null")
        if not isinstance(fp, str):
            raise CommandError("fingerprint", fp, "the law's state fingerprint (a string)")
        return {"cmd": name, "id": cid, "method": method, "state": state, "fingerprint": fp}
    if name == "position.set":
        pos = _integer(obj, "position", "an integer of counts")
        off = _integer(obj, "offset", "an integer of counts")
        if (pos is None) == (off is None):
            raise CommandError(
                "position", pos, "exactly one of position or offset",
                f"position.set takes exactly one of position or offset (counts), got "
                f"position={pos!r}, offset={off!r}",
            )  # fmt: skip
        return {"cmd": "position.set", "id": cid, "position": pos, "offset": off}
    if name in ("stop", "shutdown", "reset", "enable", "disable"):
        return {"cmd": name, "id": cid}
    raise CommandError(
        "cmd", name, "a command", f"unknown command {name!r}; expected {', '.join(COMMANDS)}"
    )


class EngineLink(Protocol):
    def start(self, timeout_s: float = 10.0) -> None:
        """Start the engine; return once the driver is ACTIVE and a first good cycle ran.

        Raises RuntimeError with the engine's reason if it failed to come up.
        """
        ...

    def post(self, command: Command) -> None:
        """Queue a command. Never blocks; raises OverflowError if the command ring is full."""
        ...

    def poll_events(self, max_events: int = 1000) -> list[Event]:
        """Events produced since the last call (non-blocking)."""
        ...

    def read_samples(self, max_samples: int = 100_000) -> np.ndarray:
        """Samples since the last call, shape (n, len(SAMPLE_COLUMNS)), float64."""
        ...

    def heartbeat(self) -> None:
        """The supervisor is alive (the engine faults and zeroes if this stops)."""
        ...

    def engine_heartbeat(self) -> int:
        """The engine's own cycle counter; advancing means the loop is running."""
        ...

    def current_map(self) -> dict[str, Any] | None:
        """The AIC map the engine is using now (a dict), or None if not AIC."""
        ...

    def status(self) -> dict[str, Any]:
        """Engine status: state, method, position, overruns, late fraction, sched, drops..."""
        ...

    def exit_status(self) -> int | None:
        """None while the engine runs (always, in-process); once its process has ended,
        its exit code (negative: killed by that signal). Only 0 and 3 mean the engine
        zeroed the output itself (CLEAN_EXITS)."""
        ...

    def stop(self, timeout_s: float = 5.0) -> None:
        """Zero the output, deactivate and end the engine. Idempotent."""
        ...
