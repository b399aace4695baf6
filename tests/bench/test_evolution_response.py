"""The evolution and response experiments, in virtual time (deterministic)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from aicd.bench.evolution import TEN_POINT_GRID, TRAJECTORY, plot, run_method
from aicd.bench.response import plot as plot_response
from aicd.bench.response import record_step


def test_evolution_records_one_parameter_vector_per_learning_pulse(tmp_path: Path) -> None:
    aic = run_method("aic", "ecp220", seed=1)
    stri = run_method("yt-output", "ecp220", seed=1)
    assert aic["met"] == len(TRAJECTORY) and stri["met"] == len(TRAJECTORY)
    assert aic["training_pulses"] == 10
    assert len(aic["history_d_over_p2"]) == aic["pulses"]  # every pulse was learned from
    assert all(len(v) == len(TEN_POINT_GRID) for v in aic["history_d_over_p2"])
    # d/p² keeps the sign of d (a monotone map through the origin)
    for v in aic["history_d_over_p2"]:
        assert all(
            math.copysign(1, x) == math.copysign(1, d)
            for x, d in zip(v, TEN_POINT_GRID, strict=True)
        )
    assert [len(v) for v in stri["history_d_over_p2"]] == [1] * stri["pulses"]
    paths = plot({"aic": aic, "yt-output": stri}, tmp_path)
    assert sorted(p.name for p in paths) == [
        "evolution-aic.png", "evolution-aic.svg", "evolution-yt-output.png",
        "evolution-yt-output.svg",
    ]  # fmt: skip


def test_response_has_the_samples_of_the_move_and_marks_its_settle(tmp_path: Path) -> None:
    args = argparse.Namespace(
        method="aic", step=300, tol=0, start=0, preset="ecp220", seed=3, out=str(tmp_path)
    )
    done, samples, pulses = record_step(args)
    assert done["met"] and done["y"] == 300 and len(pulses) == done["pulses"] >= 1
    t = samples[:, 0] - done["t0_s"]
    assert samples.shape[1] == 6
    settle = float(done["settling_s"])
    after = samples[t >= settle - 1e-9]
    assert after.size and (after[:, 1] == 300).all()  # inside the band from then on
    assert (abs(samples[:, 4]) <= 1.0).all()
    assert {p.suffix for p in plot_response(done, samples, pulses, args)} == {".png", ".svg"}


def test_evolution_over_plant_seeds_reports_mean_and_sd(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from aicd.bench.evolution import run, spread

    assert spread([3.0]) == {"mean": 3.0, "sd": 0.0}
    assert spread([2.0, 4.0]) == {"mean": 3.0, "sd": math.sqrt(2.0)}
    ns = argparse.Namespace(
        preset="ecp220", seed=1, methods="aic", out=str(tmp_path), json=True, seeds=2,
        training="source", trajectory=None,
    )  # fmt: skip
    assert run(ns) == 0
    doc = json.loads(capsys.readouterr().out)
    per_seed = [r["pulses"] for r in doc["per_seed"]["aic"]]
    assert len(per_seed) == 2 and doc["stats"]["aic"]["seeds"] == [1, 2]
    assert doc["stats"]["aic"]["pulses"] == spread(per_seed)
    assert doc["stats"]["aic"]["training_pulses"]["mean"] == 10
