"""The study's one-page HTML report: headline table, per-method summary, the limit row
(with the unsettled check and the learning curves, aicd.bench.study_limit), the figures.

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
    parts.append("</table>")
    parts.extend(limit_html(summary))
    parts.append("<h2>Figures</h2>")
    for fig in figures:
        if fig.suffix == ".png":
            parts.append(f"<img src='{html.escape(fig.name)}' alt='{html.escape(fig.stem)}'>")
    parts.append("</body></html>")
    path = out_dir / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def limit_html(summary: Mapping[str, Any]) -> list[str]:
    """The limit row (aicd.bench.study_limit), the unsettled check and the learning
    curves, when the study has them."""
    parts: list[str] = []
    rows = summary.get("limit") or []
    n0 = summary.get("transient", 0)
    if rows:
        bins = list(rows[0]["bins"])
        parts.append(
            "<h2>The limit row: each method / the oracle (booked means"
            + (f", references {n0} on" if n0 else "")
            + ")</h2><table><tr><th>method</th><th>tol</th><th>booked [s]</th>"
            "<th>oracle [s]</th><th>ratio</th><th>pulses ratio</th>"
            + "".join(f"<th>{html.escape(b)}</th>" for b in bins)
            + "</tr>"
        )
        for r in rows:
            parts.append(
                f"<tr><td>{html.escape(r['method'])}</td><td>{r['tol']}</td>"
                f"<td>{_f(r['method_booked_s'])}</td><td>{_f(r['oracle_booked_s'])}</td>"
                f"<td>{_f(r['booked_ratio'], '{:.2f}×')}</td>"
                f"<td>{_f(r['pulses_ratio'], '{:.2f}×')}</td>"
                + "".join(
                    f"<td>{_f(r['bins'][b]['booked_ratio'], '{:.2f}×')} "
                    f"(n {r['bins'][b]['n']})</td>"
                    for b in bins
                )
                + "</tr>"
            )
        parts.append("</table>")
    checks = summary.get("unsettled_vs_aic") or []
    if checks:
        parts.append(
            "<h2>References AIC settled that the method did not</h2><table><tr><th>method</th>"
            "<th>tol</th><th>AIC settled, method not</th><th>method settled, AIC not</th>"
            "<th>of</th></tr>"
        )
        for c in checks:
            parts.append(
                f"<tr><td>{html.escape(c['method'])}</td><td>{c['tol']}</td>"
                f"<td>{c['aic_settled_not_method']}</td><td>{c['method_settled_not_aic']}</td>"
                f"<td>{c['n']}</td></tr>"
            )
        parts.append("</table>")
    curves = [c for c in summary.get("learning_curves") or [] if c["learns"]]
    if curves:
        parts.append(
            f"<h2>Learning curves: booked mean [s] per {summary.get('curve_block')} "
            "references</h2><table>"
        )
        for c in curves:
            pts = "".join(f"<td>{_f(v)}</td>" for v in c["booked_s"])
            parts.append(f"<tr><th>{html.escape(c['method'])} tol {c['tol']}</th>{pts}</tr>")
        parts.append("</table>")
    return parts
