"""aicctl's human text: rounding, one prefix, status warnings, motion and queue lines,
one-line events. (--json output never passes through these: it is the exact answer.)"""

from __future__ import annotations

from typing import Any

import pytest

from aicd.client.fmt import (
    fmt_done,
    fmt_event,
    fmt_motion,
    fmt_progress,
    fmt_status,
    num,
    one_prefix,
    percent,
    status_warnings,
)


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.11639259900000001, "0.116"),
        (4235.96, "4236"),
        (-4235.5, "-4236"),
        (48.0, "48"),
        (0.0, "0"),
        (-0.0001, "-0.0001"),
        (1.5e-7, "1.5e-07"),
        (2000, "2000"),
        (10**20, "100000000000000000000"),
        (999.4, "999"),
        (True, "yes"),
        (None, "-"),
        ("x", "x"),
    ],
)
def test_num_rounds_for_people(value: Any, text: str) -> None:
    assert num(value) == text


def test_percent() -> None:
    assert percent(7.590420888838287e-05) == "0.0076 %"
    assert percent(0.0) == "0 %"
    assert percent(0.5) == "50 %"


@pytest.mark.parametrize(
    ("message", "text"),
    [
        ("record start: record.start: x", "record.start: x"),
        ("can-servo: can-servo: safe_stop failed: can-servo: y",
         "can-servo: safe_stop failed: can-servo: y"),
        ("a: a: a: z", "a: z"),
        ("busy: move #2 is running", "busy: move #2 is running"),
        ("move: param 'reference': expected", "move: param 'reference': expected"),
        ("", ""),
    ],
)  # fmt: skip
def test_one_prefix(message: str, text: str) -> None:
    assert one_prefix(message) == text


def test_done_is_rounded() -> None:
    r = {"met": True, "y": 2000, "reference": 2000, "pulses": 16, "settling_s": 0.72912345}
    assert fmt_done(r) == "met: y=2000 r=2000 in 16 pulses, 0.729 s"
    r = {"met": False, "reason": "n_max", "y": 1990, "reference": 2000, "pulses": 40}
    assert fmt_done(r) == "NOT met (n_max): y=1990 r=2000 in 40 pulses"


def base_status(**kw: Any) -> dict[str, Any]:
    s: dict[str, Any] = {
        "state": "ready", "engine_state": "idle", "method": "aic", "position_counts": 12,
        "fault": None, "motion": None,
        "engine": {"late_fraction": 7.590420888838287e-05, "overruns": 0,
                   "lateness_us": {"p50": 0.3, "p99": 39.91234, "max": 57940.9}},
        "map": {"source": "disk", "path": "/var/lib/aicd/map.json", "problems": [],
                "last_save_age_s": 3.8123, "last_error": None},
        "recording": {"active": False, "error": None},
        "server": {"clients": 1},
        "config": {"reload": {"ok": None, "restart_needed": []}},
    }  # fmt: skip
    s.update(kw)
    return s


def test_a_quiet_status_has_no_warnings() -> None:
    text = fmt_status(base_status())
    assert "warning" not in text
    assert "late_fraction 0.0076 % (lateness p99 39.9 us, max 57941 us)" in text
    assert "map        disk, saved 3.8 s ago" in text
    assert "enabled" not in text and "queue" not in text and "offset" not in text


def test_status_shows_every_trouble_the_json_has() -> None:
    s = base_status(
        map={"source": "disk", "path": "/var/lib/aicd/map.json.1", "problems": [],
             "last_error": "OSError: [Errno 28] No space left on device"},
        recording={"active": True, "name": "fill", "samples_written": 10, "samples_dropped": 26000,
                   "error": "h5py: write failed"},
        engine={"rt": {"degraded": True, "warnings": ["pinning to CPU 7 refused: bad cpu"]}},
        config={"reload": {"ok": True, "restart_needed": ["driver", "engine"]}},
    )  # fmt: skip
    lines = fmt_status(s).splitlines()
    assert [line for line in lines if line.startswith("warning: ")] == [
        "warning: map save failing: OSError: [Errno 28] No space left on device",
        "warning: map loaded from a backup: /var/lib/aicd/map.json.1",
        "warning: recording error: h5py: write failed",
        "warning: real-time degraded: pinning to CPU 7 refused: bad cpu",
        "warning: config reload: restart needed for driver, engine",
    ]
    assert "recording  fill (10 samples, 26000 dropped)" in lines


def test_rt_reason_is_preferred_over_the_warning_list() -> None:
    s = base_status(engine={"rt": {"degraded": True, "reason": "SCHED_FIFO refused"}})
    assert status_warnings(s) == ["real-time degraded: SCHED_FIFO refused"]


def test_a_daemons_warning_list_is_printed_as_it_is() -> None:
    s = base_status(
        warnings=["map save failing: OSError: [Errno 28] No space left on device",
                  "training failed: fault", "no map: aicctl map train to train"],
        map={"source": "none", "problems": ["training failed: fault"],
             "last_error": "OSError: [Errno 28] No space left on device"},
        recording={"active": False, "error": None},
    )  # fmt: skip
    lines = fmt_status(s).splitlines()
    assert [line for line in lines if "warning" in line or "problem" in line] == [
        "warning: map save failing: OSError: [Errno 28] No space left on device",
        "warning: training failed: fault",
        "warning: no map: aicctl map train to train",
    ]
    assert status_warnings({**s, "warnings": []}) == []  # the daemon says all is well


