"""``aicd probe --config PATH``: open the configured hardware read-only and say what answers.

configure() the driver (outputs stay at zero: nothing is activated), print the driver's
``probe()`` lines (which channels are measured; card self-checks, channels, ports; for
CANopen the drive's identity 0x1018, CiA 402 state and supported modes 0x6502; the base
class's default lists ``status()``); take one reading; close. Exit 0 when the hardware
answered, 1 otherwise.

``--index-check SECONDS`` (ISA bring-up: the LS7166 index hazard, docs/hardware.md): for that
long, read the axis every ``--period-ms`` while someone turns the load by hand through at
least two revolutions (``--counts-per-rev``, 16000 on the ECP 220 load encoder). Per
channel (load, motor)::

    step_k   = counts_k - counts_(k-1)
    snap     = any |step_k| > --snap-counts (default 500: 31 rev/s at 1 ms), or the driver's
               own jump fault
    travel   = sum of |step_k| over the non-snap steps
    verdict  = FAIL (snap) | INCONCLUSIVE (travel < 2 x counts_per_rev) | ok

Two revolutions, because an index that resets the counter snaps by a whole revolution at
its second pulse whatever the starting point. Exit 1 unless ok.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

from aicd.config import DEFAULT_CONFIG, load_config
from aicd.configfile import ConfigError
from drivers.base import Driver, DriverError, DriverFault, Reading
from drivers.registry import DriverLoadError, load


class _MonotonicClock:
    def now_ns(self) -> int:
        return time.monotonic_ns()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config file")
    parser.add_argument(
        "--index-check",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="watch the counts this long while the load is turned by hand (0 = off)",
    )
    parser.add_argument("--counts-per-rev", type=int, default=16000, help="load encoder")
    parser.add_argument("--snap-counts", type=int, default=500, help="largest believable step")
    parser.add_argument("--period-ms", type=float, default=1.0, help="reading period")


def index_check(
    read: Callable[[], Reading],
    wait: Callable[[float], None],
    seconds: float,
    period_s: float,
    counts_per_rev: int,
    snap_counts: int,
) -> tuple[bool, list[str]]:
    """(ok, report lines) of an index check; see the module docstring."""
    if seconds <= 0 or period_s <= 0 or counts_per_rev < 1 or snap_counts < 1:
        raise ValueError(
            f"index check: seconds {seconds}, period {period_s} s, counts/rev {counts_per_rev},"
            f" snap {snap_counts} (expected all > 0)"
        )
    last = read()
    travel = [0, 0]
    largest = [0, 0]
    snaps: list[str] = []
    for k in range(1, max(1, round(seconds / period_s)) + 1):
        wait(period_s)
        try:
            now = read()
        except DriverFault as exc:
            snaps.append(f"sample {k}: {exc}")
            break
        for ch, (a, b) in enumerate(
            ((last.load_counts, now.load_counts), (last.motor_counts, now.motor_counts))
        ):
            step = b - a
            largest[ch] = max(largest[ch], abs(step))
            if abs(step) > snap_counts:
                snaps.append(f"sample {k}: {('load', 'motor')[ch]} count stepped {a} -> {b}")
            else:
                travel[ch] += abs(step)
        last = now
    lines = [
        f"index check: load travelled {travel[0]} counts ({travel[0] / counts_per_rev:.2f} rev),"
        f" motor {travel[1]}; largest one-sample step: load {largest[0]}, motor {largest[1]}"
    ]
    if snaps:
        lines += [f"index check FAILED: the count snapped ({s})" for s in snaps[:5]]
        lines.append(
            "  an encoder index reaches LS7166 pin 3 or 4 and ICR makes it load or reset the "
            "counter: see docs/hardware.md (try icr: 0x68, then check again)"
        )
        return False, lines
    if travel[0] < 2 * counts_per_rev:
        lines.append(
            f"index check INCONCLUSIVE: turn the load through at least 2 revolutions "
            f"({2 * counts_per_rev} counts) while it runs"
        )
        return False, lines
    lines.append("index check: ok (no snap through the index)")
    return True, lines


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
        lines = drv.probe()
        for line in lines:
            print(f"  {line}")
        r = drv.read()
        print(
            f"  reading: load {r.load_counts} counts, motor {r.motor_counts} counts, "
            f"current {r.current_a:.3f} A"
        )
        if args.index_check:
            print(f"  index check: turn the load by hand now, for {args.index_check} s", flush=True)
            ok, report = index_check(
                drv.read,
                time.sleep,
                args.index_check,
                args.period_ms / 1000,
                args.counts_per_rev,
                args.snap_counts,
            )
            for line in report:
                print(f"  {line}")
            if not ok:
                return 1
    except (DriverError, ValueError, OSError) as exc:
        print(f"aicd probe: {name}: FAILED: {exc}", file=sys.stderr)
        return 1
    finally:
        if drv is not None:
            drv.close()
    print(f"aicd probe: {name}: ok")
    return 0
