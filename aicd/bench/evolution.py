"""``aicbench evolution``: the repetitive trajectory of chapter 5.3 (figures 38-42).

``r = [2000, 0] x 6`` at tolerance 1 from a cold start, on the simulated plant through
the engine in virtual time: AIC with the ten-point map
``d = [-1e4, -1e3, -100, -10, -1, 1, 10, 100, 1e3, 1e4]`` (trained open loop first; the
training pulses are reported apart) against the output-error STR (from b = 1e-7, with
the study's tuned λ1 and Kc) and the fixed law (b from the STR's initialisation). After
every pulse the parameters are recorded as ``d/p²`` [counts/µs²]: one curve per map
point for AIC, the single ``b`` for the STR. Plots as PNG and SVG in ``--out``.

``--seeds N`` repeats the experiment on N plant seeds (``--seed`` ... ``--seed + N - 1``:
other belt pre-tension, brake texture and friction noise) and prints, per method, the
mean ± sample sd of the pulses (AIC's training pulses apart) and of the references met;
the figures are those of the first seed. The cold start's training is a named entry of
``TRAININGS`` (``--training``; ``source``: the source's vector, the engine's
``map.train``; ``extended``: the same with ``controller.aic.training: extended``, longer
pulses until each map point is bracketed, :mod:`aicd.control.training_plan`); another
training scheme registers itself there. ``--methods`` takes any
pulse law of the registry (:func:`aicd.control.registry.impulse_law_names`); a law other
than these three records the numbers of its ``status()`` after every pulse.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from aicd.bench.common import preset_arg
from aicd.bench.jobs import JobSpec
from aicd.bench.plots import save_figure
from aicd.bench.study_job import YT_TUNED, fixed_law_b, study_config, train_cold
from aicd.config import AicdConfig
from aicd.control import registry
from aicd.control.factory import make_controller
from aicd.control.protocols import LawContext
from aicd.engine.link import LocalEngineLink

TEN_POINT_GRID = (-1e4, -1e3, -100.0, -10.0, -1.0, 1.0, 10.0, 100.0, 1e3, 1e4)
TRAJECTORY = [2000, 0] * 6
#: A trainable law's cold start by name: a callable that trains the engine's law (named by
#: its second argument) and returns the training's ``done`` event (with ``pulses``)
TRAININGS: dict[str, Callable[[LocalEngineLink, str], dict[str, Any]]] = {
    "source": train_cold,
    "extended": train_cold,  # the same command; the config names the extension
}
#: the laws with their own parameter record (d/p² per map point, or b); any other
#: registered impulse law records the numbers of its ``status()``
OWN_SNAPSHOT = ("aic", "yt-output", "fixed")


class _Recorder:
    """Forwards to a law and records its parameters as d/p² after every observe."""

    def __init__(self, law: Any, kind: str) -> None:
        self._law = law
        self._kind = kind
        self.history: list[list[float]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._law, name)

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        self._law.observe(ctx, p_us, e_f)
        self.history.append(self.snapshot())

    def snapshot(self) -> list[float]:
        if self._kind not in OWN_SNAPSHOT:
            return [v for _, v in status_numbers(self._law.status())]
        if self._kind == "aic":
            m = self._law.map
            return [
                float(d / (p * p)) if p else math.nan
                for d, p in zip(m.d, m.p, strict=True)
                if d != 0
            ]
        return [float(self._law.b)]  # the STR and the fixed law: one b


def status_numbers(status: dict[str, Any]) -> list[tuple[str, float]]:
    """The plain numbers of a law's status, by key (bools and non-numbers left out)."""
    return [
        (k, float(v))
        for k, v in sorted(status.items())
        if isinstance(v, int | float) and not isinstance(v, bool)
    ]


def _law(method: str, preset: str, seed: int) -> Any:
    if method == "aic":
        return make_controller("aic", d_grid=TEN_POINT_GRID)
    if method == "yt-output":
        return make_controller("yt-output", **YT_TUNED["yt-output"])
    if method == "fixed":
        return make_controller("fixed", b=fixed_law_b(JobSpec(preset, "fixed", 1, 0, seed)))
    return registry.build_law(method, study_config(preset, method, seed).controller)


def with_aic_training(cfg: AicdConfig, training: str) -> AicdConfig:
    """``cfg`` with ``controller.aic.training`` set to ``training`` if it is one of the
    config's own modes (``source``, ``extended``); else ``cfg`` unchanged."""
    if training not in ("source", "extended"):
        return cfg
    c = cfg.controller
    aic = c.aic.model_copy(update={"training": training})
    return cfg.model_copy(update={"controller": c.model_copy(update={"aic": aic})})


