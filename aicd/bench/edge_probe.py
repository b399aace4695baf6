"""The best pulse-edge timing this machine allows right now: the engine's clock, no engine.

``aicbench loop`` runs this after the engine and cyclictest, for the same time, on the
same CPU, with the same real-time set-up (:func:`aicd.engine.rt.setup_realtime` with the
engine's ``realtime`` config) and the same load. It keeps the engine's 100 µs sample
schedule with the engine's :class:`~aicd.engine.clock.MonotonicClock` (sleep, then spin
the last ``spin_us``), and every ``edge_every`` samples it times one edge the way the
engine times a pulse end: it spins from the previous sample through the period (no
sleep, no wake-up latency) to an offset drawn uniformly from 5-95 µs after the sample,
and records ``edge error = first clock reading at or after the edge - edge time``.
Nothing else runs in the loop: no driver, no plant, no kernel, no channels.

So its edge-error tail is what the host takes from a process that only watches the
clock: when the guest's vCPU is not running at an edge's time, every edge timer on this
machine is late, the engine's and this one's alike. Printed (one JSON line)::

    {"edges", "p50", "p99", "max", "late_5us_fraction", "sched"}

(µs; p50/p99 are upper edges of 100 ns bins, like the engine's edge histogram.)

Run alone: ``python -m aicd.bench.edge_probe --seconds 20 [--realtime] [--config FILE]``.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from aicd.config import DEFAULT_CONFIG, load_config
from aicd.engine.clock import MonotonicClock
from aicd.engine.config import RealtimeConfig
from aicd.engine.rt import gc_quiet, setup_realtime

BIN_NS = 100
OFFSET_MIN_NS = 5_000
OFFSET_MAX_NS = 95_000


def probe(
    seconds: float, period_ns: int, clock: MonotonicClock, edge_every: int, seed: int = 1
) -> np.ndarray:
    """Run the sample schedule for ``seconds``; return the edge errors [ns] (int64)."""
    n_edges_max = int(seconds * 1e9 / period_ns / edge_every) + 2
    errors = np.zeros(n_edges_max, dtype=np.int64)
    rng = random.Random(seed)
    offsets = [rng.randrange(OFFSET_MIN_NS, OFFSET_MAX_NS) for _ in range(4096)]
    now = time.monotonic_ns
    wait = clock.wait_until
    spin = clock.spin_until
    n = 0
    k = 0
    t_s = now() + period_ns
    t_end = t_s + int(seconds * 1e9)
    with gc_quiet(True):
        while t_s < t_end and n < n_edges_max:
            k += 1
            if k % edge_every == 0:
                spin(t_s)  # as the engine does in a period where a pulse ends
                te = t_s + offsets[n & 4095]
                spin(te)
                errors[n] = now() - te
                n += 1
            else:
                wait(t_s)
            t_s += period_ns
            late_now = now()
            if late_now >= t_s:  # skip missed deadlines, as the engine does
                t_s += ((late_now - t_s) // period_ns + 1) * period_ns
    return errors[:n]


def summarise(errors_ns: np.ndarray) -> dict[str, Any]:
    """p50/p99 (100 ns bins, upper edge), max and the share of edges 5 µs or more late."""
    if errors_ns.size == 0:
        return {"edges": 0, "p50": None, "p99": None, "max": None, "late_5us_fraction": None}
    e = np.sort(np.maximum(errors_ns, 0))

    def q(frac: float) -> float:
        idx = min(e.size - 1, max(0, int(np.ceil(frac * e.size)) - 1))
        return float((int(e[idx]) // BIN_NS + 1) * BIN_NS) / 1000.0

    return {
        "edges": int(e.size),
        "p50": q(0.5),
        "p99": q(0.99),
        "max": float(e[-1]) / 1000.0,
        "late_5us_fraction": float(np.count_nonzero(e >= 5_000)) / e.size,
    }


def run_probe(
    seconds: float, rt_cfg: RealtimeConfig, realtime: bool, period_ns: int, edge_every: int
) -> dict[str, Any]:
    report = setup_realtime(rt_cfg, realtime=realtime)
    clock = MonotonicClock(rt_cfg.spin_us)
    out = summarise(probe(seconds, period_ns, clock, edge_every))
    out["sched"] = report["sched"]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m aicd.bench.edge_probe", description=__doc__)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG))
    parser.add_argument("--edge-every", type=int, default=50, help="samples between edges")
    args = parser.parse_args(argv)
    if not args.seconds > 0 or args.edge_every < 1:
        print("edge_probe: --seconds must be > 0 and --edge-every >= 1", file=sys.stderr)
        return 2
    ecfg = load_config(Path(args.config)).config.engine
    period_ns = 1_000_000_000 // ecfg.sample_rate_hz
    res = run_probe(args.seconds, ecfg.realtime, args.realtime, period_ns, args.edge_every)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
