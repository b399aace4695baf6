"""The study's machinery independent of the plant: trajectories, bins, jobs, report."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from aicd.bench.jobs import JobSpec, job_seed, plan_jobs, run_jobs
from aicd.bench.plots import plot_study
from aicd.bench.report import headline, write_report
from aicd.bench.settling import (
    N_BINS,
    SettleRecord,
    bins_for,
    read_records,
    summarise,
    t95,
    write_records,
)
from aicd.bench.trajectory import random_references


def rec(step: int, t: float, met: bool = True, method: str = "aic", tol: int = 1) -> SettleRecord:
    return SettleRecord(method, tol, 0, 0, step, step, met, t if met else math.nan, 2, t)


def test_references_are_seeded_uniform_and_in_range() -> None:
    a = random_references(5000, seed=3)
    assert np.array_equal(a, random_references(5000, seed=3))
    assert not np.array_equal(a, random_references(5000, seed=4))
    assert a.min() >= -8000 and a.max() <= 8000 and len(a) == 5001
    steps = np.abs(np.diff(a))
    # uniform r on [-8000, 8000]: |d| < 16000/3 with probability 5/9
    assert 0.5 < np.mean(steps < 16000 / 3) < 0.61
    with pytest.raises(ValueError, match="length must be >= 1"):
        random_references(0, seed=1)


def test_bins_edges_counts_means_and_band() -> None:
    records = [rec(10, 0.1), rec(20, 0.3), rec(-50, 0.2), rec(4000, 1.0), rec(5000, 9.0)]
    records.append(rec(30, 0.0, met=False))
    bins = bins_for(records)
    assert len(bins) == N_BINS
    assert bins[0]["lo"] == 0 and bins[-1]["hi"] == 4000
    assert bins[0]["n"] == 3 and bins[0]["mean_s"] == pytest.approx(0.2)
    sd = np.std([0.1, 0.3, 0.2], ddof=1)
    assert bins[0]["ci95_s"] == pytest.approx(t95(2) * sd / math.sqrt(3))
    assert bins[-1]["n"] == 1 and bins[-1]["mean_s"] == 1.0  # 4000 falls in the last bin
    assert sum(b["n"] for b in bins) == 4  # 5000 is outside the binned range
    s = summarise("aic", 1, records)
    assert s["settles"] == 5 and s["unsettled"] == 1
    assert s["mean_settling_s"] == pytest.approx(np.mean([0.1, 0.3, 0.2, 1.0, 9.0]))


def test_records_round_trip(tmp_path: Path) -> None:
    records = [rec(10, 0.1), rec(-20, 0.0, met=False)]
    path = tmp_path / "r.csv"
    write_records(path, records)
    back = read_records(path)
    assert back[0] == records[0]
    assert back[1].met is False and math.isnan(back[1].settling_s)


def test_plan_is_a_seeded_permutation_and_job_seeds_do_not_depend_on_order() -> None:
    a = plan_jobs("p", ["aic", "pid"], [1, 0], 10, seed=5)
    b = plan_jobs("p", ["aic", "pid"], [1, 0], 10, seed=5)
    assert a == b and len(a) == 4
    assert {(j.method, j.tol) for j in a} == {("aic", 1), ("aic", 0), ("pid", 1), ("pid", 0)}
    assert all(j.seed == job_seed(5, j.method, j.tol) for j in a)


def _fake_job(spec: JobSpec, progress: Callable[[int], None]) -> list[SettleRecord]:
    rng = np.random.default_rng(spec.seed)
    out = []
    for _ in range(spec.settles):
        step = int(rng.integers(-4000, 4000))
        out.append(rec(step, abs(step) / 10000, method=spec.method, tol=spec.tol))
        progress(1)
    return out


def test_run_jobs_is_resumable_and_worker_count_independent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # spawned workers unpickle _fake_job by module name: let them import this file however
    # pytest was started (``pytest`` alone does not put the repository on sys.path)
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[2]))
    jobs = plan_jobs("p", ["aic", "pid"], [1, 0], 20, seed=2)
    one = run_jobs(jobs, tmp_path / "a", _fake_job, workers=1)
    two = run_jobs(jobs, tmp_path / "b", _fake_job, workers=2)
    assert one == two
    # an interrupted study: drop one finished job, keep another's file as it was
    (tmp_path / "a" / f"{jobs[0].stem}.csv").unlink()
    kept = tmp_path / "a" / f"{jobs[1].stem}.csv"
    before = kept.stat().st_mtime_ns
    again = run_jobs(jobs, tmp_path / "a", _fake_job, workers=1)
    assert again == one
    assert kept.stat().st_mtime_ns == before  # not re-run


def test_headline_and_report(tmp_path: Path) -> None:
    records = {
        ("aic", 1): [rec(100, 0.1), rec(3000, 0.3)],
        ("yt-output", 1): [rec(100, 0.2, method="yt-output"), rec(3000, 0.6, method="yt-output")],
        ("yt-input", 1): [rec(100, 0.2, method="yt-input")],
        ("yt-mrac", 1): [rec(100, 0.2, method="yt-mrac")],
    }
    [row] = headline(records, [1])
    assert row["below_2000"] == pytest.approx(0.5)
    assert row["above_2000"] == pytest.approx(0.5)
    results = [summarise(m, t, r) for (m, t), r in records.items()]
    figs = plot_study(results, tmp_path)
    assert {p.suffix for p in figs} == {".png", ".svg"}
    assert all(p.stat().st_size > 1000 for p in figs)
    report = write_report(
        tmp_path, {"preset": "p", "seed": 1, "wall_s": 1.0, "results": results}, [row], figs
    )
    text = report.read_text()
    assert "0.500" in text and "method-aic.png" in text


def test_paired_plan_shares_trajectory_and_plant_per_tolerance() -> None:
    jobs = plan_jobs("p", ["aic", "aic-log", "pid"], [1, 0], 10, seed=5, paired=True)
    by_tol: dict[int, set[int]] = {}
    for j in jobs:
        by_tol.setdefault(j.tol, set()).add(j.seed)
    assert all(len(seeds) == 1 for seeds in by_tol.values())
    assert by_tol[1] != by_tol[0]
    unpaired = plan_jobs("p", ["aic", "aic-log"], [1], 10, seed=5)
    assert len({j.seed for j in unpaired}) == 2


def test_paired_difference_over_references_both_met() -> None:
    from aicd.bench.settling import paired_difference

    base = [rec(10, 0.2), rec(20, 0.4), rec(30, 0.6), rec(40, 0.0, met=False)]
    other = [rec(10, 0.1), rec(20, 0.2), rec(30, 0.6), rec(40, 0.5)]
    d = paired_difference(base, other)
    assert d["n"] == 3
    assert d["mean_s"] == pytest.approx(-0.1)
    assert d["se_s"] == pytest.approx(np.std([-0.1, -0.2, 0.0], ddof=1) / math.sqrt(3))
    with pytest.raises(ValueError, match="same trajectory"):
        paired_difference(base, other[::-1])


def test_unsettled_moves_are_booked_when_abandoned_and_pid_at_two_seconds() -> None:
    from aicd.bench.settling import PID_BOOK_S, booked_s, mean_in_range, paired_difference

    # rec(step, t, met): an unmet record's duration_s (the time spent on it) is t
    laws = [rec(100, 0.2), rec(200, 0.4), rec(300, 5.5, met=False)]
    s = summarise("aic", 1, laws)
    assert s["settles"] == 2 and s["unsettled"] == 1
    assert s["mean_settling_s"] == pytest.approx(0.3)  # settled moves only
    assert s["mean_booked_s"] == pytest.approx((0.2 + 0.4 + 5.5) / 3)  # abandoned at 5.5 s
    pid = [rec(100, 0.3, method="pid"), rec(200, 2.0004, met=False, method="pid")]
    assert booked_s(pid[1]) == PID_BOOK_S == 2.0
    assert summarise("pid", 1, pid)["mean_booked_s"] == pytest.approx(1.15)
    assert mean_in_range(laws, 0, 1000, booked=True) == pytest.approx(6.1 / 3)
    assert mean_in_range(laws, 0, 1000) == pytest.approx(0.3)
    other = [rec(100, 0.1), rec(200, 0.3), rec(300, 0.5)]
    d = paired_difference(laws, other)
    assert d["n"] == 2 and d["booked_n"] == 3
    assert d["booked_mean_s"] == pytest.approx((-0.1 - 0.1 - 5.0) / 3)
