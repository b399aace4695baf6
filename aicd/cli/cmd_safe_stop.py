"""``aicd safe-stop --config PATH``: zero the actuator now, with or without the daemon.

What systemd's ``ExecStopPost=`` runs after the daemon (or its engine) died: it loads the
config, builds the configured driver and calls its ``safe_stop()`` -- which zeroes the
output in any driver state, even UNCONFIGURED -- then ``close()``. It imports only the
config loader and that one driver (no engine, no numba kernels of its own, no daemon).

Exit status: 0 the output was zeroed; 1 the driver reported a failure while zeroing;
2 the config could not be loaded or the driver could not be built.
"""

from __future__ import annotations

import argparse
import sys
import time


class _Clock:
    def now_ns(self) -> int:
        return time.monotonic_ns()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="the daemon's YAML config")


def run(args: argparse.Namespace) -> int:
    from aicd.config import load_config
    from aicd.configfile import ConfigError
    from drivers.registry import DriverLoadError, load

    try:
        loaded = load_config(args.config)
        cls = load(loaded.config.driver.name)
    except (ConfigError, DriverLoadError, OSError) as exc:
        print(f"aicd safe-stop: {args.config}: {exc}", file=sys.stderr)
        return 2
    name = loaded.config.driver.name
    # build in two steps so that a constructor that fails half-way still gets safe_stop()
    driver = cls.__new__(cls)
    built = True
    try:
        driver.__init__(loaded.driver_params, _Clock())  # type: ignore[misc]
    except Exception as exc:
        built = False
        print(f"aicd safe-stop: {name}: driver constructor failed: {exc}", file=sys.stderr)
    driver.safe_stop()
    err = getattr(driver, "last_error", None)
    if built:
        driver.close()
    if not built:
        return 2
    if err:
        print(f"aicd safe-stop: {name}: {err}", file=sys.stderr)
        return 1
    print(f"aicd safe-stop: {name}: output zeroed")
    return 0
