"""``aicbench hybrid-sweep``: the hybrid law's hand-over band against its settling time.

Virtual time, the simulated plant (``--preset``, default ``ecp220``), one paired random
trajectory (``--references`` targets in ±8000 counts after an unmeasured start, seed
``--seed``) for every row, at each tolerance of ``--tolerances``:

* ``pid``: ZN PID with the gains the study uses (found on the model), capped at 2.0 s;
* ``aic``: AIC, cold start (the engine's training), learning on;
* ``hybrid``: the same ZN PID for the approach, then AIC (its own cold start), for each
  band of ``--bands`` [counts] and each stall of ``--stalls`` [samples], time cap
  ``--max-s`` [s].

Each row: mean settling [s] over the met references (with its standard error), median,
unmet references, mean pulses, and the mean's ratio to the better of PID's and AIC's mean
at that tolerance. Settling is the engine's (the first sample of the final unbroken run
inside the tolerance, from the reference's sample).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from aicd.bench.common import preset_arg
from aicd.bench.study_job import measure, study_config, train_cold, zn_gains
from aicd.bench.trajectory import random_references
from aicd.engine.link import LocalEngineLink


def _laws(method: str, preset: str, band: float, stall: int, max_s: float) -> dict[str, Any]:
    from aicd.control.aic import AICController
    from aicd.control.hybrid import Hybrid
    from aicd.control.pid import PID
    from aicd.control.protocols import HandOver

    ku, pu, vfs = zn_gains(preset)
    pid = PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)
    if method == "pid":
        return {"pid": pid}
    if method == "hybrid":
        return {"hybrid": Hybrid(pid, AICController(), HandOver(band, stall, max_s))}
    return {}


def one_row(
    method: str, tol: int, refs: Sequence[int], args: argparse.Namespace, band: float = 0.0,
    stall: int = 0,
) -> dict[str, Any]:  # fmt: skip
    cfg = study_config(args.preset, method, args.seed)
    laws = _laws(method, args.preset, band, stall, args.max_s)
    link = LocalEngineLink(cfg, laws=laws, samples=False)
    link.start()
    try:
        if method != "pid":
            train_cold(link, method)
        records = measure(link, method, tol, refs)
    finally:
        link.stop()
    s = np.array([r.settling_s for r in records if r.met])
    n = len(s)
    return {
        "method": method,
        "tol": tol,
        "band_counts": band if method == "hybrid" else None,
        "stall_samples": stall if method == "hybrid" else None,
        "references": len(records),
        "unmet": len(records) - n,
        "mean_s": float(s.mean()) if n else math.nan,
        "se_s": float(s.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan,
        "median_s": float(np.median(s)) if n else math.nan,
        "pulses": float(np.mean([r.pulses for r in records])),
    }


def sweep(args: argparse.Namespace) -> list[dict[str, Any]]:
    refs = [int(r) for r in random_references(args.references, args.seed)]
    rows: list[dict[str, Any]] = []
    for tol in args.tolerances:
        base = [one_row(m, tol, refs, args) for m in ("pid", "aic")]
        best = min(r["mean_s"] for r in base)
        here = base + [
            one_row("hybrid", tol, refs, args, band, stall)
            for stall in args.stalls
            for band in args.bands
        ]
        for r in here:
            r["vs_best_of_pid_aic"] = r["mean_s"] / best
        rows += here
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| tol | method | band [counts] | stall [samples] | mean [s] | ± se | median [s] "
        "| unmet | pulses | / best(pid, aic) |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        band = "" if r["band_counts"] is None else f"{r['band_counts']:g}"
        stall = "" if r["stall_samples"] is None else str(r["stall_samples"])
        lines.append(
            f"| {r['tol']} | {r['method']} | {band} | {stall} | {r['mean_s']:.4f} "
            f"| {r['se_s']:.4f} | {r['median_s']:.4f} | {r['unmet']} | {r['pulses']:.2f} "
            f"| {r['vs_best_of_pid_aic']:.3f} |"
        )
    return "\n".join(lines)


def _list_of(kind: type[float] | type[int]) -> Callable[[str], list[Any]]:
    def parse(text: str) -> list[Any]:
        try:
            return [kind(x) for x in text.split(",") if x.strip()]
        except ValueError:
            what = "integers" if kind is int else "numbers"
            raise argparse.ArgumentTypeError(
                f"expected comma-separated {what}, got {text!r}"
            ) from None

    return parse


_floats = _list_of(float)
_ints = _list_of(int)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--references", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--tolerances", type=_ints, default=[10, 0], help="counts")
    parser.add_argument(
        "--bands", type=_floats, default=[0, 10, 20, 50, 100, 200, 500], help="counts; 0 = off"
    )
    parser.add_argument("--stalls", type=_ints, default=[20], help="samples; 0 = off")
    parser.add_argument("--max-s", type=float, default=1.0, help="the PID phase's cap [s]")
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    if args.references < 1:
        raise SystemExit("aicbench hybrid-sweep: --references must be >= 1")
    if any(b < 0 for b in args.bands) or any(s < 0 for s in args.stalls) or args.max_s < 0:
        raise SystemExit("aicbench hybrid-sweep: bands, stalls and --max-s must be >= 0")
    if any(t < 0 for t in args.tolerances) or not args.tolerances:
        raise SystemExit("aicbench hybrid-sweep: --tolerances must be integers >= 0")
    rows = sweep(args)
    if args.json:
        print(json.dumps({"preset": args.preset, "seed": args.seed, "rows": rows}, indent=1))
    else:
        print(table(rows))
    return 0
