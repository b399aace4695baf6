"""``aicbench response``: one step response, plotted like the source's figures 28-37.

From a cold start (a trainable law such as AIC trains first; Y&T from b = 1e-7; PID
with the model's ZN gains; ``--method`` is any law of the registry),
the axis is moved to ``--start`` (unrecorded), then one step of ``--step`` counts is
commanded at tolerance ``--tol`` and the 10 kS/s sample stream of the engine is
plotted: load and motor position (top), motor voltage and current (bottom), with the
settling point (entering and staying inside the band) and each pulse's settle
detection (200 identical samples) marked.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from aicd.bench.common import preset_arg
from aicd.bench.jobs import JobSpec
from aicd.bench.plots import save_figure
from aicd.bench.study_job import laws_for, study_config, train_cold
from aicd.control import registry
from aicd.engine.link import LocalEngineLink

VSAT_V = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--method", default="aic", choices=registry.law_names())
    parser.add_argument("--step", type=int, default=2000, help="counts")
    parser.add_argument("--tol", type=int, default=1, help="counts")
    parser.add_argument("--start", type=int, default=0, help="counts")
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default="out/response")
    parser.add_argument("--json", action="store_true")


def record_step(args: argparse.Namespace) -> tuple[dict[str, Any], np.ndarray, list[Any]]:
    spec = JobSpec(args.preset, args.method, args.tol, 1, args.seed)
    link = LocalEngineLink(study_config(args.preset, args.method, args.seed), laws=laws_for(spec))
    link.start()
    try:
        if registry.plugin(args.method).kind == "trainable":
            train_cold(link, args.method)
        link.move(args.start, args.tol)  # the configured method: this one
        link.poll_events(1_000_000)
        link.read_samples(1 << 24)
        done = link.move(args.start + args.step, args.tol)
        events = link.poll_events(1_000_000)
        samples = link.read_samples(1 << 24)
    finally:
        link.stop()
    pulses = [e for e in events if e.get("ev") == "pulse"]
    # the ring was drained while idle, so its first sample is the one at which the engine
    # applied the reference (settling_s is counted from it)
    done["t0_s"] = float(samples[0, 0])
    return done, samples, pulses


def plot(
    done: dict[str, Any], s: np.ndarray, pulses: list[Any], args: argparse.Namespace
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t = s[:, 0] - done["t0_s"]
    ref = args.start + args.step
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    ax1.plot(t, s[:, 1], label="load [counts]")
    ax1.plot(t, s[:, 2], label="motor [counts]", alpha=0.7)
    ax1.axhspan(ref - args.tol - 0.5, ref + args.tol + 0.5, color="g", alpha=0.15, label="band")
    if done.get("settling_s") is not None:
        ts = float(done["settling_s"])
        ax1.axvline(ts, color="k", ls="--", lw=1, label=f"settled {ts:.3f} s")
    for i, p in enumerate(pulses):  # where the engine saw each pulse's move settle
        ax1.axvline(
            float(p["t_s"]) - done["t0_s"],
            color="r",
            lw=0.5,
            alpha=0.5,
            label="pulse settle detected" if i == 0 else None,
        )
    ax1.set_ylabel("position")
    ax1.legend(fontsize=8)
    ax1.set_title(
        f"{args.method}: step {args.step} counts at tol {args.tol} "
        f"({done['pulses']} pulses, {'met' if done['met'] else 'not met'})"
    )
    ax2.plot(t, s[:, 4] * VSAT_V, label="motor voltage [V]")
    ax2.plot(t, s[:, 3], label="current [A]")
    ax2.set_xlabel("time since the reference was applied [s]")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    return save_figure(fig, out, f"response-{args.method}-{args.step}-tol{args.tol}")


def run(args: argparse.Namespace) -> int:
    if args.tol < 0:
        raise SystemExit("aicbench response: --tol must be >= 0")
    done, samples, pulses = record_step(args)
    paths = plot(done, samples, pulses, args)
    summary = {
        "method": args.method,
        "step": args.step,
        "tol": args.tol,
        "met": done["met"],
        "pulses": done["pulses"],
        "settling_s": done["settling_s"],
        "samples": int(samples.shape[0]),
        "figures": [str(p) for p in paths],
    }
    print(
        json.dumps(summary)
        if args.json
        else f"{args.method}: {summary['pulses']} pulses, settled {summary['settling_s']} s; "
        f"{paths[0]}"
    )
    return 0
