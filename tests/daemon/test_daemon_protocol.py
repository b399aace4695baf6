"""The JSON-RPC protocol end to end on a real Unix socket (supervisor in a thread, the
in-process EngineLink test double behind it). Every bad request: an error, nothing
posted to the engine, the daemon still serving."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path
from typing import Any

import pytest
from daemon_harness import Harness, exchange_as_nobody, wait_for
from fake_engine import FakeEngineLink

from aicd.client import AicdClient, RemoteError


def raw_exchange(path: str, data: bytes, timeout_s: float = 5.0) -> list[dict[str, Any]]:
    """Send raw bytes, half-close, read every line until the daemon closes."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout_s)
    s.connect(path)
    try:
        s.sendall(data)
        s.shutdown(socket.SHUT_WR)
    except (BrokenPipeError, ConnectionResetError):
        pass  # the daemon answered and closed first (refusals do): read what it sent
    buf = b""
    while True:
        try:
            chunk = s.recv(65536)
        except ConnectionResetError:
            break
        if not chunk:
            break
        buf += chunk
    s.close()
    return [json.loads(line) for line in buf.splitlines() if line.strip()]


def motion_posts(link: FakeEngineLink) -> list[dict[str, Any]]:
    return [
        c
        for c in link.posted
        if c["cmd"] in ("move", "run", "stop", "method.set", "map.set", "map.train")
    ]


def test_status_reports_everything(daemon: Harness) -> None:
    st = daemon.call("status")
    for key in (
        "state",
        "engine_state",
        "method",
        "position_counts",
        "engine",
        "map",
        "recording",
        "server",
        "config",
        "pid",
    ):
        assert key in st
    assert st["state"] == "ready"
    assert st["engine"]["current_a"] is None  # NaN is never sent; it becomes null


def test_move_waits_for_done(daemon: Harness) -> None:
    r = daemon.call("move", {"reference": -2500, "tolerance": 0})
    assert r["met"] is True and r["reference"] == -2500 and r["y"] == -2500
    assert daemon.link.posted[-1]["cmd"] == "move"
    assert daemon.link.posted[-1]["tolerance"] == 0


def read_answer(c: Any) -> dict[str, Any]:
    """The next answer on ``c``, past the progress notifications a motion sends."""
    while True:
        msg: dict[str, Any] = c.read_message()
        if "id" in msg:
            return msg
        assert msg["params"]["kind"] == "progress", msg


def test_move_detached_then_busy_without_queue_then_done(harness: Harness) -> None:
    harness.link.pulses_per_move = 100
    harness.link.paused = True  # the first move is still running when the second comes
    harness.start()
    r = harness.call("move", {"reference": 500, "detach": True})
    assert r["accepted"] is True and r["queued"] is False
    posted = len(harness.link.posted)
    with pytest.raises(RemoteError) as exc:
        harness.call("move", {"reference": 600, "queue": False})
    assert exc.value.code == -32001 and "busy" in exc.value.message
    assert len(harness.link.posted) == posted  # refused: nothing posted
    harness.link.paused = False
    wait_for(lambda: harness.call("status")["motion"] is None)
    assert harness.call("status")["last_done"]["reference"] == 500


def test_wait_false_is_the_old_spelling_of_detach(harness: Harness) -> None:
    harness.link.pulses_per_move = 5
    harness.start()
    r = harness.call("move", {"reference": 500, "wait": False})
    assert r["accepted"] is True
    wait_for(lambda: harness.call("status")["motion"] is None)


def test_run_returns_every_result(daemon: Harness) -> None:
    refs = [(-1) ** i * 100 * i for i in range(20)]
    r = daemon.call("run", {"references": refs, "tolerance": 0})
    assert r["count"] == 20 and r["met_count"] == 20 and r["met"] is True
    assert [x["reference"] for x in r["results"]] == refs


