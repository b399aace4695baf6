"""Recording: HDF5 samples + JSONL events, config and map as attributes, drops counted
when the writer falls behind (and the producer never waits)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from daemon_harness import Harness, wait_for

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

    def stuck(self: Recorder, header: dict[str, str]) -> None:
        gate.wait(30)  # a disk that does not keep up
        real(self, header)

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


# --- failing soft (failure 3 of issue 11: a full disk crashed the supervisor in libhdf5) ---


def feed_until_error(rec: Recorder, rows: int = 500, limit: int = 20_000) -> int:
    """Add sample blocks until the recorder reports an error; return the rows given."""
    given = 0
    for _ in range(limit):
        rec.add_samples(np.random.default_rng(given).random((rows, len(SAMPLE_COLUMNS))))
        rec.add_event({"ev": "pulse", "n": given})
        given += rows
        if rec.status()["error"] is not None:
            return given
        time.sleep(0.002)  # about the supervisor's poll rate
    raise AssertionError("the recorder never reported an error")


def test_full_disk_stops_writing_counts_drops_and_never_crashes(tiny_tmpfs: Path) -> None:
    rec = Recorder(tiny_tmpfs)
    rec.start("fill", '{"a": 1}', "null")
    given = feed_until_error(rec)
    st = rec.status()
    assert "No space left on device" in st["error"] or "errno = 28" in st["error"]
    assert st["error_at"] is not None
    for _ in range(10):  # what comes after the error is counted, not written
        rec.add_samples(np.zeros((100, len(SAMPLE_COLUMNS))))
        rec.add_event({"ev": "late"})
    given += 1000
    summary = rec.stop("null")  # returns
    assert summary["error"] == st["error"]
    assert summary["samples_dropped"] > 0
    # every sample is accounted for: written or dropped
    assert summary["samples_written"] + summary["samples_dropped"] == given
    assert summary["events_dropped"] >= 10
    assert rec.status()["active"] is False  # and this process, which held it, lives on
    rec.dir = tiny_tmpfs.parent  # a disk with room: recording works again
    rec.start("after", "{}", "null")
    rec.add_samples(np.ones((10, len(SAMPLE_COLUMNS))))
    again = rec.stop("null")
    assert again["error"] is None and again["samples_written"] == 10
    with h5py.File(tiny_tmpfs.parent / "after.h5") as f:
        assert f["samples"].shape == (10, len(SAMPLE_COLUMNS))


def test_a_crashing_hdf5_writer_is_reported_not_fatal(tmp_path: Path) -> None:
    rec = Recorder(tmp_path)
    rec.start("crash", "{}", "null")
    writer = rec.status()["writer_pid"]
    assert isinstance(writer, int)
    os.kill(writer, signal.SIGSEGV)  # what libhdf5 does to a failed file
    feed_until_error(rec)
    assert rec.status()["error"] == ("the HDF5 writer process ended early (killed by SIGSEGV)")
    summary = rec.stop("null")
    assert summary["samples_dropped"] > 0 and summary["error"] is not None


def test_supervisor_stays_up_recording_onto_a_full_disk(harness: Harness, tiny_tmpfs: Path) -> None:
    """The issue's drill: state dir on a 64 KiB tmpfs, record, move, stop recording."""
    harness.daemon["state_dir"] = str(tiny_tmpfs)
    harness.daemon["train_on_cold_start"] = False
    harness.start()
    harness.call("record.start", {"name": "fill"})
    harness.call("move", {"reference": 2000, "method": "pid"})
    wait_for(lambda: harness.call("status")["recording"]["error"] is not None, timeout_s=30)
    rec = harness.call("status")["recording"]
    assert rec["samples_dropped"] > 0
    summary = harness.call("record.stop")
    assert summary["error"] == rec["error"] and summary["samples_dropped"] >= rec["samples_dropped"]
    assert harness.call("status")["state"] == "ready"  # the supervisor is alive
    assert harness.thread is not None and harness.thread.is_alive()


def test_events_only_recording_counts_no_sample_drops(tmp_path: Path) -> None:
    rec = Recorder(tmp_path)
    info = rec.start("ev", "{}", "null", samples=False)
    for i in range(5):
        rec.add_samples(np.zeros((100, len(SAMPLE_COLUMNS))))  # not recorded, not "dropped"
        rec.add_event({"ev": "pulse", "i": i})
    summary = rec.stop("null")
    assert summary["samples_file"] is None and summary["samples_dropped"] == 0
    assert summary["events_written"] == 5 and summary["error"] is None
    assert len(Path(info["events_file"]).read_text().splitlines()) == 5


def test_stop_returns_when_the_writer_is_stuck(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, queue_chunks=4)
    rec.start("stall", "{}", "null", events=False)
    writer = rec.status()["writer_pid"]
    assert isinstance(writer, int)
    os.kill(writer, signal.SIGSTOP)  # a writer that never returns (a stalled disk)
    block = np.zeros((10_000, len(SAMPLE_COLUMNS)))
    wait_for(lambda: rec.add_samples(block) or rec.samples_dropped > 0)  # the queue is full
    summary = rec.stop("null", timeout_s=1.0)
    assert summary["error"].startswith("the recorder's writer was stuck for 1 s")
    assert summary["samples_dropped"] > 0
    assert rec.status()["active"] is False and rec.status()["writer_pid"] is None
    wait_for(lambda: _gone(writer))  # killed (a stopped process ignores anything else)


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] in ("Z", "X")
    except OSError:
        return True
