"""The study's limit row, unsettled check and learning curve (aicd.bench.study_limit): the
math on hand-made records, then ``aicbench study --paired`` with ``oracle`` on the real
engine and plant in virtual time (deterministic, a few references)."""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import pytest

from aicd.bench import study
from aicd.bench.settling import SettleRecord
from aicd.bench.study_limit import learning_curve, limit_rows, unsettled_check


def rec(
    method: str, i: int, step: int, s: float, met: bool = True, pulses: int = 1, gave_up: float = 9
) -> SettleRecord:
    return SettleRecord(
        method, 0, i, 0, step, step, met, s if met else math.nan, pulses, s if met else gave_up
    )


ORACLE = [rec("oracle", 0, 500, 0.1), rec("oracle", 1, 3000, 0.2), rec("oracle", 2, 100, 0.1)]
AIC = [
    rec("aic", 0, 500, 0.4, pulses=4),
    rec("aic", 1, 3000, 0.4, pulses=2),
    rec("aic", 2, 100, 0.0, met=False, pulses=200, gave_up=2.0),
]


def test_limit_row_books_the_unsettled_and_splits_by_step() -> None:
    rows = limit_rows({("oracle", 0): ORACLE, ("aic", 0): AIC}, ["aic", "oracle"], [0, 1])
    assert len(rows) == 1  # tol 1 has no oracle job: no row
    (row,) = rows
    assert row["n"] == 3 and row["method_unsettled"] == 1 and row["oracle_unsettled"] == 0
    # booked: the unsettled third reference counts at the 2.0 s it was abandoned
    assert row["method_booked_s"] == pytest.approx((0.4 + 0.4 + 2.0) / 3)
    assert row["booked_ratio"] == pytest.approx(2.8 / 0.4)
    assert row["pulses_ratio"] == pytest.approx((4 + 2 + 200) / 3)
    assert row["both_settled"] == 2 and row["settled_ratio"] == pytest.approx(0.8 / 0.3)
    below, above = row["bins"]["below 2000"], row["bins"]["2000 and above"]
    assert below["n"] == 2 and below["booked_ratio"] == pytest.approx(2.4 / 0.2)
    assert above["n"] == 1 and above["booked_ratio"] == pytest.approx(2.0)
    assert row["bins"]["0-250"]["n"] == 1 and row["bins"]["4000 and above"]["n"] == 0
    assert math.isnan(row["bins"]["4000 and above"]["booked_ratio"])


def test_the_transient_is_left_out_and_a_law_of_no_pulses_has_no_pulse_ratio() -> None:
    pid = [rec("pid", i, r.step_counts, 0.3, pulses=0) for i, r in enumerate(ORACLE)]
    (row,) = limit_rows({("oracle", 0): ORACLE, ("pid", 0): pid}, ["pid"], [0], transient=1)
    assert row["n"] == 2 and row["booked_ratio"] == pytest.approx(0.6 / 0.3)
    assert math.isnan(row["pulses_ratio"])


def test_an_unpaired_study_is_refused_naming_both_methods() -> None:
    shifted = [rec("aic", i, r.reference + 1, 0.4) for i, r in enumerate(ORACLE)]
    with pytest.raises(ValueError, match="aic and oracle at tol 0 ran different trajectories"):
        limit_rows({("oracle", 0): ORACLE, ("aic", 0): shifted}, ["aic"], [0])
    with pytest.raises(ValueError, match="need a paired study"):
        unsettled_check({("aic", 0): AIC, ("x", 0): shifted}, ["aic", "x"], [0])


def test_unsettled_check_counts_what_aic_settled_and_the_method_did_not() -> None:
    other = [
        rec("x", 0, 500, 0.0, met=False),
        rec("x", 1, 3000, 0.0, met=False),
        rec("x", 2, 100, 0.3),
    ]
    (row,) = unsettled_check({("aic", 0): AIC, ("x", 0): other}, ["aic", "x"], [0])
    assert (row["aic_settled_not_method"], row["method_settled_not_aic"]) == (2, 1)
    assert [x["index"] for x in row["first"]] == [0, 1]
    (row,) = unsettled_check({("aic", 0): AIC, ("x", 0): other}, ["aic", "x"], [0], transient=1)
    assert (row["n"], row["aic_settled_not_method"]) == (2, 1)


