"""The study's limit row, its unsettled check and its learning curves (``aicbench study``).

All three need a paired study (``--paired``: every method ran the same plant seed and
trajectory at a tolerance), so reference ``i`` of one method is reference ``i`` of every
other; a study that is not paired is refused (:class:`ValueError` naming both methods).

* **Limit row** (:func:`limit_rows`): every method against ``oracle``
  (aicd.bench.oracle_job: the fastest single pulse that lands in the band, found on a
  clone of the engine and plant) per tolerance, over the references after the
  transient (``index >= transient``), overall and per step-size bin of the commanded
  step ``|d| = |r_n - y_{n-1}|`` [counts] of the oracle's run (:data:`STEP_BINS`: below
  2000 / 2000 and above, then five finer bins). Each block gives, for the method and
  for the oracle, the booked mean settling time [s] (an unsettled reference booked at
  the time it was abandoned, :func:`aicd.bench.settling.booked_s`) and the mean pulses
  per reference, and the ratios ``booked_ratio = method_booked_s / oracle_booked_s``
  and ``pulses_ratio = method_pulses / oracle_pulses`` (NaN for a law of no pulses,
  PID); ``settled_ratio`` is the ratio of the plain means over the references both
  settled (``both_settled`` of them).
* **Unsettled check** (:func:`unsettled_check`): per method and tolerance, how many
  references after the transient ``aic`` settled that the method did not (and the
  other way round), with the first few of those references.
* **Learning curve** (:func:`learning_curve`): the booked mean settling time [s] per
  block of ``block`` consecutive references from the first (the transient included),
  so a law that learns shows its transient and where it ends.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from aicd.bench.jobs import JobSpec
from aicd.bench.settling import SettleRecord, booked_s

ORACLE = "oracle"
BASE = "aic"
#: (name, lo, hi): ``lo <= |d| < hi`` [counts]; the first two are the issue's split
STEP_BINS: tuple[tuple[str, float, float], ...] = (
    ("below 2000", 0.0, 2000.0),
    ("2000 and above", 2000.0, math.inf),
    ("0-250", 0.0, 250.0),
    ("250-1000", 250.0, 1000.0),
    ("1000-2000", 1000.0, 2000.0),
    ("2000-4000", 2000.0, 4000.0),
    ("4000 and above", 4000.0, math.inf),
)
#: references listed per method and tolerance by the unsettled check
LIST_FIRST = 5

Records = Mapping[tuple[str, int], Sequence[SettleRecord]]


def run_any_job(spec: JobSpec, progress: Callable[[int], None]) -> list[SettleRecord]:
    """The study's job runner: the oracle's (aicd.bench.oracle_job) for ``oracle``, the
    engine's law of that name (aicd.bench.study_job) for any other method."""
    if spec.method == ORACLE:
        from aicd.bench.oracle_job import run_job as oracle_job

        return oracle_job(spec, progress)
    from aicd.bench.study_job import run_job

    return run_job(spec, progress)


def _mean(xs: Sequence[float]) -> float:
    return float(np.mean(xs)) if len(xs) else math.nan


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


def _pairs(
    records: Records, base: str, methods: Sequence[str], tols: Sequence[int], transient: int
) -> Iterator[tuple[str, int, Sequence[SettleRecord], Sequence[SettleRecord], list[int]]]:
    """(method, tol, its records, the base's records, the indices after the transient)
    for every method and tolerance both ran; ValueError if the two trajectories differ."""
    for t in tols:
        if (base, t) not in records:
            continue
        theirs = records[(base, t)]
        keep = [i for i, r in enumerate(theirs) if r.index >= transient]
        for m in methods:
            if m == base or (m, t) not in records:
                continue
            mine = records[(m, t)]
            if [r.reference for r in mine] != [r.reference for r in theirs]:
                raise ValueError(
                    f"{m} and {base} at tol {t} ran different trajectories; the limit row "
                    "and the unsettled check need a paired study (aicbench study --paired)"
                )
            yield m, t, mine, theirs, keep


def compare_block(
    method: Sequence[SettleRecord], oracle: Sequence[SettleRecord], keep: Sequence[int]
) -> dict[str, Any]:
    """One block of the limit row: the references ``keep`` (indices) of a paired pair."""
    both = [i for i in keep if method[i].met and oracle[i].met]
    m_booked = _mean([booked_s(method[i]) for i in keep])
    o_booked = _mean([booked_s(oracle[i]) for i in keep])
    m_pulses = _mean([float(method[i].pulses) for i in keep])
    o_pulses = _mean([float(oracle[i].pulses) for i in keep])
    return {
        "n": len(keep),
        "method_booked_s": m_booked,
        "oracle_booked_s": o_booked,
        "booked_ratio": _ratio(m_booked, o_booked),
        "method_pulses": m_pulses,
        "oracle_pulses": o_pulses,
        # a sample-rate law (PID) uses no pulses: no ratio, rather than a misleading 0
        "pulses_ratio": _ratio(m_pulses, o_pulses) if m_pulses > 0 else math.nan,
        "both_settled": len(both),
        "settled_ratio": _ratio(
            _mean([method[i].settling_s for i in both]), _mean([oracle[i].settling_s for i in both])
        ),
        "method_unsettled": sum(not method[i].met for i in keep),
        "oracle_unsettled": sum(not oracle[i].met for i in keep),
    }