def test_stop_aborts_a_run_and_zeroes(harness: Harness) -> None:
    harness.link.pulses_per_move = 50
    harness.link.paused = True  # the run is certainly in progress when stop comes
    harness.start()
    c = harness.client()
    rid = c.send("run", {"references": [1000, 2000, 3000]})
    wait_for(lambda: harness.link.active is not None)
    stop = harness.call("stop")
    assert stop["stopped"] is not None
    msg = read_answer(c)
    assert msg["id"] == rid and msg["result"]["met"] is False
    assert harness.link.effort == 0.0 and not harness.link.queue
    c.close()


BAD_PARAMS = [
    ("move", {}),  # missing reference
    ("move", {"reference": "100"}),
    ("move", {"reference": 100.5}),
    ("move", {"reference": True}),
    ("move", {"reference": None}),
    ("move", {"reference": 10**12}),
    ("move", {"reference": 100, "tolerance": -1}),
    ("move", {"reference": 100, "tolerance": 1.5}),
    ("move", {"reference": 100, "method": "bang-bang"}),
    ("move", {"reference": 100, "wait": "yes"}),
    ("move", {"reference": 100, "speed": 3}),  # unknown param
    ("run", {"references": []}),
    ("run", {"references": [1, 2, "3"]}),
    ("run", {"references": 5}),
    ("run", {"references": [1, 2**40]}),
    ("method.set", {"method": "foo"}),
    ("method.set", {}),
    ("subscribe", {"events": ["pulse", "bogus"]}),
    ("subscribe", {"status_interval_s": -1}),
    ("record.start", {"name": "../../etc/passwd"}),
    ("map.import", {}),
    ("map.import", {"map": {"d_counts": [0, 1]}}),
    ("map.import", {"document": {"schema": "aicd-map", "version": 99}}),
    ("status", {"verbose": True}),
]


@pytest.mark.parametrize(("method", "params"), BAD_PARAMS)
def test_bad_params_change_nothing(daemon: Harness, method: str, params: dict[str, Any]) -> None:
    before = list(daemon.link.posted)
    with pytest.raises(RemoteError) as exc:
        daemon.call(method, params)
    assert exc.value.code == -32602, exc.value.message
    assert method in exc.value.message  # names the method ...
    assert "expected" in exc.value.message  # ... and what was expected
    assert daemon.link.posted == before
    assert daemon.call("status")["state"] == "ready"


