"""The study's figures: mean settling time against commanded step size, with 95 % bands.

Per method with one line per tolerance (the source's figures 45-50) and per tolerance
with one line per method (figures 51-55). Each figure is written as PNG and SVG.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: a daemon host or CI has no display
import matplotlib.pyplot as plt
import numpy as np

METHOD_LABELS = {
    "pid": "PID (Ziegler-Nichols)",
    "yt-output": "Y&T output-error STR",
    "yt-input": "Y&T input-error STR",
    "yt-mrac": "Y&T MRAC",
    "fixed": "Fixed law",
    "aic": "AIC",
}


def _series(result: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    bins = result["bins"]
    centre = np.array([(b["lo"] + b["hi"]) / 2 for b in bins])
    mean = np.array([b["mean_s"] for b in bins], dtype=float)
    half = np.array([b.get("ci95_s", np.nan) for b in bins], dtype=float)
    return centre, mean, half


def _plot(ax: Any, result: dict[str, Any], label: str) -> None:
    x, y, h = _series(result)
    (line,) = ax.plot(x, y, marker=".", label=label)
    n = np.array([b["n"] for b in result["bins"]])
    ok = np.isfinite(h) & (n >= 5)  # a t-band on fewer samples is mostly width
    ax.fill_between(x[ok], (y - h)[ok], (y + h)[ok], color=line.get_color(), alpha=0.2, lw=0)


def save_figure(fig: Any, out_dir: Path, stem: str) -> list[Path]:
    """Write ``fig`` as ``stem``.png and .svg in ``out_dir``, close it, return the paths."""
    paths = []
    for ext in ("png", "svg"):
        p = out_dir / f"{stem}.{ext}"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        paths.append(p)
    plt.close(fig)
    return paths


def _axes(title: str) -> tuple[Any, Any]:
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    ax.set_title(title)
    ax.set_xlabel("commanded step |d| [counts]")
    ax.set_ylabel("mean settling time [s]")
    ax.set_xlim(0, 4000)
    ax.grid(True, alpha=0.3)
    return fig, ax


def plot_study(results: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """Write every per-method and per-tolerance figure; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    methods = list(dict.fromkeys(r["method"] for r in results))
    tols = sorted({r["tol"] for r in results}, reverse=True)
    paths: list[Path] = []
    for m in methods:
        fig, ax = _axes(f"{METHOD_LABELS.get(m, m)}: all tolerances")
        for r in sorted((r for r in results if r["method"] == m), key=lambda r: -r["tol"]):
            _plot(ax, r, f"tol {r['tol']}")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
        paths += save_figure(fig, out_dir, f"method-{m}")
    for t in tols:
        fig, ax = _axes(f"tolerance {t} counts: all methods")
        for r in (r for r in results if r["tol"] == t):
            _plot(ax, r, METHOD_LABELS.get(r["method"], r["method"]))
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
        paths += save_figure(fig, out_dir, f"tol-{t}")
    return paths
