"""Recording: HDF5 samples + JSONL events, config and map as attributes, drops counted
when the writer falls behind (and the producer never waits)."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest
from daemon_harness import Harness

from aicd.client import RemoteError
from aicd.daemon.recorder import Recorder, RecordError
from aicd.engine.api import SAMPLE_COLUMNS


def test_recorder_writes_samples_and_events(tmp_path: Path) -> None:
    rec = Recorder(tmp_path)
    info = rec.start("run1", '{"a": 1}', '{"d_counts": [0]}')
    for i in range(10):
        rec.add_samples(np.full((1000, len(SAMPLE_COLUMNS)), float(i)))
        rec.add_event({"ev": "pulse", "p_us": float("nan"), "i": i})
    summary = rec.stop('{"end": true}')
    assert summary["samples_written"] == 10_000 and summary["samples_dropped"] == 0
    with h5py.File(info["samples_file"]) as f:
        data = f["samples"][:]
        assert data.shape == (10_000, len(SAMPLE_COLUMNS))
        assert data[-1, 0] == 9.0
        assert json.loads(f.attrs["columns"]) == list(SAMPLE_COLUMNS)
        assert json.loads(f.attrs["config"]) == {"a": 1}
        assert json.loads(f.attrs["map_start"]) == {"d_counts": [0]}
        assert json.loads(f.attrs["map_end"]) == {"end": True}
        assert f.attrs["samples_dropped"] == 0
    lines = Path(info["events_file"]).read_text().splitlines()
    assert [json.loads(x)["i"] for x in lines] == list(range(10))
    assert json.loads(lines[0])["p_us"] is None  # NaN never reaches a file


def test_full_queue_drops_and_counts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    gate = threading.Event()
    real = Recorder._writer

    def stuck(self: Recorder) -> None:
        gate.wait(30)  # a disk that does not keep up
        real(self)

    monkeypatch.setattr(Recorder, "_writer", stuck)
    rec = Recorder(tmp_path, queue_chunks=4)
    rec.start(None, "{}", "null", events=False)
    for _ in range(50):
        rec.add_samples(np.zeros((100, len(SAMPLE_COLUMNS))))  # returns at once
    assert rec.samples_dropped == 100 * (50 - 4)
    assert rec.status()["samples_dropped"] == rec.samples_dropped
    gate.set()
    summary = rec.stop("null")
    assert summary["samples_written"] == 400 and summary["samples_dropped"] == 4600
    with h5py.File(summary["samples_file"]) as f:
        assert f.attrs["samples_dropped"] == 4600


def test_recorder_refusals(tmp_path: Path) -> None:
    rec = Recorder(tmp_path)
    with pytest.raises(RecordError):
        rec.stop("null")
    with pytest.raises(RecordError):
        rec.start("../escape", "{}", "null")
    with pytest.raises(RecordError):
        rec.start("x", "{}", "null", samples=False, events=False)
    rec.start("x", "{}", "null")
    with pytest.raises(RecordError):
        rec.start("y", "{}", "null")  # one at a time
    rec.stop("null")
    with pytest.raises(RecordError):
        rec.start("x", "{}", "null")  # never overwrites


def test_record_over_the_socket(daemon: Harness) -> None:
    info = daemon.call("record.start", {"name": "sock1"})
    daemon.call("move", {"reference": 1234})
    assert daemon.call("status")["recording"]["active"] is True
    summary = daemon.call("record.stop")
    assert summary["samples_written"] > 0 and summary["events_written"] > 0
    with h5py.File(info["samples_file"]) as f:
        assert f["samples"].shape[0] == summary["samples_written"]
        assert json.loads(f.attrs["config"])["driver"]["name"] == "fake"
        assert json.loads(f.attrs["map_end"])["format"] == "aicd.aicmap"
    kinds = {json.loads(x)["ev"] for x in Path(info["events_file"]).read_text().splitlines()}
    assert {"pulse", "done"} <= kinds
    with pytest.raises(RemoteError) as exc:
        daemon.call("record.stop")
    assert exc.value.code == -32009