def limit_rows(
    records: Records, methods: Sequence[str], tols: Sequence[int], transient: int = 0
) -> list[dict[str, Any]]:
    """Every method against the oracle at each tolerance the oracle ran (module doc)."""
    rows = []
    for m, t, recs, oracle, keep in _pairs(records, ORACLE, methods, tols, transient):
        bins = {
            name: compare_block(
                recs, oracle, [i for i in keep if lo <= abs(oracle[i].step_counts) < hi]
            )
            for name, lo, hi in STEP_BINS
        }
        rows.append({"method": m, "tol": t, **compare_block(recs, oracle, keep), "bins": bins})
    return rows


def unsettled_check(
    records: Records, methods: Sequence[str], tols: Sequence[int], transient: int = 0
) -> list[dict[str, Any]]:
    """Per method and tolerance: the references ``aic`` settled that it did not."""
    rows = []
    for m, t, recs, base, keep in _pairs(records, BASE, methods, tols, transient):
        lost = [i for i in keep if base[i].met and not recs[i].met]
        won = [i for i in keep if recs[i].met and not base[i].met]
        rows.append(
            {
                "method": m,
                "tol": t,
                "n": len(keep),
                "aic_settled_not_method": len(lost),
                "method_settled_not_aic": len(won),
                "first": [
                    {"index": base[i].index, "reference": base[i].reference,
                     "step_counts": recs[i].step_counts}
                    for i in lost[:LIST_FIRST]
                ],
            }
        )  # fmt: skip
    return rows


def learning_curve(records: Sequence[SettleRecord], block: int) -> list[float]:
    """Booked mean settling time [s] per ``block`` consecutive references (the last
    block may be shorter); ``block`` >= 1."""
    if block < 1:
        raise ValueError(f"learning curve: block {block}: expected >= 1 references")
    return [
        _mean([booked_s(r) for r in records[i : i + block]]) for i in range(0, len(records), block)
    ]


def after_transient(records: Sequence[SettleRecord], transient: int) -> list[SettleRecord]:
    """The references a mean counts: those after the first ``transient``."""
    return [r for r in records if r.index >= transient]


def learns(method: str) -> bool:
    """True when the law keeps a learned state (a StatefulLaw: AIC and its variants, the
    adaptive laws); its learning curve is printed. A law that cannot be built with its
    defaults here counts as not learning (its curve is still in summary.json)."""
    if method == ORACLE:
        return False
    from aicd.bench.study_job import AIC_VARIANTS
    from aicd.control import registry
    from aicd.control.config import ControllerConfig
    from aicd.control.protocols import StatefulLaw

    if method in AIC_VARIANTS:
        return True
    try:
        law = registry.build_law(method, ControllerConfig(method=method))
    except (ValueError, TypeError):
        return False
    return isinstance(law, StatefulLaw)


def _x(v: float, fmt: str = "{:.2f}x") -> str:
    return fmt.format(v) if math.isfinite(v) else "-"


def text_lines(summary: Mapping[str, Any]) -> list[str]:
    """The limit row, the unsettled check and the learning curves, as printed."""
    out: list[str] = []
    n0 = summary.get("transient", 0)
    after = f"references {n0} on" if n0 else "all references"
    for row in summary.get("limit", []):
        out.append(
            f"limit {row['method']:>10} tol {row['tol']:>2} ({after}, n {row['n']}): "
            f"booked {row['method_booked_s']:.3f} s / oracle {row['oracle_booked_s']:.3f} s = "
            f"{_x(row['booked_ratio'])}; pulses {row['method_pulses']:.2f} / "
            f"{row['oracle_pulses']:.2f} = {_x(row['pulses_ratio'])}; both settled "
            f"{row['both_settled']}: {_x(row['settled_ratio'])}"
        )
        bins = "; ".join(
            f"{name} n {b['n']} {_x(b['booked_ratio'])} ({_x(b['pulses_ratio'])} pulses)"
            for name, b in row["bins"].items()
            if b["n"]
        )
        out.append(f"      steps: {bins}")
    for row in summary.get("unsettled_vs_aic", []):
        first = ", ".join(f"r={x['reference']} (#{x['index']})" for x in row["first"])
        out.append(
            f"check {row['method']:>10} tol {row['tol']:>2}: {row['aic_settled_not_method']} of "
            f"{row['n']} references AIC settled that {row['method']} did not"
            f"{': ' + first if first else ''}; {row['method_settled_not_aic']} the other way"
        )
    block = summary.get("curve_block")
    for c in summary.get("learning_curves", []):
        if c["learns"]:
            pts = " ".join(f"{v:.3f}" for v in c["booked_s"])
            out.append(
                f"curve {c['method']:>10} tol {c['tol']:>2} (booked mean s per {block} "
                f"references): {pts}"
            )
    return out
