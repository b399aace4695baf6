"""``aicbench virtual-speed``: how much faster than real time the engine runs in virtual time.

End to end, controllers included, one core: a fresh engine on the simulated plant
(``LocalEngineLink``, compiled loop, no sample ring), cold start, random references in
±8000 counts. AIC: ``--aic-references`` at tolerance 1 (the training excluded from the
timing); PID: ``--pid-references`` at tolerance 1, each capped at 2.0 s. The figure is
simulated seconds per wall second, the best of ``--repeats`` runs (the least disturbed
by the rest of the machine).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from aicd.bench.common import preset_arg
from aicd.bench.jobs import JobSpec
from aicd.bench.study_job import laws_for, measure, study_config, train_cold
from aicd.bench.trajectory import random_references
from aicd.engine.link import LocalEngineLink


def one_run(method: str, references: int, seed: int, preset: str) -> dict[str, Any]:
    spec = JobSpec(preset, method, 1, references, seed)
    link = LocalEngineLink(study_config(preset, method, seed), laws=laws_for(spec), samples=False)
    link.start()
    try:
        if method == "aic":
            train_cold(link)
        refs = [int(r) for r in random_references(references, seed)]
        t_sim0 = link.now_s
        t0 = time.perf_counter()
        records = measure(link, method, 1, refs)
        wall = time.perf_counter() - t0
        simulated = link.now_s - t_sim0
    finally:
        link.stop()
    return {
        "simulated_s": simulated,
        "wall_s": wall,
        "realtime_factor": simulated / wall,
        "references": references,
        "pulses": sum(r.pulses for r in records),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--aic-references", type=int, default=300)
    parser.add_argument("--pid-references", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    if min(args.aic_references, args.pid_references, args.repeats) < 1:
        raise SystemExit("aicbench virtual-speed: counts must be >= 1")
    one_run("aic", 3, args.seed, args.preset)  # compile and warm the caches first
    out: dict[str, Any] = {}
    for method, n in (("aic", args.aic_references), ("pid", args.pid_references)):
        runs = [one_run(method, n, args.seed, args.preset) for _ in range(args.repeats)]
        best = max(runs, key=lambda r: r["realtime_factor"])
        out[method] = {**best, "all_factors": [r["realtime_factor"] for r in runs]}
    print(
        json.dumps(out)
        if args.json
        else "\n".join(
            f"{m}: {v['realtime_factor']:.0f}x real time ({v['simulated_s']:.1f} s simulated in "
            f"{v['wall_s']:.2f} s, {v['pulses']} pulses)"
            for m, v in out.items()
        )
    )
    return 0
