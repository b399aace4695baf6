"""``aicd safe-stop --config PATH``: zero the actuator now, with or without the daemon.

What systemd's ``ExecStopPost=`` runs after the daemon (or its engine) died: it reads
the config's ``driver`` section only (the rest of the file is not validated: a zeroing
tool must not refuse because of an unrelated key), builds that driver and calls its
``safe_stop()`` -- which zeroes the output in any driver state, even UNCONFIGURED --
reads the output back where the driver can, then ``close()`` (:mod:`aicd.safestop`, the
same path the supervisor takes when the engine dies). It imports the YAML reader, the
driver registry and that one driver: no engine, no control laws, no daemon.

Exit status: 0 the output was zeroed; 1 the driver reported a failure while zeroing;
2 the config could not be loaded or the driver could not be built.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="the daemon's YAML config")


def run(args: argparse.Namespace) -> int:
    from aicd.configfile import ConfigError, load_yaml_file, validate
    from drivers.registry import DriverLoadError, load

    try:
        data, smap = load_yaml_file(args.config)
        section = data.get("driver") if isinstance(data, dict) else None
        if not isinstance(section, dict) or not isinstance(section.get("name"), str):
            raise ConfigError([f"{smap.where(('driver',))}: driver.name: missing"])
        name = section["name"]
        cls = load(name)
        params = validate(
            cls.params_model, dict(section.get("params") or {}), smap, prefix=("driver", "params")
        )
    except (ConfigError, DriverLoadError, OSError) as exc:
        print(f"aicd safe-stop: {args.config}: {exc}", file=sys.stderr)
        return 2
    from aicd.safestop import safe_stop_driver

    report = safe_stop_driver(name, params)
    if not report.built:
        print(f"aicd safe-stop: {name}: {report.message}", file=sys.stderr)
        return 2
    if not report.zeroed:
        print(f"aicd safe-stop: {name}: {report.message}", file=sys.stderr)
        return 1
    print(f"aicd safe-stop: {name}: {report.message}")
    return 0
