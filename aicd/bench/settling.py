"""Settling-time statistics of the study: per-settle records, step-size bins, summary.

Settling time of one measurement = time from applying the reference until the output
enters the tolerance band ``|r - y| <= tol`` and stays there (until the move is declared
met). A measurement that never settles (``n_max`` pulses, or PID's 2.0 s cap) is
``unsettled``. Every summary shows three figures (the source's protocol):

* ``mean_settling_s``: the mean over the settled measurements only;
* ``unsettled``: how many did not settle;
* ``mean_booked_s``: the mean over all measurements with each unsettled one booked at
  the time it was abandoned (:func:`booked_s`: the time spent on the reference until the
  engine gave up, i.e. the ``n_max``-th pulse's settle; PID at its 2.0 s cap, as the
  source booked it).

Bins: 30 equal bins of commanded step magnitude over 0-4000 counts (``|d|`` in
``[lo, hi)``; the last bin includes 4000). Each bin reports its count, mean settling
time and a 95 % confidence half-width (Student t on the bin's sample standard deviation).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

N_BINS = 30
BIN_MAX_COUNTS = 4000.0
PID_BOOK_S = 2.0  # the source booked an unsettled PID run at 2.0 s


@dataclass(frozen=True)
class SettleRecord:
    method: str
    tol: int
    index: int  # position in the job's trajectory (0-based, measured settles only)
    start_counts: int  # output when the reference was applied
    reference: int
    step_counts: int  # reference - start
    met: bool
    settling_s: float  # NaN if not met
    pulses: int  # pulses used (0 for PID)
    duration_s: float  # total time spent on this reference, incl. settle detection


RECORD_FIELDS = tuple(f.name for f in fields(SettleRecord))


def booked_s(r: SettleRecord) -> float:
    """Settling time [s], or for an unsettled measurement the time it was abandoned."""
    if r.met:
        return r.settling_s
    return PID_BOOK_S if r.method == "pid" else r.duration_s


def write_records(path: Path, records: Sequence[SettleRecord]) -> None:
    """Write a CSV of records atomically (temp + rename) so a crash never leaves half."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=RECORD_FIELDS)
        writer.writeheader()
        for rec in records:
            writer.writerow(asdict(rec))
    tmp.replace(path)


def read_records(path: Path) -> list[SettleRecord]:
    out = []
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            out.append(
                SettleRecord(
                    method=row["method"],
                    tol=int(row["tol"]),
                    index=int(row["index"]),
                    start_counts=int(row["start_counts"]),
                    reference=int(row["reference"]),
                    step_counts=int(row["step_counts"]),
                    met=row["met"] == "True",
                    settling_s=float(row["settling_s"]),
                    pulses=int(row["pulses"]),
                    duration_s=float(row["duration_s"]),
                )
            )
    return out


# two-sided 95 % Student t quantiles for small samples; the normal value beyond
_T95 = {
    1: 12.706,
    2: 4.303,
    3: 3.182,
    4: 2.776,
    5: 2.571,
    6: 2.447,
    7: 2.365,
    8: 2.306,
    9: 2.262,
    10: 2.228,
    15: 2.131,
    20: 2.086,
    30: 2.042,
    60: 2.000,
    120: 1.980,
}


def t95(dof: int) -> float:
    if dof < 1:
        return math.nan
    keys = sorted(_T95)
    for k in keys:
        if dof <= k:
            return _T95[k]
    return 1.960


def bin_edges() -> np.ndarray:
    return np.linspace(0.0, BIN_MAX_COUNTS, N_BINS + 1)


def bins_for(records: Iterable[SettleRecord]) -> list[dict[str, Any]]:
    recs = [r for r in records if r.met]
    mags = np.array([abs(r.step_counts) for r in recs], dtype=float)
    times = np.array([r.settling_s for r in recs], dtype=float)
    edges = bin_edges()
    out = []
    for i in range(N_BINS):
        lo, hi = edges[i], edges[i + 1]
        sel = (mags >= lo) & ((mags < hi) if i < N_BINS - 1 else (mags <= hi))
        n = int(sel.sum())
        mean = float(times[sel].mean()) if n else math.nan
        half = float(t95(n - 1) * times[sel].std(ddof=1) / math.sqrt(n)) if n >= 2 else math.nan
        out.append({"lo": float(lo), "hi": float(hi), "n": n, "mean_s": mean, "ci95_s": half})
    return out


def summarise(method: str, tol: int, records: Sequence[SettleRecord]) -> dict[str, Any]:
    met = [r for r in records if r.met]
    return {
        "method": method,
        "tol": tol,
        "settles": len(met),
        "unsettled": len(records) - len(met),
        "mean_settling_s": float(np.mean([r.settling_s for r in met])) if met else math.nan,
        "mean_booked_s": float(np.mean([booked_s(r) for r in records])) if records else math.nan,
        "mean_pulses": float(np.mean([r.pulses for r in records])) if records else math.nan,
        "bins": bins_for(records),
    }


def mean_in_range(
    records: Iterable[SettleRecord], lo: float, hi: float, *, booked: bool = False
) -> float:
    """Mean settling time over ``lo <= |d| < hi``: settled only, or ``booked`` (all)."""
    if booked:
        vals = [booked_s(r) for r in records if lo <= abs(r.step_counts) < hi]
    else:
        vals = [r.settling_s for r in records if r.met and lo <= abs(r.step_counts) < hi]
    return float(np.mean(vals)) if vals else math.nan


def paired_difference(
    base: Sequence[SettleRecord], other: Sequence[SettleRecord]
) -> dict[str, float]:
    """Mean of ``other - base`` settling time over references both met (a paired study).

    Both must be the same trajectory (``--paired``); returns the mean difference [s], its
    standard error, ``t`` = mean/SE and the number of pairs; ``booked_*``: the same over
    every reference with the unsettled ones booked (:func:`booked_s`).
    """
    if [r.reference for r in base] != [r.reference for r in other]:
        raise ValueError("paired_difference needs two runs of the same trajectory (--paired)")
    d = np.array(
        [o.settling_s - b.settling_s for b, o in zip(base, other, strict=True) if b.met and o.met]
    )
    db = np.array([booked_s(o) - booked_s(b) for b, o in zip(base, other, strict=True)])
    out = _mean_se("", d)
    out.update(_mean_se("booked_", db))
    return out


def _mean_se(prefix: str, d: np.ndarray) -> dict[str, float]:
    if d.size < 2:
        nan = math.nan
        return {
            f"{prefix}mean_s": nan,
            f"{prefix}se_s": nan,
            f"{prefix}t": nan,
            f"{prefix}n": d.size,
        }
    se = float(d.std(ddof=1) / math.sqrt(d.size))
    mean = float(d.mean())
    return {
        f"{prefix}mean_s": mean,
        f"{prefix}se_s": se,
        f"{prefix}t": mean / se if se > 0 else math.nan,
        f"{prefix}n": int(d.size),
    }
