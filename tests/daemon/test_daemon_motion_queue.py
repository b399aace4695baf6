"""The motion queue (aicd.daemon.motion) through the real socket, against the engine
test double: waiting behind a training, progress notes, queue: false, detach, a client
that goes away, stop by id, disable, position set, refusals that leave nothing behind."""

from __future__ import annotations

import socket
from typing import Any

import pytest
from daemon_harness import Harness
from test_daemon_protocol import wait_for

from aicd.client import RemoteError


def _progress(c: Any, rid: int) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    notes = []
    while True:
        msg = c.read_message()
        if "id" in msg:
            assert msg["id"] == rid
            return notes, msg
        notes.append(msg["params"])


def _training_that_waits(harness: Harness) -> list[dict[str, Any]]:
    """A cold-start training the test finishes by hand (train_hook)."""
    pending: list[dict[str, Any]] = []
    harness.link.train_hook = pending.append
    return pending


def _finish_training(harness: Harness, cmd: dict[str, Any]) -> None:
    from fake_engine import default_map

    with harness.link.lock:
        harness.link.map = default_map()
        harness.link.publish_map()
        for _ in range(3):
            harness.link.events.append({"ev": "pulse", "cmd_id": cmd["id"], "training": True})
        harness.link.events.append(
            {"ev": "done", "cmd_id": cmd["id"], "met": True, "reason": "trained", "pulses": 3}
        )


def test_a_move_right_after_start_waits_for_the_training_then_runs(harness: Harness) -> None:
    pending = _training_that_waits(harness)
    harness.start()
    assert harness.call("status")["motion"]["kind"] == "train"
    c = harness.client()
    rid = c.send("move", {"reference": 700, "tolerance": 0})
    wait_for(lambda: harness.call("status")["queue"] != [])
    assert [m["kind"] for m in harness.call("status")["queue"]] == ["move"]
    _finish_training(harness, pending[0])
    notes, answer = _progress(c, rid)
    assert answer["result"]["met"] is True and answer["result"]["reference"] == 700
    queued = [n for n in notes if n["state"] == "queued"]
    assert queued and queued[0]["waiting_for"].startswith("train #")
    assert queued[0]["ahead"] == 1
    assert any(n["state"] == "running" for n in notes)
    assert harness.call("status")["map"]["source"] == "trained"
    c.close()


def test_queue_false_is_refused_at_once_while_training(harness: Harness) -> None:
    _training_that_waits(harness)
    harness.start()
    posted = len(harness.link.posted)
    with pytest.raises(RemoteError) as exc:
        harness.call("move", {"reference": 5, "queue": False})
    assert exc.value.code == -32001 and "train #" in exc.value.message
    assert len(harness.link.posted) == posted and harness.call("status")["queue"] == []


def test_a_client_that_goes_away_takes_its_queued_motion_with_it(harness: Harness) -> None:
    _training_that_waits(harness)
    harness.start()
    c = harness.client()
    c.send("move", {"reference": 5})
    wait_for(lambda: len(harness.call("status")["queue"]) == 1)
    c.close()
    wait_for(lambda: harness.call("status")["queue"] == [])
    assert not [p for p in harness.link.posted if p["cmd"] == "move"]


@pytest.mark.parametrize("how", ["close", "shutdown"])
def test_a_client_that_goes_away_mid_move_stops_it(harness: Harness, how: str) -> None:
    """Issue 11: a motion nobody waits for any more is stopped (it used to run on: the
    old protocol test asserted that a vanished client did not cancel its motion)."""
    harness.link.pulses_per_move = 10_000
    harness.start()
    c = harness.client()
    c.send("move", {"reference": 4000})
    wait_for(lambda: harness.link.active is not None)
    if how == "shutdown":  # vanished without a close (a killed client)
        c.sock.shutdown(socket.SHUT_RDWR)
    c.close()
    wait_for(lambda: harness.link.active is None)
    assert harness.link.posted[-1]["cmd"] == "stop" and harness.link.effort == 0.0
    # the engine stopped first; the supervisor ends the motion when the stop's done
    # event reaches it, one pump later
    wait_for(lambda: harness.call("status")["motion"] is None)
    st = harness.call("status")
    assert st["last_done"]["reference"] == 4000 and st["last_done"]["reason"] == "stopped"


def test_a_detached_motion_runs_on_without_its_client(harness: Harness) -> None:
    harness.link.pulses_per_move = 20
    harness.start()
    c = harness.client()
    r = c.call("move", {"reference": 300, "detach": True})
    assert r["accepted"] is True
    c.close()
    wait_for(lambda: (harness.call("status")["last_done"] or {}).get("reference") == 300)
    assert harness.call("status")["last_done"]["reason"] == "met"
    assert not [p for p in harness.link.posted if p["cmd"] == "stop"]


