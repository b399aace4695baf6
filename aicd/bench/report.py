"""The study's one-page HTML report: headline table, per-method summary, the figures.

Headline: AIC's mean settling time as a fraction of the Yang & Tomizuka average (the
mean of the three Y&T methods' mean settling times), per tolerance, for steps below and
above 2000 counts, with every unsettled reference booked at the time it was abandoned
(:func:`aicd.bench.settling.booked_s`). Fractions below 1 mean AIC settles faster.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from aicd.bench.settling import SettleRecord, mean_in_range

YT_METHODS = ("yt-output", "yt-input", "yt-mrac")


def headline(
    records: Mapping[tuple[str, int], Sequence[SettleRecord]], tols: Sequence[int]
) -> list[dict[str, Any]]:
    """Per tolerance: AIC / mean(Y&T) for |d| < 2000 and 2000 <= |d| (up to 1e9)."""
    rows = []
    for tol in tols:
        row: dict[str, Any] = {"tol": tol}
        for key, lo, hi in (("below_2000", 0.0, 2000.0), ("above_2000", 2000.0, 1e9)):
            aic = mean_in_range(records.get(("aic", tol), ()), lo, hi, booked=True)
            yts = [
                mean_in_range(records.get((m, tol), ()), lo, hi, booked=True) for m in YT_METHODS
            ]
            yts = [v for v in yts if math.isfinite(v)]
            yt = sum(yts) / len(yts) if yts else math.nan
            row[key] = aic / yt if math.isfinite(aic) and yt > 0 else math.nan
            row[f"{key}_aic_s"] = aic
            row[f"{key}_yt_s"] = yt
        rows.append(row)
    return rows


def _f(v: float, fmt: str = "{:.3f}") -> str:
    return fmt.format(v) if isinstance(v, int | float) and math.isfinite(v) else "—"


def write_report(
    out_dir: Path,
    summary: Mapping[str, Any],
    headline_rows: Sequence[Mapping[str, Any]],
    figures: Sequence[Path],
) -> Path:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>aicd settling-time study</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;"
        "text-align:right}img{max-width:49%}</style></head><body>",
        "<h1>Settling-time study (chapter 5.4), simulated plant</h1>",
        f"<p>preset <b>{html.escape(str(summary['preset']))}</b>, seed {summary['seed']}, "
        f"wall time {summary['wall_s']:.0f} s.</p>",
        "<h2>AIC mean settling time as a fraction of the Yang &amp; Tomizuka average</h2>",
        "<table><tr><th>tol [counts]</th><th>|d| &lt; 2000</th><th>AIC [s]</th>"
        "<th>Y&amp;T [s]</th><th>|d| ≥ 2000</th><th>AIC [s]</th><th>Y&amp;T [s]</th></tr>",
    ]
    for r in headline_rows:
        parts.append(
            f"<tr><td>{r['tol']}</td><td>{_f(r['below_2000'])}</td>"
            f"<td>{_f(r['below_2000_aic_s'])}</td><td>{_f(r['below_2000_yt_s'])}</td>"
            f"<td>{_f(r['above_2000'])}</td><td>{_f(r['above_2000_aic_s'])}</td>"
            f"<td>{_f(r['above_2000_yt_s'])}</td></tr>"
        )
    parts.append(
        "</table><h2>All methods</h2><table><tr><th>method</th><th>tol</th>"
        "<th>settles</th><th>unsettled</th><th>mean booked [s]</th>"
        "<th>mean over settled [s]</th><th>mean pulses</th></tr>"
    )
    for r in summary["results"]:
        parts.append(
            f"<tr><td>{html.escape(r['method'])}</td><td>{r['tol']}</td><td>{r['settles']}</td>"
            f"<td>{r['unsettled']}</td><td>{_f(r['mean_booked_s'])}</td>"
            f"<td>{_f(r['mean_settling_s'])}</td>"
            f"<td>{_f(r['mean_pulses'], '{:.2f}')}</td></tr>"
        )
    parts.append("</table><h2>Figures</h2>")
    for fig in figures:
        if fig.suffix == ".png":
            parts.append(f"<img src='{html.escape(fig.name)}' alt='{html.escape(fig.stem)}'>")
    parts.append("</body></html>")
    path = out_dir / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