def test_problems_not_in_the_warnings_stay_under_the_map() -> None:
    s = base_status(map={"source": "disk", "problems": ["old.json: bad checksum"]})
    assert "  problem  old.json: bad checksum" in fmt_status(s).splitlines()


def test_no_map_line_when_the_method_needs_one() -> None:
    s = base_status(map={"source": "none"})
    assert "warning: no map: aicctl map train to train" in fmt_status(s).splitlines()
    assert "no map" not in fmt_status({**s, "method": "pid"})


def test_status_motion_queue_enabled_offset() -> None:
    s = base_status(
        motion={"kind": "run", "cmd_id": 8, "done": 2, "count": 5,
                "progress": {"done": 2, "count": 5, "what": "reference"}, "reference": 1500},
        queue=[{"kind": "move", "cmd_id": 9}, {"kind": "jog", "cmd_id": 10}],
        enabled=False,
        position_offset_counts=-2000,
    )  # fmt: skip
    lines = fmt_status(s).splitlines()
    assert "motion     run #8: reference 2/5: 1500" in lines
    assert "queue      move #9, jog #10" in lines
    assert "enabled    no (output zero; aicctl enable)" in lines
    assert "position   12 counts (offset -2000)" in lines


@pytest.mark.parametrize(
    ("motion", "text"),
    [
        ({"kind": "train", "cmd_id": 1, "done": 0, "count": 1}, "train #1"),
        ({"kind": "train", "cmd_id": 1, "done": 3, "count": 10, "what": "training pulse",
          "reference": None}, "train #1: training pulse 3/10"),
        ({"kind": "move", "cmd_id": 4, "done": 0, "count": 1}, "move #4: reference 0/1"),
        ({"kind": "move", "cmd_id": 4, "done": 0, "count": 1, "reference": 2000},
         "move #4: reference 0/1: 2000"),
        ({"kind": "train", "cmd_id": 1, "progress": {"done": 3, "count": 10, "what": "training"}},
         "train #1: training 3/10"),
        ({"kind": "jog", "cmd_id": 2}, "jog #2"),
    ],
)  # fmt: skip
def test_motion(motion: dict[str, Any], text: str) -> None:
    assert fmt_motion(motion) == text


@pytest.mark.parametrize(
    ("ev", "text"),
    [
        ({"state": "queued", "cmd_id": 7, "waiting_for": "train #1", "ahead": 0,
          "progress": {"done": 3, "count": 10, "what": "training pulse"}},
         "waiting for train #1: training pulse 3/10"),
        ({"state": "queued", "cmd_id": 7, "waiting_for": None, "ahead": 0, "progress": None},
         "move #7 queued"),
        ({"state": "queued", "cmd_id": 7, "motion": "jog", "waiting_for": "run #5", "ahead": 3,
          "progress": {"done": 1, "count": 4, "what": "reference"}},
         "waiting for run #5 (3 ahead): reference 1/4"),
        ({"state": "running", "cmd_id": 7, "progress": {"done": 1, "count": 3,
          "what": "reference"}, "reference": -50.0},
         "move #7: reference 1/3: -50"),
        ({"state": "running", "cmd_id": 7}, "move #7 running"),
    ],
)  # fmt: skip
def test_progress(ev: dict[str, Any], text: str) -> None:
    assert fmt_progress(ev, "move") == text


@pytest.mark.parametrize(
    ("ev", "text"),
    [
        ({"kind": "pulse", "r": 2100, "y_i": 2000, "e_i": 100.0, "p_us": 4235.96, "e_f": 48.0,
          "t_f_s": 0.11639259900000001, "late": True, "t": 1889.6},
         "pulse    r=2100 y_i=2000 e_i=100 p=4236 us e_f=48 t_f=0.116 s LATE t=1889.600"),
        ({"kind": "done", "ev": "done", "cmd_id": 3, "met": True, "y": 2099, "reference": 2100,
          "pulses": 9, "settling_s": 0.2595123, "t": 1.5},
         "done     #3 met: y=2099 r=2100 in 9 pulses, 0.26 s t=1.500"),
        ({"kind": "fault", "reason": "watchdog", "detail": "no heartbeat for 105700 us",
          "y": -3906},
         "fault    watchdog: no heartbeat for 105700 us (y=-3906)"),
        ({"kind": "status", "state": "ready", "engine_state": "moving", "position_counts": 5,
          "motion": {"kind": "run", "cmd_id": 3, "done": 0, "count": 2}},
         "status   ready engine=moving y=5 motion=run #3: reference 0/2"),
        ({"kind": "progress", "cmd_id": 9, "state": "queued", "waiting_for": "move #8"},
         "progress waiting for move #8"),
        ({"kind": "ack", "ev": "ack", "cmd_id": 4, "note": "two words", "gain": 0.123456},
         'ack      cmd_id=4 note="two words" gain=0.123'),
        ({"kind": "error", "message": "x", "nested": {"a": 1.23456, "b": [1, 2]}},
         "error    message=x nested={a=1.23,b=[1,2]}"),
    ],
)  # fmt: skip
def test_events_are_one_consistent_line(ev: dict[str, Any], text: str) -> None:
    assert fmt_event(ev) == text
    assert "\n" not in text


def test_enabled_and_offset_may_come_from_the_engine_block() -> None:
    s = base_status(engine={"enabled": False, "offset_counts": 250})
    lines = fmt_status(s).splitlines()
    assert "enabled    no (output zero; aicctl enable)" in lines
    assert "position   12 counts (offset 250)" in lines