def test_stop_by_id_takes_one_off_the_queue(harness: Harness) -> None:
    harness.link.pulses_per_move = 10_000
    harness.start()
    first = harness.call("move", {"reference": 100, "detach": True})
    second = harness.call("move", {"reference": 200, "detach": True})
    assert second["queued"] is True
    r = harness.call("stop", {"cmd_id": second["cmd_id"]})
    assert r["dequeued"] == [second["cmd_id"]] and r["stopped"] is None
    status = harness.call("status")
    assert status["queue"] == [] and status["motion"]["cmd_id"] == first["cmd_id"]
    harness.call("stop")
    wait_for(lambda: harness.call("status")["motion"] is None)


def test_plain_stop_clears_the_queue_too(harness: Harness) -> None:
    harness.link.pulses_per_move = 10_000
    harness.start()
    harness.call("move", {"reference": 100, "detach": True})
    queued = harness.call("run", {"references": [1, 2], "detach": True})
    r = harness.call("stop")
    assert r["dequeued"] == [queued["cmd_id"]]
    wait_for(lambda: harness.call("status")["motion"] is None)
    assert not [p for p in harness.link.posted if p["cmd"] == "run"]


def test_a_refused_motion_fails_at_once_and_leaves_no_phantom(harness: Harness) -> None:
    harness.start()
    harness.link.refuse_moves = "method fixed: controller.fixed.b is null"
    with pytest.raises(RemoteError) as exc:
        harness.call("move", {"reference": 2000, "method": "fixed"})
    assert exc.value.code == -32004 and "fixed.b" in exc.value.message
    st = harness.call("status")
    assert st["motion"] is None and st["queue"] == []
    harness.link.refuse_moves = None
    assert harness.call("move", {"reference": 1500})["met"] is True


def test_disable_ends_motion_refuses_new_and_enable_restores(harness: Harness) -> None:
    harness.link.pulses_per_move = 10_000
    harness.start()
    harness.call("move", {"reference": 900, "detach": True})
    queued = harness.call("move", {"reference": 950, "detach": True})
    r = harness.call("disable")
    assert r["enabled"] is False and r["dequeued"] == [queued["cmd_id"]]
    assert harness.link.effort == 0.0 and harness.link.active is None
    st = harness.call("status")
    assert st["enabled"] is False and any("disabled" in w for w in st["warnings"])
    with pytest.raises(RemoteError) as exc:
        harness.call("move", {"reference": 1})
    assert exc.value.code == -32010 and "enable" in exc.value.message
    assert harness.call("enable")["enabled"] is True
    harness.link.pulses_per_move = 2
    assert harness.call("move", {"reference": 10})["met"] is True


def test_position_set_is_persisted_and_restored(harness: Harness) -> None:
    harness.start()
    harness.call("move", {"reference": 1234})
    r = harness.call("position.set", {"position": 0})
    assert r["position_counts"] == 0 and r["offset_counts"] == -1234
    assert harness.call("status")["position_offset_counts"] == -1234
    harness.stop()
    from fake_engine import FakeEngineLink

    harness.link = FakeEngineLink()
    harness.start()
    restore = [p for p in harness.link.posted if p["cmd"] == "position.set"]
    assert restore and restore[0]["offset"] == -1234


@pytest.mark.parametrize(
    ("method", "params", "match"),
    [
        ("jog", {"counts": 0}, "nonzero"),
        ("jog", {}, "counts"),
        ("jog", {"counts": "5"}, "counts"),
        ("position.set", {"position": 1.5}, "position"),
        ("position.set", {"offset": 3}, "unknown"),
        ("stop", {"cmd_id": 0}, "cmd_id"),
        ("move", {"reference": 1, "queue": "yes"}, "queue"),
        ("move", {"reference": 1, "detach": 1}, "detach"),
        ("enable", {"now": True}, "unknown"),
    ],
)
def test_bad_params_are_refused_and_change_nothing(
    daemon: Harness, method: str, params: dict[str, Any], match: str
) -> None:
    before = list(daemon.link.posted)
    with pytest.raises(RemoteError) as exc:
        daemon.call(method, params)
    assert exc.value.code == -32602 and match in exc.value.message
    assert daemon.link.posted == before


def test_jog_is_a_relative_move(daemon: Harness) -> None:
    daemon.call("move", {"reference": 500})
    r = daemon.call("jog", {"counts": -120})
    assert r["met"] is True and r["y"] == 380
    jog = next(p for p in daemon.link.posted if p["cmd"] == "jog")
    assert jog["counts"] == -120 and jog["max_pulse_us"] == 20_000


def test_reset_without_a_fault_says_so(daemon: Harness) -> None:
    r = daemon.call("reset")
    assert r["was_fault"] is False
    daemon.link.inject_fault()
    wait_for(lambda: daemon.call("status")["fault"] is not None)
    assert daemon.call("reset")["was_fault"] is True