def test_learning_curve_blocks_and_refuses_a_bad_block() -> None:
    assert learning_curve(AIC, 2) == pytest.approx([0.4, 2.0])
    assert learning_curve(AIC, 10) == pytest.approx([2.8 / 3])
    with pytest.raises(ValueError, match="block 0: expected >= 1"):
        learning_curve(AIC, 0)


def _args(out: Path, **kw: object) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    study.add_arguments(parser)
    args = parser.parse_args(["--out", str(out), "--jobs", "1", "--no-plots"])
    for k, v in kw.items():
        setattr(args, k, v)
    return args


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"methods": "aic,oracle", "paired": False}, "oracle needs --paired"),
        ({"methods": "aic", "settles": 3, "transient": 3}, "--transient 3: expected 0 <= N < "),
        ({"methods": "aic", "transient": -1}, "--transient -1"),
        ({"methods": "aic", "curve_block": 0}, "--curve-block 0: expected >= 1"),
        ({"methods": "aic,orakel"}, "unknown method(s) ['orakel']"),
    ],
)
def test_bad_study_arguments_are_refused_before_anything_runs(
    tmp_path: Path, kw: dict[str, object], message: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        study.run(_args(tmp_path / "out", **kw))
    assert message in str(exc.value)
    assert not (tmp_path / "out").exists()


def _raw(out: Path, method: str, tol: int) -> list[dict[str, str]]:
    with (out / "raw" / f"{method}_tol{tol}.csv").open() as fh:
        return list(csv.DictReader(fh))


def _booked(row: dict[str, str]) -> float:
    if row["met"] == "True":
        return float(row["settling_s"])
    return 2.0 if row["method"] == "pid" else float(row["duration_s"])


@pytest.mark.slow
def test_study_with_the_oracle_prints_and_writes_the_limit_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    args = _args(
        out, methods="aic,pid,oracle", settles=4, tolerances="2", paired=True,
        transient=1, curve_block=2, no_plots=False,
    )  # fmt: skip
    assert study.run(args) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["transient"] == 1
    assert "every mean below is over references 1..3 of each run (--transient 1" in text
    (aic,) = [r for r in summary["results"] if r["method"] == "aic"]
    assert aic["settles"] + aic["unsettled"] == 3  # the transient's reference left out
    oracle = _raw(out, "oracle", 2)
    assert [r["reference"] for r in oracle] == [r["reference"] for r in _raw(out, "aic", 2)]
    by_method = {r["method"]: r for r in summary["limit"]}
    assert set(by_method) == {"aic", "pid"}
    for m, row in by_method.items():
        mine = [_booked(r) for r in _raw(out, m, 2)][1:]  # the transient left out
        theirs = [_booked(r) for r in oracle][1:]
        assert row["n"] == 3
        assert row["booked_ratio"] == pytest.approx(sum(mine) / sum(theirs))
        assert f"limit {m:>10} tol  2 (references 1 on, n 3)" in text
    assert all(int(r["pulses"]) == 1 for r in oracle if r["met"] == "True")  # one pulse each
    checks = {r["method"]: r for r in summary["unsettled_vs_aic"]}
    assert set(checks) == {"pid", "oracle"}
    assert "references AIC settled that oracle did not" in text
    (curve,) = [c for c in summary["learning_curves"] if c["method"] == "aic"]
    assert curve["learns"] and len(curve["booked_s"]) == 2  # 4 references, blocks of 2
    assert "curve        aic tol  2 (booked mean s per 2 references)" in text
    assert not next(c for c in summary["learning_curves"] if c["method"] == "pid")["learns"]
    report = (out / "report.html").read_text()
    assert "The limit row" in report and "References AIC settled" in report
