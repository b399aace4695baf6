"""The supervisor applies the daemon options of the socket: observer roles and the idle
timeout (issue 11, item 5 and item 9)."""

from __future__ import annotations

import json
import os
import socket

import pytest
from daemon_harness import NOBODY, Harness, exchange_as_nobody, wait_for


def test_observer_reads_but_may_not_move(harness: Harness) -> None:
    if os.getuid() != 0:
        pytest.skip("needs root to connect as another uid")
    harness.daemon.update(observer_uids=[NOBODY], socket_mode=0o666)
    os.chmod(harness.root, 0o755)
    harness.start()
    data = exchange_as_nobody(
        harness.socket,
        b'{"jsonrpc":"2.0","id":1,"method":"status"}\n'
        b'{"jsonrpc":"2.0","id":2,"method":"move","params":{"reference":5}}\n',
        lines=2,
    )
    answers = {m["id"]: m for m in (json.loads(x) for x in data.splitlines())}
    assert answers[1]["result"]["state"] == "ready"
    assert answers[2]["error"]["code"] == -32000
    assert "move needs the control role" in answers[2]["error"]["message"]
    assert not any(c["cmd"] == "move" for c in harness.link.posted)


def test_idle_clients_are_closed_by_config(harness: Harness) -> None:
    harness.daemon["client_idle_timeout_s"] = 0.2
    harness.start()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(10)
    s.connect(harness.socket)
    data = b""
    while chunk := s.recv(4096):
        data += chunk
    s.close()
    assert json.loads(data.splitlines()[0])["method"] == "closing"
    wait_for(lambda: harness.sup is not None and harness.sup.server.idle_disconnects == 1)


def test_backup_interval_reaches_the_store(harness: Harness) -> None:
    harness.daemon["map_backup_interval_s"] = 0.0
    sup = harness.start()
    assert sup.store.backup_interval_s == 0.0


def test_observer_may_stop_and_the_stop_zeroes_the_output(harness: Harness) -> None:
    """A stop is always safe: an observer's stop ends a control client's move and zeroes
    the output; the same observer's move is still refused and posts nothing."""
    if os.getuid() != 0:
        pytest.skip("needs root to connect as another uid")
    harness.daemon.update(observer_uids=[NOBODY], socket_mode=0o666)
    os.chmod(harness.root, 0o755)
    harness.link.hold_pulse = True
    harness.start()
    mover = harness.client()
    move_id = mover.send("move", {"reference": 3000})
    wait_for(lambda: harness.link.effort != 0.0)  # the pulse is on
    data = exchange_as_nobody(
        harness.socket,
        b'{"jsonrpc":"2.0","id":1,"method":"stop"}\n'
        b'{"jsonrpc":"2.0","id":2,"method":"move","params":{"reference":5}}\n',
        lines=2,
    )
    answers = {m["id"]: m for m in (json.loads(x) for x in data.splitlines())}
    assert "result" in answers[1], answers[1]
    assert harness.link.effort == 0.0
    assert answers[2]["error"]["code"] == -32000
    assert "move needs the control role" in answers[2]["error"]["message"]
    msg = mover.read_message()
    while msg.get("id") != move_id:  # past the move's progress notifications
        msg = mover.read_message()
    assert msg["result"]["met"] is False and msg["result"]["reason"] == "stopped"
    assert answers[1]["result"]["stopped"] == msg["result"]["cmd_id"]
    assert [c["reference"] for c in harness.link.posted if c["cmd"] == "move"] == [3000]
    mover.close()