def run_method(
    method: str,
    preset: str,
    seed: int,
    training: str = "source",
    trajectory: list[int] | None = None,
) -> dict[str, Any]:
    """One cold start and one pass over ``trajectory`` (default :data:`TRAJECTORY`)."""
    refs = TRAJECTORY if trajectory is None else trajectory
    rec = _Recorder(_law(method, preset, seed), method)
    cfg = with_aic_training(study_config(preset, method, seed), training)
    link = LocalEngineLink(cfg, laws={method: rec}, samples=False)
    link.start()
    out: dict[str, Any] = {"method": method}
    trainable = registry.plugin(method).kind == "trainable"
    try:
        if trainable:
            done = TRAININGS[training](link, method)
            out["training_pulses"] = int(done["pulses"])
            out["training"] = done.get("training", {})
            rec.history.clear()
        out["initial"] = rec.snapshot()
        per_ref = []
        for r in refs:
            done = link.move(r, 1)  # the configured method: this one
            link.poll_events(1_000_000)
            per_ref.append(
                {
                    "reference": r,
                    "met": bool(done["met"]),
                    "pulses": int(done["pulses"]),
                    "settling_s": done["settling_s"],
                    "y": int(done["y"]),
                }
            )
    finally:
        link.stop()
    out["pulses"] = sum(p["pulses"] for p in per_ref)
    out["met"] = sum(p["met"] for p in per_ref)
    out["references"] = per_ref
    out["history_d_over_p2"] = rec.history
    if method == "aic":
        out["grid"] = list(TEN_POINT_GRID)
    elif method not in OWN_SNAPSHOT:
        out["keys"] = [k for k, _ in status_numbers(rec.status())]
    return out


def plot(results: dict[str, dict[str, Any]], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for method, res in results.items():
        hist = [res["initial"], *res["history_d_over_p2"]]
        fig, ax = plt.subplots(figsize=(7, 4))
        cols = list(zip(*hist, strict=True))
        labels = [f"d = {d:g}" for d in res.get("grid", [])] or res.get("keys") or ["b"]
        for col, label in zip(cols, labels, strict=True):
            ax.plot(range(len(col)), [abs(v) for v in col], marker=".", label=label)
        ax.set_yscale("log")
        ax.set_xlabel("pulse iteration")
        ax.set_ylabel("|d / p²| [counts/µs²]")
        ax.set_title(
            f"{method}: parameter evolution, r = [2000, 0] x 6, tol 1 ({res['pulses']} pulses)"
        )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        paths += save_figure(fig, out_dir, f"evolution-{method}")
    return paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--methods", default="aic,yt-output,fixed")
    parser.add_argument("--out", default="out/evolution")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seeds", type=int, default=1, help="plant seeds from --seed on")
    parser.add_argument("--training", default="source", choices=sorted(TRAININGS))
    parser.add_argument(
        "--trajectory",
        type=trajectory_arg,
        default=None,
        help="comma-separated references in counts (default: 2000,0 six times, the source's)",
    )


def trajectory_arg(text: str) -> list[int]:
    """``"2000,0,-500"`` -> [2000, 0, -500]; anything else is a usage error."""
    try:
        refs = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        refs = []
    if not refs or any(abs(r) > 2**22 for r in refs):
        raise argparse.ArgumentTypeError(
            f"trajectory {text!r}: expected comma-separated integer counts within +-2^22"
        )
    return refs


def spread(values: list[float]) -> dict[str, float]:
    """Mean and sample standard deviation (0 for a single value)."""
    a = np.array(values, dtype=float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0}


def run(args: argparse.Namespace) -> int:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    known = registry.impulse_law_names()
    bad = [m for m in methods if m not in known]
    if bad or not methods:
        raise SystemExit(
            f"aicbench evolution: methods {bad} are not pulse laws of the registry; "
            f"expected some of {', '.join(known)}"
        )
    if args.seeds < 1:
        raise SystemExit("aicbench evolution: --seeds must be >= 1")
    seeds = list(range(args.seed, args.seed + args.seeds))
    refs = TRAJECTORY if args.trajectory is None else args.trajectory
    runs = {m: [run_method(m, args.preset, s, args.training, refs) for s in seeds] for m in methods}
    results = {m: r[0] for m, r in runs.items()}
    plot(results, Path(args.out))
    stats: dict[str, dict[str, Any]] = {}
    for m, rs in runs.items():
        stats[m] = {"seeds": seeds, "pulses": spread([r["pulses"] for r in rs])}
        stats[m]["met"] = spread([r["met"] for r in rs])
        if "training_pulses" in rs[0]:
            stats[m]["training_pulses"] = spread([r["training_pulses"] for r in rs])
    if args.json:
        print(
            json.dumps(
                {"training": args.training, "trajectory": refs, "per_seed": runs, "stats": stats}
            )
        )
    else:
        for m, st in stats.items():
            p, met = st["pulses"], st["met"]
            extra = ""
            if "training_pulses" in st:
                extra = f" (+{st['training_pulses']['mean']:.1f} training)"
            print(
                f"{m:>10}: {p['mean']:.1f} ± {p['sd']:.1f} pulses{extra}, met "
                f"{met['mean']:.2f} ± {met['sd']:.2f} of {len(refs)} "
                f"({len(seeds)} plant seeds, training {args.training})"
            )
        print(f"figures in {args.out}")
    return 0
