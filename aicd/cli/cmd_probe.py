"""``aicd probe --config PATH``: open the configured hardware read-only and say what answers.

configure() the driver (outputs stay at zero: nothing is activated), print the driver's
``probe()`` lines (card self-checks, channels, ports; for CANopen the drive's identity
0x1018, CiA 402 state and supported modes 0x6502) or, for a driver without one, its
``status()``; take one reading; close. Exit 0 when the hardware answered, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time

from aicd.config import DEFAULT_CONFIG, load_config
from aicd.configfile import ConfigError
from drivers.base import Driver, DriverError
from drivers.registry import DriverLoadError, load


class _MonotonicClock:
    def now_ns(self) -> int:
        return time.monotonic_ns()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config file")


def run(args: argparse.Namespace) -> int:
    try:
        loaded = load_config(args.config)
        name = loaded.config.driver.name
        cls = load(name)
    except (ConfigError, DriverLoadError) as exc:
        print(str(exc), file=sys.stderr)
        print(f"aicd probe: {args.config}: invalid config", file=sys.stderr)
        return 1
    print(f"aicd probe: {loaded.source}: driver {name} ({cls.__module__}.{cls.__qualname__})")
    drv: Driver | None = None
    try:
        drv = cls(loaded.driver_params, _MonotonicClock())
        drv.configure()
        probe = getattr(drv, "probe", None)
        lines = probe() if callable(probe) else [f"{k}: {v}" for k, v in drv.status().items()]
        for line in lines:
            print(f"  {line}")
        r = drv.read()
        print(
            f"  reading: load {r.load_counts} counts, motor {r.motor_counts} counts, "
            f"current {r.current_a:.3f} A"
        )
    except (DriverError, ValueError, OSError) as exc:
        print(f"aicd probe: {name}: FAILED: {exc}", file=sys.stderr)
        return 1
    finally:
        if drv is not None:
            drv.close()
    print(f"aicd probe: {name}: ok")
    return 0