RAW_BAD = [
    (b"{not json\n", -32700),
    (b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":NaN}}\n', -32700),
    (b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":Infinity}}\n', -32700),
    (b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"tolerance":-Infinity}}\n', -32700),
    (b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":1e999}}\n', -32700),
    (b'{"jsonrpc":"2.0","id":1,"id":2,"method":"status"}\n', -32700),
    (b"\xff\xfe\n", -32700),
    (b"[]\n", -32600),
    (b'[{"jsonrpc":"2.0","id":1,"method":"status"}]\n', -32600),
    (b'"status"\n', -32600),
    (b'{"jsonrpc":"1.0","id":1,"method":"status"}\n', -32600),
    (b'{"id":1,"method":"status"}\n', -32600),
    (b'{"jsonrpc":"2.0","id":true,"method":"status"}\n', -32600),
    (b'{"jsonrpc":"2.0","id":{},"method":"status"}\n', -32600),
    (b'{"jsonrpc":"2.0","id":1,"method":7}\n', -32600),
    (b'{"jsonrpc":"2.0","id":1,"method":"status","extra":1}\n', -32600),
    (b'{"jsonrpc":"2.0","id":1,"method":"teleport"}\n', -32601),
    (b'{"jsonrpc":"2.0","id":1,"method":"__init__"}\n', -32601),
    (b'{"jsonrpc":"2.0","id":1,"method":"move","params":[100]}\n', -32602),
]


@pytest.mark.parametrize(("data", "code"), RAW_BAD)
def test_raw_malformed_requests(daemon: Harness, data: bytes, code: int) -> None:
    before = list(daemon.link.posted)
    good = b'{"jsonrpc":"2.0","id":"after","method":"status"}\n'
    answers = raw_exchange(daemon.socket, data + good)
    assert answers[0]["error"]["code"] == code, answers[0]
    assert answers[-1]["id"] == "after" and "result" in answers[-1]  # connection survives
    assert daemon.link.posted == before


def test_notification_gets_no_answer(daemon: Harness) -> None:
    answers = raw_exchange(
        daemon.socket,
        b'{"jsonrpc":"2.0","method":"status"}\n{"jsonrpc":"2.0","id":5,"method":"status"}\n',
    )
    assert [a["id"] for a in answers] == [5]


def test_oversized_line_is_refused_and_closed(harness: Harness) -> None:
    harness.daemon["max_line_bytes"] = 4096
    harness.start()
    before = list(harness.link.posted)
    big = b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":' + b"1" * 10000
    answers = raw_exchange(harness.socket, big + b"}}\n")
    assert len(answers) == 1 and answers[0]["error"]["code"] == -32006
    assert harness.link.posted == before
    assert harness.call("status")["state"] == "ready"


def test_subscribe_gets_pulse_and_done_events(daemon: Harness) -> None:
    c = daemon.client()
    c.call("subscribe", {"events": ["pulse", "done"], "status_interval_s": 0})
    events: list[dict[str, Any]] = []
    c.call("move", {"reference": 300}, on_event=events.append)
    kinds = [e["kind"] for e in events]
    assert "pulse" in kinds
    # the done event may arrive after the answer; read it if so
    while "done" not in kinds:
        kinds.append(c.read_message()["params"]["kind"])
    c.close()


def test_status_notifications(daemon: Harness) -> None:
    c = daemon.client()
    c.call("subscribe", {"events": ["status"], "status_interval_s": 0.05})
    msgs = [c.read_message() for _ in range(3)]
    assert all(m["method"] == "event" and m["params"]["kind"] == "status" for m in msgs)
    c.close()


def test_slow_subscriber_is_dropped_and_nobody_waits(harness: Harness) -> None:
    harness.daemon["client_queue_max"] = 10
    harness.link.samples_per_poll = 0
    harness.link.steps_per_poll = 100
    harness.start()
    slow = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.connect(harness.socket)
    slow.sendall(b'{"jsonrpc":"2.0","id":1,"method":"subscribe","params":{}}\n')
    # the slow client never reads; a long run floods it with pulse events
    hb0 = harness.link.heartbeats
    r = harness.call("run", {"references": list(range(1, 3001))})
    assert r["met_count"] == 3000
    assert harness.link.heartbeats > hb0  # the engine kept getting heartbeats
    st = harness.call("status")
    assert st["server"]["slow_disconnects"] >= 1
    slow.close()


def test_many_concurrent_clients(daemon: Harness) -> None:
    clients = [daemon.client() for _ in range(32)]
    for c in clients:
        c.send("status")
    for c in clients:
        assert c.read_message()["result"]["state"] == "ready"
        c.close()


def test_too_many_clients(harness: Harness) -> None:
    harness.daemon["max_clients"] = 2
    harness.start()
    a, b = harness.client(), harness.client()
    a.call("status")
    b.call("status")
    answers = raw_exchange(harness.socket, b'{"jsonrpc":"2.0","id":1,"method":"status"}\n')
    assert answers[0]["error"]["code"] == -32005
    a.close()
    b.close()


def test_fault_fails_pending_and_refuses_motion(harness: Harness) -> None:
    harness.link.pulses_per_move = 1000
    harness.start()
    c = harness.client()
    rid = c.send("move", {"reference": 5000})
    wait_for(lambda: harness.link.active is not None)
    harness.link.inject_fault("runaway", "motion with no command")
    msg = read_answer(c)
    assert msg["id"] == rid and msg["error"]["code"] == -32002
    assert "runaway" in msg["error"]["message"]
    assert harness.link.effort == 0.0
    with pytest.raises(RemoteError) as exc:
        harness.call("move", {"reference": 1})
    assert exc.value.code == -32002
    assert harness.call("status")["fault"]["reason"] == "runaway"
    harness.call("stop")  # stop is always accepted
    from aicd.client.cli import main

    assert main(["--socket", harness.socket, "reset"]) == 0
    assert harness.call("status")["fault"] is None
    harness.link.pulses_per_move = 2
    assert harness.call("move", {"reference": 3})["met"]
    c.close()


def test_engine_stall_exits_1_with_output_zero(harness: Harness) -> None:
    harness.daemon["engine_stall_s"] = 0.2
    harness.start()
    harness.link.frozen = True
    assert harness.thread is not None
    harness.thread.join(10)
    assert harness.exit_code == 1
    assert harness.link.stopped and harness.link.effort == 0.0


def test_engine_start_failure_exits_1(harness: Harness) -> None:
    harness.link.fail_start = "driver sim: activate failed"
    harness.start(wait_ready=False)
    assert harness.thread is not None
    harness.thread.join(10)
    assert harness.exit_code == 1
    assert not Path(harness.socket).exists()


def test_method_set(daemon: Harness) -> None:
    r = daemon.call("method.set", {"method": "pid"})
    assert r == {"cmd_id": r["cmd_id"], "method": "pid", "confirmed": True}
    assert daemon.call("status")["method"] == "pid"


def test_unknown_uid_is_refused(harness: Harness) -> None:
    if os.getuid() != 0:
        pytest.skip("needs root to connect as another uid")
    harness.daemon["socket_mode"] = 0o666  # let the file mode pass; SO_PEERCRED must refuse
    os.chmod(harness.root, 0o755)
    harness.start()
    data = exchange_as_nobody(harness.socket, b'{"jsonrpc":"2.0","id":1,"method":"stop"}\n')
    answer = json.loads(data.splitlines()[0])
    assert answer["error"]["code"] == -32000 and "permission denied" in answer["error"]["message"]
    assert not any(c["cmd"] == "stop" for c in harness.link.posted)


def test_socket_mode_and_stale_socket(harness: Harness) -> None:
    # a stale socket file from a dead daemon is replaced
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(harness.socket)
    s.close()
    harness.start()
    assert os.stat(harness.socket).st_mode & 0o777 == 0o660
    with AicdClient(harness.socket) as c:
        assert c.call("status")["state"] == "ready"


def test_second_daemon_on_same_state_dir_is_refused(daemon: Harness, short_dir: Path) -> None:
    other = Harness(short_dir)
    other.socket = str(short_dir / "s2")
    other.daemon["socket_path"] = other.socket
    other.start(wait_ready=False)
    assert other.thread is not None
    other.thread.join(10)
    assert other.exit_code == 1
    assert daemon.call("status")["state"] == "ready"


def test_failed_training_refuses_aic_moves_with_the_reason(harness: Harness) -> None:
    def failing_train(command: dict[str, Any]) -> None:
        harness.link.events.append(
            {"ev": "done", "cmd_id": command["id"], "met": False, "reason": "fault",
             "pulses": 3}
        )  # fmt: skip

    harness.link.train_hook = failing_train
    harness.start()
    wait_for(lambda: harness.call("status")["motion"] is None)
    st = harness.call("status")
    assert st["map"]["source"] == "none"
    assert st["map"]["problems"] == ["training failed: fault"]
    before = list(harness.link.posted)
    with pytest.raises(RemoteError) as exc:
        harness.call("move", {"reference": 5})
    assert exc.value.code == -32007 and "training failed: fault" in exc.value.message
    assert harness.link.posted == before
    r = harness.call("move", {"reference": 5, "method": "pid"})  # needs no map
    assert r["met"]
