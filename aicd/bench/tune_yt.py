"""``aicbench tune-yt``: choose the Yang & Tomizuka laws' free parameters on the model.

The source gives the Y&T update equations but not the forgetting factor λ1 (output and
input STR), the MRAC gains F and K, or the loop gain Kc it ran with. With our library
defaults (λ1 = 0.95, Kc = 1) the output STR hunts for tens of pulses on this plant,
because ``d/p²`` falls sevenfold from 100 to 10 000 counts and a slowly forgetting
estimate of one ``b`` cannot follow it. So, to compare AIC against each Y&T law at its
best rather than at a strawman setting, this grid search runs every candidate on a
tuning trajectory (its own seed, not one the study uses) at tolerance 1 and keeps, per
law, the setting with the lowest mean settling time among those that settled every
reference. The study then uses those settings (``aicd.bench.study_job.YT_TUNED``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from typing import Any

from aicd.bench.common import preset_arg
from aicd.bench.settling import summarise
from aicd.bench.study_job import measure, study_config
from aicd.bench.trajectory import random_references
from aicd.engine.link import LocalEngineLink

GRID: dict[str, list[dict[str, float]]] = {
    "yt-output": [
        {"lambda1": l1, "kc": kc}
        for l1, kc in itertools.product((0.95, 0.6, 0.2, 0.05, 0.01), (1.0, 0.85, 0.7, 0.5))
    ],
    "yt-input": [
        {"lambda1": l1, "kc": kc}
        for l1, kc in itertools.product((0.95, 0.6, 0.2, 0.05, 0.01), (1.0, 0.85, 0.7, 0.5))
    ],
    "yt-mrac": [
        {"mrac_f_gain": f, "mrac_k_gain": k, "kc": kc}
        for f, k, kc in itertools.product((2.5e4, 1e5, 2.5e5), (1.0, 0.1), (1.0, 0.85, 0.7))
    ],
}


def trial(
    preset: str, method: str, yt: dict[str, float], n: int, tol: int, seed: int
) -> dict[str, Any]:
    link = LocalEngineLink(study_config(preset, method, seed, yt=yt), samples=False)
    link.start()
    try:
        records = measure(link, method, tol, [int(r) for r in random_references(n, seed)])
    finally:
        link.stop()
    s = summarise(method, tol, records)
    return {
        "params": yt,
        "mean_settling_s": s["mean_settling_s"],
        "unsettled": s["unsettled"],
        "mean_pulses": s["mean_pulses"],
    }


def best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["unsettled"] == 0 and math.isfinite(r["mean_settling_s"])]
    pool = ok or rows
    return min(pool, key=lambda r: (r["unsettled"], r["mean_settling_s"]))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--references", type=int, default=40, help="per candidate")
    parser.add_argument("--tol", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1001, help="tuning trajectory seed")
    parser.add_argument("--methods", default="yt-output,yt-input,yt-mrac")
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    out: dict[str, Any] = {"preset": args.preset, "seed": args.seed, "tol": args.tol}
    for method in [m.strip() for m in args.methods.split(",") if m.strip()]:
        if method not in GRID:
            raise SystemExit(f"aicbench tune-yt: unknown method {method!r}; expected {list(GRID)}")
        rows = [
            trial(args.preset, method, yt, args.references, args.tol, args.seed)
            for yt in GRID[method]
        ]
        if not args.json:
            for r in rows:
                print(
                    f"{method:>9} {r['params']}: mean {r['mean_settling_s']:.3f} s, "
                    f"{r['unsettled']} unsettled, {r['mean_pulses']:.1f} pulses",
                    flush=True,
                )
        out[method] = {"best": best(rows), "grid": rows}
    if args.json:
        print(json.dumps(out))
    else:
        for m, v in out.items():
            if isinstance(v, dict):
                print(f"best {m}: {v['best']}")
    return 0
