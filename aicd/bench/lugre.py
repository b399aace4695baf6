"""``aicbench lugre``: the LuGre element on the classic experiment of Canudas de Wit et al.

``--experiment stick-slip``: a unit mass pulled through a spring k = 2 N/m whose far end
moves at 0.1 m/s; sigma0 = 1e5 N/m, sigma1 = sqrt(1e5) N·s/m, sigma2 = 0.4 N·s/m,
Fc = 1 N, Fs = 1.5 N, vs = 0.001 m/s; from rest. Integrated by the plant's integrator
(:func:`drivers.sim.lugre.stick_slip_kernel`: exact bristle update + semi-implicit
Euler, 10 us substeps) and sampled every 1 ms. Prints ``{"t", "x", "v", "f"}`` (SI) with
``--json``; otherwise a summary (stick and slip phases, peak force, mean period).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from drivers.sim.lugre import stick_slip


def summary(rows: np.ndarray) -> dict[str, float]:
    t, v, f = rows[:, 0], rows[:, 2], rows[:, 3]
    moving = np.abs(v) > 1e-3
    starts = np.nonzero(~moving[:-1] & moving[1:])[0]
    period = float(np.mean(np.diff(t[starts]))) if starts.size >= 2 else float("nan")
    return {
        "seconds": float(t[-1]),
        "peak_force_n": float(f.max()),
        "peak_velocity_m_per_s": float(v.max()),
        "slips": int(starts.size),
        "mean_period_s": period,
        "stuck_fraction": float(np.mean(~moving)),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--experiment", choices=["stick-slip"], default="stick-slip")
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--step", type=float, default=1e-5, help="integrator substep, s")
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    if not args.seconds > 0:
        print(f"aicbench lugre: --seconds must be > 0 (got {args.seconds})")
        return 2
    rows = stick_slip(args.seconds, h=args.step, sample_s=1e-3)
    if args.json:
        doc = {
            "t": [round(float(x), 6) for x in rows[:, 0]],
            "x": rows[:, 1].tolist(),
            "v": rows[:, 2].tolist(),
            "f": rows[:, 3].tolist(),
        }
        print(json.dumps(doc))
    else:
        for k, val in summary(rows).items():
            print(f"{k:24s} {val}")
    return 0
