"""Checks of a validated config against this host and the systemd unit, shared by
``aicd check`` and ``aicd run`` (so that what ``check`` passes, ``run`` starts).

Errors (``check`` exits 1, ``run`` refuses to start, exit 2):

* ``driver.params.preset`` of the ``sim`` driver names no preset (the message lists the
  shipped ones) or a preset file that does not validate;
* ``engine.realtime.cpu`` is not a CPU this process may run on
  (``os.sched_getaffinity(0)``);
* ``engine.realtime.sched_fifo_priority`` or ``daemon.heartbeat_priority`` above the
  unit's ``LimitRTPRIO``. The unit: ``--unit PATH`` (check only), else the first of
  :data:`UNIT_SEARCH` that exists, with its ``.d/*.conf`` drop-ins (the last
  ``LimitRTPRIO=`` wins, as in systemd); no unit found = not checked (said so).

Warnings (reported, not fatal): each trip that is off, ``engine.watchdog_ms``,
``engine.runaway_counts``, ``engine.max_jump_counts`` at 0.

Messages read ``FILE:LINE: key.path: what is wrong (expected ...)`` like config errors.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

from aicd.config import LoadedConfig
from aicd.configfile import ConfigError, KeyPath, SourceMap, dotted, load_yaml_file

#: where the unit is looked for when no --unit is given (installed first, then the source)
UNIT_SEARCH: Final = (
    Path("/etc/systemd/system/aicd.service"),
    Path("/usr/local/lib/systemd/system/aicd.service"),
    Path("/usr/lib/systemd/system/aicd.service"),
    Path("/lib/systemd/system/aicd.service"),
    Path(__file__).resolve().parents[2] / "systemd" / "aicd.service",
)

TRIPS: Final = {
    "watchdog_ms": "the supervisor-heartbeat trip is off: a dead or stuck supervisor "
    "leaves the output as it is",
    "runaway_counts": "the runaway trip is off: motion with no command is not stopped",
    "max_jump_counts": "the encoder-jump trip is off: an impossible position change is not a fault",
}


At = Callable[[KeyPath, str], str]


@dataclass
class Findings:
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def unit_limit_rtprio(unit: Path) -> int | None:
    """``LimitRTPRIO`` of a unit file and its drop-ins (last one wins); None = not set."""
    files = [unit, *sorted(unit.parent.glob(f"{unit.name}.d/*.conf"))]
    value: int | None = None
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except OSError:
            continue
        for line in text.splitlines():
            key, sep, raw = line.strip().partition("=")
            if sep and key.strip() == "LimitRTPRIO":
                raw = raw.strip().split(":")[-1]  # soft:hard -> the hard limit
                value = None if raw in ("", "infinity") else int(raw)
    return value


def find_unit(explicit: str | Path | None = None) -> Path | None:
    if explicit is not None:
        return Path(explicit)
    return next((p for p in UNIT_SEARCH if p.is_file()), None)


def _source_map(loaded: LoadedConfig) -> SourceMap:
    try:
        return load_yaml_file(loaded.source)[1]
    except ConfigError:
        return SourceMap(loaded.source)


def preflight(loaded: LoadedConfig, unit: str | Path | None = None) -> Findings:
    """Every check of the module docstring; nothing is changed."""
    out = Findings()
    smap = _source_map(loaded)
    cfg = loaded.config

    def at(keypath: KeyPath, message: str) -> str:
        return f"{smap.where(keypath)}: {dotted(keypath)}: {message}"

    if cfg.driver.name == "sim":
        _check_preset(loaded, out, at)
    rt = cfg.engine.realtime
    if rt.cpu is not None:
        cpus = sorted(os.sched_getaffinity(0))
        if rt.cpu not in cpus:
            out.errors.append(
                at(
                    ("engine", "realtime", "cpu"),
                    f"CPU {rt.cpu} is not available on this host (expected one of {cpus}, "
                    f"{os.cpu_count()} CPUs; or null for no pinning)",
                )
            )
    unit_path = find_unit(unit)
    if unit_path is None:
        out.notes.append("no systemd unit found: priorities not checked against LimitRTPRIO")
    elif not unit_path.is_file():
        out.errors.append(f"{unit_path}: unit file not found (--unit)")
    else:
        limit = unit_limit_rtprio(unit_path)
        out.notes.append(f"priorities checked against {unit_path} (LimitRTPRIO={limit})")
        priorities = (
            (("engine", "realtime", "sched_fifo_priority"), rt.sched_fifo_priority),
            (("daemon", "heartbeat_priority"), cfg.daemon.heartbeat_priority),
        )
        for keypath, prio in priorities:
            if limit is not None and prio > limit:
                out.errors.append(
                    at(
                        keypath,
                        f"priority {prio} is above LimitRTPRIO={limit} of {unit_path} "
                        f"(expected at most {limit}, or raise LimitRTPRIO)",
                    )
                )
    for key, why in TRIPS.items():
        if getattr(cfg.engine, key) == 0:
            out.warnings.append(at(("engine", key), f"0 = off: {why}"))
    return out


def _check_preset(loaded: LoadedConfig, out: Findings, at: At) -> None:
    from drivers.sim.presets import load_preset

    preset = str(getattr(loaded.driver_params, "preset", ""))
    keypath: KeyPath = ("driver", "params", "preset")
    try:
        load_preset(preset)
    except FileNotFoundError as exc:
        out.errors.append(at(keypath, str(exc)))
    except ConfigError as exc:
        out.errors.append(at(keypath, f"preset {preset!r} is invalid: {'; '.join(exc.problems)}"))


def print_findings(prog: str, out: Findings) -> None:
    """Errors, then warnings, then notes, one a line on stderr."""
    for msg in out.errors:
        print(msg, file=sys.stderr)
    for msg in out.warnings:
        print(f"warning: {msg}", file=sys.stderr)
    for msg in out.notes:
        print(f"{prog}: {msg}", file=sys.stderr)
