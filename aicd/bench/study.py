"""``aicbench study``: the settling-time study of chapter 5.4 on the simulated plant.

Every method runs through the same engine and controller code the daemon runs, in
virtual time. Per method x tolerance: a cold start (AIC trains itself; Y&T from
b = 1e-7 counts/µs²; the fixed law from 1000 output-STR iterations; PID with ZN gains
from the P-only boundary found on the model), then ``--settles`` random references
``r ∈ [-8000, 8000]``. The source's protocol: a pulse law gives up after n_max = 200
pulses, PID after 2.0 s; every unsettled reference is counted and the summary gives the
mean over settled moves, the number unsettled and the booked mean (each unsettled move
booked at the time it was abandoned, PID at 2.0 s; :mod:`aicd.bench.settling`).
Output in ``--out``: ``summary.json``, ``raw/*.csv`` (one per job),
figures (PNG + SVG) and ``report.html``.

Beyond the source (aicd.bench.study_limit): ``oracle`` as a method (with ``--paired``)
gives the limit row, every method's booked mean settling time and pulses as a ratio to
the oracle's per tolerance and step-size bin; a paired study with ``aic`` prints how many
references AIC settled that each method did not; ``--transient N`` leaves the first N
references of every run out of every mean, and the learning curve (booked mean per
``--curve-block`` references) shows each learning law's transient.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

from aicd.bench import study_limit as limit
from aicd.bench.common import preset_arg
from aicd.bench.jobs import plan_jobs, run_jobs
from aicd.bench.plots import plot_study
from aicd.bench.report import headline, write_report
from aicd.bench.settling import paired_difference, summarise

#: the source's study (its figure order); ``--methods`` takes any registered law
#: (:func:`aicd.control.registry.law_names`) or an AIC variant of ``study_job``
ALL_METHODS = ("pid", "yt-output", "yt-input", "yt-mrac", "fixed", "aic")
ALL_TOLS = (10, 5, 2, 1, 0)


def _csv_list(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset", default="ecp220", type=preset_arg, help="plant preset (default ecp220)"
    )
    parser.add_argument("--methods", default=",".join(ALL_METHODS), help="comma list")
    parser.add_argument("--tolerances", default="10,5,2,1,0", help="comma list of counts")
    parser.add_argument("--settles", type=int, default=1000, help="measurements per job")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes")
    parser.add_argument("--out", default="out/study", help="output directory")
    parser.add_argument("--json", action="store_true", help="print the summary JSON")
    parser.add_argument("--no-plots", action="store_true", help="skip figures and report")
    parser.add_argument(
        "--paired",
        action="store_true",
        help="one trajectory and plant seed per tolerance, shared by every method "
        "(needed by oracle: the limit row)",
    )
    parser.add_argument(
        "--transient",
        type=int,
        default=0,
        help="leave the first N references of each run out of every mean (a learning law's "
        "transient; the learning curve shows it)",
    )
    parser.add_argument(
        "--curve-block", type=int, default=100, help="references per point of the learning curve"
    )


def _nan_to_none(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_nan_to_none(v) for v in obj]
    return obj


def run(args: argparse.Namespace) -> int:
    from aicd.bench.study_job import AIC_VARIANTS, VARIANT_ALIASES
    from aicd.control.registry import law_names

    methods = [VARIANT_ALIASES.get(m, m) for m in _csv_list(args.methods)]
    known = (*law_names(), *AIC_VARIANTS, limit.ORACLE)
    unknown = [m for m in methods if m not in known]
    if unknown or not methods:
        raise SystemExit(
            f"aicbench study: unknown method(s) {unknown}; expected some of {', '.join(known)}"
        )
    if limit.ORACLE in methods and not args.paired:
        raise SystemExit(
            "aicbench study: oracle needs --paired (its limit row compares every method with "
            "it reference by reference, on the same plant seed and trajectory)"
        )
    if args.transient < 0 or args.transient >= args.settles:
        raise SystemExit(
            f"aicbench study: --transient {args.transient}: expected 0 <= N < --settles "
            f"({args.settles})"
        )
    if args.curve_block < 1:
        raise SystemExit(f"aicbench study: --curve-block {args.curve_block}: expected >= 1")
    try:
        tols = [int(t) for t in _csv_list(args.tolerances)]
    except ValueError:
        raise SystemExit(
            f"aicbench study: --tolerances {args.tolerances!r}: expected integers"
        ) from None
    if not tols or any(t < 0 for t in tols):
        raise SystemExit("aicbench study: tolerances must be integers >= 0")
    if args.settles < 1:
        raise SystemExit("aicbench study: --settles must be >= 1")

    out = Path(args.out)
    t0 = time.monotonic()
    # a renamed variant keeps its earlier name's job seed, so its numbers do not change
    seed_names = {new: old for old, new in VARIANT_ALIASES.items()}
    planned = plan_jobs(
        args.preset,
        [seed_names.get(m, m) for m in methods],
        tols,
        args.settles,
        args.seed,
        paired=args.paired,
    )
    jobs = [dataclasses.replace(j, method=VARIANT_ALIASES.get(j.method, j.method)) for j in planned]
    full = run_jobs(jobs, out / "raw", limit.run_any_job, max(1, args.jobs))
    wall_s = time.monotonic() - t0
    records = {k: limit.after_transient(v, args.transient) for k, v in full.items()}
    results = [summarise(m, t, records[(m, t)]) for m in methods for t in tols]
    summary: dict[str, Any] = {
        "preset": args.preset,
        "seed": args.seed,
        "paired": bool(args.paired),
        "transient": args.transient,
        "wall_s": wall_s,
        "results": results,
    }
    if args.paired and len(methods) > 1:  # each method against the first, reference by reference
        summary["paired_vs_" + methods[0]] = [
            {"method": m, "tol": t, **paired_difference(records[(methods[0], t)], records[(m, t)])}
            for m in methods[1:]
            for t in tols
        ]
    if args.paired:
        summary["limit"] = limit.limit_rows(full, methods, tols, args.transient)
        summary["unsettled_vs_aic"] = limit.unsettled_check(full, methods, tols, args.transient)
    summary["curve_block"] = args.curve_block
    summary["learning_curves"] = [
        {"method": m, "tol": t, "learns": limit.learns(m),
         "booked_s": limit.learning_curve(full[(m, t)], args.curve_block)}
        for m in methods if m != limit.ORACLE for t in tols
    ]  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    rows = headline(records, tols)
    (out / "summary.json").write_text(
        json.dumps(_nan_to_none({**summary, "headline": rows}), indent=1) + "\n"
    )
    if not args.no_plots:
        figures = plot_study(results, out)
        write_report(out, summary, rows, figures)
    if args.json:
        print(json.dumps(_nan_to_none(summary)))
    else:
        if args.transient:
            print(
                f"every mean below is over references {args.transient}..{args.settles - 1} "
                f"of each run (--transient {args.transient}; the learning curves include them)"
            )
        for r in results:
            print(
                f"{r['method']:>10} tol {r['tol']:>2}: {r['settles']:>5} settles, "
                f"{r['unsettled']:>4} unsettled, mean {r['mean_settling_s']:.3f} s over "
                f"settled, booked {r['mean_booked_s']:.3f} s, {r['mean_pulses']:.2f} pulses"
            )
        for row in summary.get("paired_vs_" + methods[0], []):
            print(
                f"paired {row['method']:>10} - {methods[0]} at tol {row['tol']:>2}: "
                f"{row['mean_s']:+.4f} s (SE {row['se_s']:.4f}, t {row['t']:+.1f}, "
                f"n {row['n']}); booked {row['booked_mean_s']:+.4f} s "
                f"(t {row['booked_t']:+.1f})"
            )
        for line in limit.text_lines(summary):
            print(line)
        print(f"wall time {wall_s:.0f} s; output in {out}")
    return 0
