"""Access on the socket: the e-stop gets through at the client limit, idle connections
time out, and roles (observe/control) from SO_PEERCRED decide what a peer may call."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from daemon_harness import NOBODY, Harness, exchange_as_nobody, wait_for

from aicd.client import AicdClient, RemoteError
from aicd.daemon import rpc
from aicd.daemon.config import DaemonConfig
from aicd.daemon.roles import OBSERVE_METHODS, AccessPolicy, may_call, required_role
from aicd.daemon.server import Client, RpcServer, socket_in_use


def read_lines(sock: socket.socket) -> list[dict[str, Any]]:
    """Every line until the peer closes (or a reset)."""
    buf = b""
    while True:
        try:
            chunk = sock.recv(65536)
        except ConnectionResetError:
            break
        if not chunk:
            break
        buf += chunk
    return [json.loads(x) for x in buf.splitlines() if x.strip()]


# --- the e-stop at the client limit ---------------------------------------------------


def test_stop_gets_through_64_idle_connections(daemon: Harness) -> None:
    """Failure 4 of issue 11: 64 idle connections held open locked `aicctl stop` out."""
    assert daemon.sup is not None
    held = [socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) for _ in range(64)]
    try:
        for s in held:
            s.connect(daemon.socket)
        server = daemon.sup.server
        wait_for(lambda: len(server.clients) == 64)
        assert server.max_clients == 64
        posted_before = sum(1 for c in daemon.link.posted if c["cmd"] == "stop")
        with AicdClient(daemon.socket) as c:
            result = c.call("stop")
        assert result["cmd_id"] > 0
        assert sum(1 for c in daemon.link.posted if c["cmd"] == "stop") == posted_before + 1
        assert daemon.link.effort == 0.0
        # the command-line client too (exit code 0, no "Broken pipe")
        from aicd.client.cli import main

        assert main(["--socket", daemon.socket, "stop"]) == 0
        # anything else over the limit is answered (with its id) before the close
        with AicdClient(daemon.socket) as c, pytest.raises(RemoteError) as exc:
            c.call("status")
        assert exc.value.code == rpc.TOO_MANY_REQUESTS
        assert "too many clients (limit 64)" in exc.value.message
        assert "'stop' is accepted" in exc.value.message
        assert server.status()["stops_over_limit"] == 2
    finally:
        for s in held:
            s.close()


def test_stop_is_not_limited_by_inflight_requests(harness: Harness) -> None:
    harness.daemon["max_inflight_per_client"] = 1
    harness.link.pulses_per_move = 10_000
    harness.start()
    c = harness.client()
    c.send("move", {"reference": 4000})
    status_id = c.send("status")  # over the per-connection limit
    msg = c.read_message()
    while msg.get("id") != status_id:  # past the move's progress notifications
        msg = c.read_message()
    assert msg["error"]["code"] == rpc.TOO_MANY_REQUESTS
    sid = c.send("stop")  # the same connection, still at its limit
    while True:
        msg = c.read_message()
        if msg.get("id") == sid:
            break
    assert "result" in msg and harness.link.effort == 0.0
    c.close()


# --- a bare server in a thread (for idle timeouts and roles) ---------------------------


class ServerThread:
    """An RpcServer on ``path`` in its own event loop; records what it dispatched."""

    def __init__(self, path: Path, policy: AccessPolicy, **kwargs: Any) -> None:
        self.path = path
        self.calls: list[tuple[str, str]] = []
        self.release = threading.Event()
        self.loop = asyncio.new_event_loop()
        self.server = RpcServer(self.dispatch, policy, **kwargs)
        ready = threading.Event()

        def main() -> None:
            asyncio.set_event_loop(self.loop)
            self.loop.run_until_complete(self.server.start(path, mode=0o666))
            ready.set()
            self.loop.run_forever()

        self.thread = threading.Thread(target=main, daemon=True)
        self.thread.start()
        assert ready.wait(10)

    async def dispatch(self, client: Client, req: rpc.Request) -> Any:
        self.calls.append((req.method, client.role))
        if req.method == "subscribe":
            client.subscriptions = frozenset({"fault"})
        if req.method == "slow":
            await asyncio.to_thread(self.release.wait, 30)
        return {"method": req.method, "role": client.role}

    def close(self) -> None:
        self.release.set()
        asyncio.run_coroutine_threadsafe(self.server.close(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)


@pytest.fixture
def bare(short_dir: Path) -> Iterator[ServerThread]:
    st = ServerThread(short_dir / "b.sock", AccessPolicy([], []), idle_timeout_s=0.3)
    yield st
    st.close()


def test_idle_connection_times_out_busy_and_subscribed_ones_do_not(bare: ServerThread) -> None:
    path = str(bare.path)
    busy = AicdClient(path)
    busy_id = busy.send("slow")  # a request running: not idle
    watcher = AicdClient(path)
    watcher.call("subscribe")  # waits for (rare) events: not idle
    idle = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    idle.settimeout(10)
    idle.connect(path)
    lines = read_lines(idle)  # returns when the server closes it
    idle.close()
    assert lines == [
        {
            "jsonrpc": "2.0",
            "method": "closing",
            "params": {"reason": "idle for 0.3 s (daemon.client_idle_timeout_s)"},
        }
    ]
    assert bare.server.status()["idle_disconnects"] >= 1
    assert watcher.call("status")["method"] == "status"  # still connected
    bare.release.set()
    assert busy.read_message()["id"] == busy_id  # its request was never cut off
    busy.close()
    watcher.close()


# --- roles ---------------------------------------------------------------------------


def test_policy_maps_peers_to_roles() -> None:
    policy = AccessPolicy(
        uids=[1000], groups=[2000], observer_uids=[1234, 1000], observer_groups=[3000]
    )
    pid = os.getpid()  # its /proc status is ours: root's groups, none of the above
    assert policy.role(pid, 0, 0) == "control"  # root
    assert policy.role(pid, os.getuid(), 99999) == "control"  # the daemon's own uid
    assert policy.role(pid, 1000, 99999) == "control"  # in both: control wins
    assert policy.role(pid, 5555, 2000) == "control"  # a control group
    assert policy.role(pid, 1234, 99999) == "observe"
    assert policy.role(pid, 5555, 3000) == "observe"  # an observer group
    assert policy.role(pid, 5555, 99999) is None
    assert not policy.allows(pid, 5555, 99999)


def test_policy_from_config_has_the_observers_and_the_socket_group() -> None:
    d = DaemonConfig(socket_group=None, allowed_uids=[7], observer_uids=[8], observer_groups=[9])
    policy = AccessPolicy.from_config(d)
    assert policy.role(0, 7, 99999) == "control"
    assert policy.role(0, 8, 99999) == "observe"
    assert policy.role(0, 4321, 9) == "observe"
    assert policy.role(0, 4321, 99999) is None


@pytest.mark.parametrize(
    "method",
    ["move", "run", "reset", "method.set", "map.import", "map.reset", "map.train",
     "record.start", "record.stop", "jog", "position.set", "enable", "disable", "nonsense"],
)  # fmt: skip
def test_everything_but_the_observe_methods_needs_control(method: str) -> None:
    assert required_role(method) == "control"
    assert not may_call("observe", method) and may_call("control", method)


def test_observe_methods() -> None:
    assert {
        "status", "subscribe", "unsubscribe", "map.get", "map.export", "law.get", "stop",
    } == OBSERVE_METHODS  # fmt: skip
    assert all(may_call("observe", m) for m in OBSERVE_METHODS)


def test_observer_over_the_socket_may_read_but_not_move(short_dir: Path) -> None:
    if os.getuid() != 0:
        pytest.skip("needs root to connect as another uid (setuid to nobody)")
    os.chmod(short_dir, 0o755)
    st = ServerThread(short_dir / "r.sock", AccessPolicy([], [], observer_uids=[NOBODY]))
    try:
        data = exchange_as_nobody(
            str(st.path),
            b'{"jsonrpc":"2.0","id":1,"method":"status"}\n'
            b'{"jsonrpc":"2.0","id":2,"method":"move","params":{"reference":5}}\n',
            lines=2,
        )
    finally:
        st.close()
    answers = {m["id"]: m for m in (json.loads(x) for x in data.splitlines())}
    assert answers[1]["result"] == {"method": "status", "role": "observe"}
    err = answers[2]["error"]
    assert err["code"] == -32000
    assert "move needs the control role; uid 65534 has the observe role" in err["message"]
    assert err["data"] == {"method": "move", "role": "observe", "required": "control"}
    assert st.calls == [("status", "observe")]  # move never reached the dispatcher


# --- socket_in_use -------------------------------------------------------------------


def test_socket_in_use(short_dir: Path, bare: ServerThread) -> None:
    assert socket_in_use(bare.path)  # a live listener
    assert not socket_in_use(short_dir / "missing.sock")
    stale = short_dir / "stale.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(stale))
    s.close()  # a socket file nobody listens on
    assert not socket_in_use(stale)
    plain = short_dir / "plain"
    plain.write_text("x")
    assert not socket_in_use(plain)


def test_quoted_octal_socket_mode_is_applied(harness: Harness) -> None:
    harness.daemon["socket_mode"] = "0444"  # as YAML gives a quoted "0444"
    harness.start()
    assert os.stat(harness.socket).st_mode & 0o777 == 0o444
