"""The engine's command-line pieces: ``aicd demo``, ``aicd safe-stop``, ``aicbench loop``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aicd.bench.edge_probe import summarise as summarise_edges
from aicd.bench.loop import parse_cyclictest_histogram
from aicd.cli import aicbench_main, aicd_main
from aicd.control.training_plan import MAX_EXTENSION

ROOT = Path(__file__).resolve().parents[2]
SIM = str(ROOT / "config" / "sim.yaml")


def test_demo_json(capsys: pytest.CaptureFixture[str]) -> None:
    rc = aicd_main.main(["demo", "--config", SIM, "--references", "500", "--json"])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    training = [e for e in out if e["ev"] == "pulse" and e["training"]]
    # the source's vector first; config/sim.yaml extends it (controller.aic.training)
    assert [e["p_us"] for e in training][:10] == [
        -100.0, 100.0, 1000.0, -1000.0, 1e4, -1e4, 1e5, -1e5, 1e6, -1e6,
    ]  # fmt: skip
    assert 10 < len(training) <= 10 + MAX_EXTENSION
    done = [e for e in out if e["ev"] == "done" and e.get("reference") == 500]
    assert done and done[0]["met"] is True
    assert rc == 0


def test_demo_refuses_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert aicd_main.main(["demo", "--config", SIM, "--references", "x"]) == 2
    assert aicd_main.main(["demo", "--config", "/nonexistent.yaml"]) == 2


def test_safe_stop(capsys: pytest.CaptureFixture[str]) -> None:
    assert aicd_main.main(["safe-stop", "--config", SIM]) == 0
    assert "output zeroed" in capsys.readouterr().out
    assert aicd_main.main(["safe-stop", "--config", "/nonexistent.yaml"]) == 2


CYCLIC = """# /dev/cpu/dma_latency set to 0us
000000 000000
000001 000010
000002 000080
000150 000009
# Total: 000100
# Min Latencies: 00001
# Avg Latencies: 00002
# Max Latencies: 00500
# Histogram Overflows: 00001
"""


def test_cyclictest_histogram_parsing() -> None:
    r = parse_cyclictest_histogram(CYCLIC, 100)
    assert r is not None
    assert r["p50"] == 3.0 and r["p99"] == 151.0 and r["max"] == 500.0
    assert r["late_fraction"] == pytest.approx(10 / 100)
    assert parse_cyclictest_histogram("", 100) is None


def test_loop_bench_prints_the_agreed_keys(capsys: pytest.CaptureFixture[str]) -> None:
    rc = aicbench_main.main(["loop", "--seconds", "0.5", "--json", "--no-cyclictest"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert list(doc) == [
        "rate_hz", "samples", "sched", "lateness_us", "late_fraction", "missed",
        "pulse_edge_error_us", "cyclictest_us", "edge_reference_us",
    ]  # fmt: skip
    assert list(doc["lateness_us"]) == ["p50", "p99", "p999", "max"]
    assert list(doc["pulse_edge_error_us"]) == ["p50", "p99", "max", "late_5us_fraction"]
    assert 0.0 <= doc["pulse_edge_error_us"]["late_5us_fraction"] <= 1.0
    assert doc["rate_hz"] == 10_000 and doc["samples"] > 0 and doc["cyclictest_us"] is None
    ref = doc["edge_reference_us"]
    assert list(ref) == ["edges", "p50", "p99", "max", "late_5us_fraction"]
    assert ref["edges"] >= 10  # 0.5 s: 100 edges, fewer where a loaded host skips deadlines


def test_loop_bench_edge_phase_ab_splits_the_pulses(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["loop", "--seconds", "0.6", "--json", "--no-cyclictest", "--no-edge-probe"]
    rc = aicbench_main.main([*argv, "--edge-phase-ab"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    ab = doc["edge_phase_ab"]
    assert set(ab) == {"placed", "unplaced"}
    assert ab["placed"]["edges"] >= 1 and ab["unplaced"]["edges"] >= 1
    n = doc["pulse_edge_error_us"]
    assert n["p50"] is not None


def test_edge_probe_summary_math() -> None:
    errors_ns = np.array([100] * 90 + [4_999] * 5 + [5_000] * 4 + [80_000], dtype=np.int64)
    s = summarise_edges(errors_ns)
    assert s["edges"] == 100
    assert s["p50"] == pytest.approx(0.2)  # 100 ns lands in the bin [100, 200) ns
    assert s["p99"] == pytest.approx(5.1)  # the 99th of 100 is a 5 000 ns edge
    assert s["max"] == pytest.approx(80.0)
    assert s["late_5us_fraction"] == pytest.approx(0.05)
    assert summarise_edges(np.zeros(0, dtype=np.int64))["edges"] == 0
