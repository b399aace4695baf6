"""``aicbench tune-yt``: choose the Yang & Tomizuka laws' free parameters on the model.

The source gives the Y&T update equations but not the forgetting factor λ1 (output and
input STR), the MRAC gains F and K, or the loop gain Kc it ran with. With our library
defaults (λ1 = 0.95, Kc = 1) the output STR hunts for tens of pulses on this plant,
because ``d/p²`` falls sevenfold from 100 to 10 000 counts and a slowly forgetting
estimate of one ``b`` cannot follow it. So, to compare AIC against each Y&T law at its
best rather than at a strawman setting, this grid search runs every candidate on a
tuning trajectory (its own seed, not one the study uses) at tolerance 1 and keeps, per
law, the setting with the lowest *booked* mean settling time (every unsettled reference
booked at the time the engine gave up on it, n_max 200; :func:`aicd.bench.settling.booked_s`).
The study then uses those settings (``aicd.bench.study_job.YT_TUNED``).

The STRs' grid is the λ1 sensitivity sweep: λ1 in ``LAMBDA1_SWEEP`` (0.01 ... 0.95, the
slow-forgetting end is the source-like one) x Kc in ``KC_GRID``. ``--out DIR`` writes
``tune-yt.json`` and ``yt-lambda1-sweep.md`` (booked mean, settled mean, unsettled per λ1
at the best Kc of each λ1).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path
from typing import Any

from aicd.bench.common import preset_arg
from aicd.bench.settling import summarise
from aicd.bench.study_job import measure, study_config
from aicd.bench.trajectory import random_references
from aicd.engine.link import LocalEngineLink

LAMBDA1_SWEEP = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 0.9, 0.95)
KC_GRID = (1.0, 0.85, 0.7, 0.5)
GRID: dict[str, list[dict[str, float]]] = {
    "yt-output": [
        {"lambda1": l1, "kc": kc} for l1, kc in itertools.product(LAMBDA1_SWEEP, KC_GRID)
    ],
    "yt-input": [{"lambda1": l1, "kc": kc} for l1, kc in itertools.product(LAMBDA1_SWEEP, KC_GRID)],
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
        "mean_booked_s": s["mean_booked_s"],
        "mean_settling_s": s["mean_settling_s"],
        "unsettled": s["unsettled"],
        "mean_pulses": s["mean_pulses"],
    }


def best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The lowest booked mean (unsettled references booked when abandoned)."""
    ok = [r for r in rows if math.isfinite(r["mean_booked_s"])]
    return min(ok or rows, key=lambda r: (r["mean_booked_s"], r["unsettled"]))


def sweep_table(method: str, rows: list[dict[str, Any]]) -> list[str]:
    """Markdown rows: per λ1, the best Kc's booked mean, settled mean, unsettled, pulses."""
    lines = [
        f"| {method}: λ1 | best Kc | booked mean [s] | mean over settled [s] | unsettled |"
        " pulses/ref |",
        "|---|---|---|---|---|---|",
    ]
    for l1 in sorted({float(r["params"]["lambda1"]) for r in rows if "lambda1" in r["params"]}):
        b = best([r for r in rows if r["params"].get("lambda1") == l1])
        lines.append(
            f"| {l1:g} | {b['params']['kc']:g} | {b['mean_booked_s']:.3f} |"
            f" {b['mean_settling_s']:.3f} | {b['unsettled']} | {b['mean_pulses']:.1f} |"
        )
    return lines


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--references", type=int, default=40, help="per candidate")
    parser.add_argument("--tol", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1001, help="tuning trajectory seed")
    parser.add_argument("--methods", default="yt-output,yt-input,yt-mrac")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", default=None, help="write tune-yt.json and the sweep table here")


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
                    f"{method:>9} {r['params']}: booked {r['mean_booked_s']:.3f} s, mean over"
                    f" settled {r['mean_settling_s']:.3f} s, {r['unsettled']} unsettled,"
                    f" {r['mean_pulses']:.1f} pulses",
                    flush=True,
                )
        out[method] = {"best": best(rows), "grid": rows}
    if args.out:
        d = Path(args.out)
        d.mkdir(parents=True, exist_ok=True)
        (d / "tune-yt.json").write_text(json.dumps(out, indent=1) + "\n")
        lines = [
            f"# Yang & Tomizuka λ1 sweep (`aicbench tune-yt --out {args.out}`)",
            "",
            f"Preset {args.preset}, tuning trajectory seed {args.seed}, {args.references}"
            f" references, tol {args.tol}, n_max 200; unsettled references booked at the"
            " time they were abandoned.",
            "",
        ]
        for m in ("yt-output", "yt-input"):
            if m in out:
                lines += [*sweep_table(m, out[m]["grid"]), ""]
        (d / "yt-lambda1-sweep.md").write_text("\n".join(lines))
    if args.json:
        print(json.dumps(out))
    else:
        for m, v in out.items():
            if isinstance(v, dict):
                print(f"best {m}: {v['best']}")
    return 0
