"""Every engine command the supervisor posts is built here (aicd.engine.api's table).

The handlers, the law-state channel and the life cycle call these builders and never
spell a command dict themselves. Each builder's command goes through the engine's own
validator, :func:`aicd.engine.api.parse_command`, before it leaves this module: the
supervisor and the engine share one definition of a valid command, and a command the
engine would refuse for its shape raises :class:`~aicd.engine.api.CommandError` here,
naming the key. The id is added by aicd.daemon.ops.OpTable.post (or, for the stops
posted without an op, by the caller).

Units: references, tolerances, counts and positions in load encoder counts; pulses in
µs. ``method`` is a registry law name (aicd.control.registry), None = the engine's.
"""

from __future__ import annotations

from typing import Any

from aicd.engine.api import Command, parse_command


def _checked(command: Command) -> Command:
    """``command`` itself, once the engine's validator has taken it."""
    parse_command(command)
    return command


def motion(
    kind: str,
    refs: list[int],
    tolerance_counts: int,
    method: str | None,
    jog_max_pulse_us: float = 0.0,
) -> Command:
    """``move`` (refs[0] absolute), ``run`` (refs absolute) or ``jog`` (refs[0]
    relative, each pulse at most ``jog_max_pulse_us``)."""
    command: Command = {"cmd": kind, "tolerance": tolerance_counts, "method": method}
    if kind == "move":
        command["reference"] = refs[0]
    elif kind == "jog":
        command["counts"] = refs[0]
        command["max_pulse_us"] = jog_max_pulse_us
    elif kind == "run":
        command["references"] = refs
    else:
        raise ValueError(f"motion kind {kind!r}: expected move, run or jog")
    return _checked(command)


def stop(cmd_id: int) -> Command:
    return _checked({"cmd": "stop", "id": cmd_id})


def simple(name: str) -> Command:
    """A command with no parameters: ``reset``, ``enable``, ``disable``."""
    if name not in ("reset", "enable", "disable"):
        raise ValueError(f"command {name!r}: expected reset, enable or disable")
    return _checked({"cmd": name})


def position_set(position_counts: int) -> Command:
    return _checked({"cmd": "position.set", "position": position_counts})


def position_offset(offset_counts: int) -> Command:
    return _checked({"cmd": "position.set", "offset": offset_counts})


def method_set(method: str) -> Command:
    return _checked({"cmd": "method.set", "method": method})


def map_set(aic_map: dict[str, Any] | None) -> Command:
    return _checked({"cmd": "map.set", "map": aic_map})


def map_train() -> Command:
    return _checked({"cmd": "map.train"})


def law_set_state(method: str, fingerprint: str, state: dict[str, Any] | None) -> Command:
    return _checked(
        {"cmd": "law.set_state", "method": method, "fingerprint": fingerprint, "state": state}
    )


def law_train(method: str) -> Command:
    return _checked({"cmd": "law.train", "method": method})
