"""The new laws in the engine (virtual time, the ecp220 preset): built from the config
through the registry, cold-started by ``law.train``, references met at tolerance 0 (the
hybrid: PID then pulses), the state published and given back to a fresh engine (what a
restart does), a bad state refused naming its field; and the hybrid's sweep."""

from __future__ import annotations

from typing import Any

import pytest

from aicd.config import AicdConfig
from aicd.engine.link import LocalEngineLink


def _link(method: str) -> LocalEngineLink:
    cfg = AicdConfig.model_validate(
        {
            "driver": {
                "name": "sim",
                "params": {"preset": "ecp220", "seed": 3, "clock": "virtual"},
            },
            "engine": {"watchdog_ms": 0, "hold_max": 0.6},
            "controller": {"method": method, "n_max": 200},
        }
    )
    link = LocalEngineLink(cfg, samples=False)
    link.start()
    return link


def _run(link: LocalEngineLink, cmd: dict[str, Any]) -> list[dict[str, Any]]:
    link.post(cmd)
    link.run()
    return [e for e in link.poll_events(1_000_000) if e.get("cmd_id") == cmd["id"] or
            e.get("ev") == "law_state"]  # fmt: skip


@pytest.mark.parametrize(
    ("method", "field"),
    [("hybrid", "map"), ("aic-pos", "maps"), ("aic-brake", "beta"), ("aic-mixed", "holds")],
)
def test_trained_moved_and_the_state_survives_a_new_engine(method: str, field: str) -> None:
    link = _link(method)
    try:
        evs = _run(link, {"cmd": "law.train", "id": "t", "method": method})
        (done,) = [e for e in evs if e["ev"] == "done"]
        assert done["met"] and done["reason"].startswith("trained")
        states = [e for e in evs if e["ev"] == "law_state" and e["method"] == method]
        assert states and states[-1]["state"]["law"] == method
        fingerprint = states[-1]["fingerprint"]
        assert fingerprint.startswith(f"{method}/state-v") and "/d_grid=" in fingerprint
        moves = []
        for k, r in enumerate((3000, 2980, -1500)):
            evs = _run(link, {"cmd": "move", "id": f"m{k}", "reference": r, "tolerance": 0,
                              "method": method})  # fmt: skip
            moves.append(evs)
        for evs, r in zip(moves, (3000, 2980, -1500), strict=True):
            (done,) = [e for e in evs if e["ev"] == "done"]
            assert done["met"] and done["y"] == r, done
            assert [e["ev"] for e in evs].count("handover") == (method == "hybrid")
        learned = [e for e in moves[-1] if e["ev"] == "law_state"][-1]["state"]
        pulses = [e for evs in moves for e in evs if e["ev"] == "pulse"]
        if method == "aic-brake":  # the long moves ran as plans: a brake, and what it did
            plans = [e for e in pulses if "brake" in e]
            assert plans and all("reversal_counts" in e["outcome"] for e in plans)
            assert any(e["brake"]["brake_us"] != 0.0 for e in plans)
            assert sum(map(sum, learned["events"])) >= 1
        if method == "aic-mixed":  # the hold learned from the rests
            assert learned["holds"] and learned["hold_updates"] == len(pulses)
    finally:
        link.stop()
    fresh = _link(method)
    try:
        evs = _run(fresh, {"cmd": "law.set_state", "id": "s", "method": method,
                           "fingerprint": fingerprint, "state": learned})  # fmt: skip
        assert not [e for e in evs if e["ev"] == "error"], evs
        assert [e for e in evs if e["ev"] == "law_state"][-1]["state"] == learned
        evs = _run(fresh, {"cmd": "move", "id": "m", "reference": 500, "tolerance": 0,
                           "method": method})  # fmt: skip
        (done,) = [e for e in evs if e["ev"] == "done"]
        assert done["met"] and done["y"] == 500  # no training needed: the map came back
        bad = _run(fresh, {"cmd": "law.set_state", "id": "b", "method": method,
                           "fingerprint": fingerprint, "state": {**learned, field: 3}})  # fmt: skip
        (err,) = [e for e in bad if e["ev"] == "error"]
        assert f"state field '{field}'" in err["message"]
    finally:
        fresh.stop()


def test_the_sweep_prints_one_row_per_band_and_the_two_references() -> None:
    import argparse

    from aicd.bench import hybrid_sweep

    parser = argparse.ArgumentParser()
    hybrid_sweep.add_arguments(parser)
    args = parser.parse_args(["--references", "3", "--bands", "0,10", "--tolerances", "10"])
    rows = hybrid_sweep.sweep(args)
    assert [(r["method"], r["band_counts"]) for r in rows] == [
        ("pid", None), ("aic", None), ("hybrid", 0.0), ("hybrid", 10.0),
    ]  # fmt: skip
    assert all(r["references"] == 3 and r["tol"] == 10 for r in rows)
    best = min(rows[0]["mean_s"], rows[1]["mean_s"])
    assert rows[3]["vs_best_of_pid_aic"] == rows[3]["mean_s"] / best
    lines = hybrid_sweep.table(rows).splitlines()
    assert len(lines) == 6 and lines[5].startswith("| 10 | hybrid | 10 | 20 |")


def test_aicd_laws_lists_the_four_with_kind_section_and_params() -> None:
    import json
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "aicd.cli.aicd_main", "laws", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True)
    laws = {law["name"]: law for law in json.loads(proc.stdout)["laws"]}
    expect = {"hybrid": "hybrid", "aic-pos": "trainable", "aic-brake": "trainable",
              "aic-mixed": "trainable"}  # fmt: skip
    for name, kind in expect.items():
        law = laws[name]
        assert (law["kind"], law["section"], law["distribution"]) == (
            kind, f"controller.laws.{name}", "aicd",
        )  # fmt: skip
    assert laws["hybrid"]["params"]["band_counts"]["default"] == 10.0
    assert laws["aic-pos"]["params"]["n_bins"]["default"] == 16
    assert laws["aic-brake"]["params"]["reversal_tol_counts"]["default"] == 2.0
    assert laws["aic-mixed"]["params"]["hold_bin_counts"]["default"] == 1000.0
