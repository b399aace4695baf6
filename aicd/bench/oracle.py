"""``aicbench oracle``: AIC against the impulsive limit on the same paired trajectory.

Per tolerance ``t``: one plant seed and trajectory, ``job_seed(--seed, "paired", t)`` (what
``aicbench study --paired`` gives every method), run twice: AIC from its cold start
(:func:`aicd.bench.study_job.run_job`) and the oracle (:func:`aicd.bench.oracle_job.run_detailed`,
every prediction checked against the engine's outcome). Printed per tolerance: each
method's mean settling time over the references both settled, mean pulses, unsettled
count, the ratio AIC / oracle of the mean settling times, the same per step-size bin
(commanded step ``|r_n - r_{n-1}|`` below 2000 counts, and 2000 or more), the prediction
matches and the oracle's cost per decision (replays, wall ms).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from aicd.bench.common import preset_arg
from aicd.bench.jobs import JobSpec, job_seed
from aicd.bench.settling import SettleRecord

METHOD = "oracle"

BIN_SPLIT_COUNTS = 2000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset", default="ecp220", type=preset_arg, help="plant preset (default ecp220)"
    )
    parser.add_argument("--references", type=int, default=100, help="measured references per tol")
    parser.add_argument("--tolerances", default="0,1,10", help="comma list of counts")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="processes")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--scan-points", type=int, default=12, help="oracle: pulses scanned over each window"
    )
    parser.add_argument("--out", default=None, help="also write the JSON summary to this file")


def _tolerances(text: str) -> list[int]:
    try:
        tols = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise SystemExit(
            f"aicbench oracle: --tolerances {text!r}: expected integers >= 0, e.g. 0,1,10"
        ) from None
    if not tols or any(t < 0 for t in tols):
        raise SystemExit(f"aicbench oracle: --tolerances {text!r}: expected integers >= 0")
    return tols


def _run_part(kind: str, spec: JobSpec, scan_points: int) -> dict[str, Any]:
    """One job in a worker process: AIC's records, or the oracle's with its checks."""
    if kind == "aic":
        from aicd.bench.study_job import run_job

        t0 = time.perf_counter()
        records = run_job(spec, lambda n: None)
        return {"records": records, "wall_s": time.perf_counter() - t0}
    from aicd.bench.oracle_job import run_detailed

    res = run_detailed(spec, lambda n: None, scan_points=scan_points)
    return {
        "records": res.records,
        "wall_s": res.wall_s,
        "events": res.check.events,
        "matches": res.check.matches,
        "mismatches": res.check.mismatches[:5],
        "status": res.status,
        "windows_us": res.windows_us,
    }


def _mean(xs: list[float]) -> float:
    return float(np.mean(xs)) if xs else math.nan


def _side(recs: list[SettleRecord], keep: list[int]) -> dict[str, Any]:
    return {
        "mean_settling_s": _mean([recs[i].settling_s for i in keep]),
        "mean_pulses": _mean([float(recs[i].pulses) for i in keep]),
        "unsettled": sum(not r.met for r in recs),
    }


def compare(
    aic: list[SettleRecord], oracle: list[SettleRecord], steps: list[int]
) -> dict[str, Any]:
    """A method (here named "aic") against the oracle, reference by reference (both
    settled), overall and per step-size bin (``steps`` [counts], by reference)."""
    both = [i for i in range(min(len(aic), len(oracle))) if aic[i].met and oracle[i].met]
    out: dict[str, Any] = {"both_settled": len(both)}

    def block(keep: list[int]) -> dict[str, Any]:
        a, o = _side(aic, keep), _side(oracle, keep)
        ratio = a["mean_settling_s"] / o["mean_settling_s"] if keep else math.nan
        return {"n": len(keep), "aic": a, "oracle": o, "ratio": ratio}

    out.update(block(both))
    out["aic"]["unsettled"] = sum(not r.met for r in aic)
    out["oracle"]["unsettled"] = sum(not r.met for r in oracle)
    out["bins"] = {
        f"below {BIN_SPLIT_COUNTS}": block([i for i in both if abs(steps[i]) < BIN_SPLIT_COUNTS]),
        f"{BIN_SPLIT_COUNTS} and above": block(
            [i for i in both if abs(steps[i]) >= BIN_SPLIT_COUNTS]
        ),
    }
    return out


def run(args: argparse.Namespace) -> int:
    from aicd.bench.trajectory import random_references

    tols = _tolerances(args.tolerances)
    if args.references < 1:
        raise SystemExit(f"aicbench oracle: --references {args.references}: expected >= 1")
    if args.scan_points < 2:
        raise SystemExit(f"aicbench oracle: --scan-points {args.scan_points}: expected >= 2")
    if args.jobs < 1:
        raise SystemExit(f"aicbench oracle: --jobs {args.jobs}: expected >= 1")
    t0 = time.monotonic()
    specs = {
        (kind, t): JobSpec(args.preset, kind, t, args.references, job_seed(args.seed, "paired", t))
        for t in tols
        for kind in ("oracle", "aic")
    }
    if args.jobs == 1:
        parts = {key: _run_part(key[0], spec, args.scan_points) for key, spec in specs.items()}
    else:
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as pool:
            futs = {
                key: pool.submit(_run_part, key[0], spec, args.scan_points)
                for key, spec in specs.items()
            }
            parts = {key: fut.result() for key, fut in futs.items()}
    rows = []
    for t in tols:
        refs = [int(r) for r in random_references(args.references, specs[("aic", t)].seed)]
        steps = [b - a for a, b in itertools.pairwise(refs)]
        o = parts[("oracle", t)]
        st = o["status"]
        row = {
            "tol": t,
            "seed": specs[("aic", t)].seed,
            **compare(parts[("aic", t)]["records"], o["records"], steps),
            "oracle_one_pulse": sum(r.met and r.pulses == 1 for r in o["records"]),
            "predictions": {"events": o["events"], "matches": o["matches"]},
            "mismatches": o["mismatches"],
            "replays_per_decision": st["replays_per_decision"],
            "window_us": {
                "min": min(o["windows_us"], default=math.nan),
                "median": float(np.median(o["windows_us"])) if o["windows_us"] else math.nan,
            },
            "unreachable_decisions": st["unreachable"],
            "decision_wall_ms": st["decision_wall_ms_median"],
        }
        rows.append(row)
    summary = {
        "preset": args.preset,
        "seed": args.seed,
        "references": args.references,
        "scan_points": args.scan_points,
        "wall_s": time.monotonic() - t0,
        "rows": rows,
    }
    doc = json.dumps(summary, default=lambda v: None)
    if args.out:
        Path(args.out).write_text(doc + "\n")
    if args.json:
        print(doc)
    else:
        print(_text(summary))
    bad = sum(r["predictions"]["events"] - r["predictions"]["matches"] for r in rows)
    return 1 if bad else 0


def _text(summary: dict[str, Any]) -> str:
    lines = [
        f"aicbench oracle: preset {summary['preset']}, {summary['references']} references "
        f"per tolerance, seed {summary['seed']} (paired trajectory and plant per tolerance), "
        f"oracle scan {summary['scan_points']} points per window"
    ]
    for r in summary["rows"]:
        a, o = r["aic"], r["oracle"]
        lines.append(
            f"tol {r['tol']:>2}: AIC {a['mean_settling_s']:.3f} s, {a['mean_pulses']:.2f} pulses "
            f"({a['unsettled']} unsettled) | oracle {o['mean_settling_s']:.3f} s, "
            f"{o['mean_pulses']:.2f} pulses ({o['unsettled']} unsettled) | AIC / oracle "
            f"{r['ratio']:.2f}x over {r['n']} references both settled"
        )
        for name, b in r["bins"].items():
            lines.append(
                f"        steps {name:>14}: n {b['n']:>4}, AIC {b['aic']['mean_settling_s']:.3f} s "
                f"{b['aic']['mean_pulses']:.2f} pulses, oracle {b['oracle']['mean_settling_s']:.3f}"
                f" s {b['oracle']['mean_pulses']:.2f} pulses, ratio {b['ratio']:.2f}x"
            )
        p = r["predictions"]
        lines.append(
            f"        predictions: {p['matches']} of {p['events']} matched the engine's outcome; "
            f"{r['oracle_one_pulse']} references in one pulse; "
            f"{r['unreachable_decisions']} decisions found no landing pulse; landing window "
            f"min {r['window_us']['min']:.1f} µs, median {r['window_us']['median']:.1f} µs; cost "
            f"{r['replays_per_decision']:.1f} replays per decision, median "
            f"{r['decision_wall_ms']:.0f} ms wall"
        )
        for m in r["mismatches"]:
            lines.append(f"        MISMATCH at r={m['r']}: {m['why']}")
    lines.append(f"wall time {summary['wall_s']:.0f} s")
    return "\n".join(lines)
