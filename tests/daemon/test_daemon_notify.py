"""sd_notify over a real datagram socket: READY only once the engine is up, STATUS,
STOPPING, and WATCHDOG only while the engine's heartbeat counter advances."""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from daemon_harness import Harness

from aicd.daemon.notify import Notifier, WatchdogGate, watchdog_interval_s


class NotifyListener:
    def __init__(self, path: str) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.sock.settimeout(0.05)
        self.messages: list[dict[str, str]] = []

    def drain(self) -> list[dict[str, str]]:
        while True:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                return self.messages
            fields = dict(line.split("=", 1) for line in data.decode().splitlines())
            self.messages.append(fields)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def listener(short_dir: Path) -> Iterator[NotifyListener]:
    lst = NotifyListener(str(short_dir / "n"))
    yield lst
    lst.close()


def test_notifier_sends_datagrams(listener: NotifyListener, short_dir: Path) -> None:
    n = Notifier(str(short_dir / "n"))
    assert n.ready("up") and n.status("busy") and n.watchdog() and n.stopping()
    msgs = listener.drain()
    assert msgs[0] == {"READY": "1", "STATUS": "up"}
    assert msgs[1] == {"STATUS": "busy"}
    assert msgs[2] == {"WATCHDOG": "1"}
    assert msgs[3]["STOPPING"] == "1"


def test_notifier_abstract_namespace() -> None:
    name = f"aicd-test-{os.getpid()}"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + name)
    s.settimeout(2)
    try:
        assert Notifier("@" + name).ready("x")
        assert s.recv(100) == b"READY=1\nSTATUS=x"
    finally:
        s.close()


def test_notifier_without_systemd_is_silent() -> None:
    n = Notifier("")
    assert not n.enabled and not n.ready("x")


def test_watchdog_gate_needs_an_advancing_counter() -> None:
    gate = WatchdogGate(1.0)
    assert gate.offer(10, 0.0)
    assert not gate.offer(11, 0.5)  # too early
    assert gate.offer(11, 1.0)
    assert not gate.offer(11, 2.0)  # stuck counter: withheld
    assert not gate.offer(11, 9.0)
    assert gate.offer(12, 9.5)
    assert gate.withheld == 2


def test_watchdog_interval_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WATCHDOG_USEC", "4000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert watchdog_interval_s() == 2.0
    monkeypatch.setenv("WATCHDOG_PID", "1")
    assert watchdog_interval_s() is None  # meant for another process
    monkeypatch.delenv("WATCHDOG_USEC")
    assert watchdog_interval_s() is None


def test_daemon_ready_status_watchdog_stopping(
    harness: Harness, listener: NotifyListener, short_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("WATCHDOG_USEC", "100000")  # ping every 50 ms
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    harness.notify_addr = str(short_dir / "n")
    harness.link.pulses_per_move = 3
    harness.start()
    harness.call("move", {"reference": 100})
    deadline = time.monotonic() + 10
    while len([m for m in listener.drain() if m.get("WATCHDOG")]) < 2:
        assert time.monotonic() < deadline, "no watchdog pings"
    msgs = list(listener.messages)
    ready = [i for i, m in enumerate(msgs) if m.get("READY") == "1"]
    assert len(ready) == 1
    # nothing but STATUS before READY, and READY came after the engine had started
    assert all(set(m) == {"STATUS"} for m in msgs[: ready[0]])
    assert harness.link.started
    # the engine's loop stops: no more WATCHDOG, whatever the timer says. Positive
    # signal: the gate withholds pings (it was offered them and said no) several times
    # after the last ping that could still have been in flight
    harness.link.frozen = True
    gate = harness.sup.watchdog if harness.sup is not None else None
    assert gate is not None
    w0 = gate.withheld
    deadline = time.monotonic() + 10
    while gate.withheld < w0 + 1:
        assert time.monotonic() < deadline, "the gate was never offered a ping"
        time.sleep(0.005)
    listener.drain()
    listener.messages.clear()
    pings = gate.pings
    while gate.withheld < w0 + 4:
        assert time.monotonic() < deadline, "the gate stopped being offered pings"
        time.sleep(0.005)
    assert gate.pings == pings
    assert not [m for m in listener.drain() if m.get("WATCHDOG")]
    harness.link.frozen = False
    harness.stop()
    assert any(m.get("STOPPING") == "1" for m in listener.drain())


def test_ready_is_never_sent_if_the_engine_fails(
    harness: Harness, listener: NotifyListener, short_dir: Path
) -> None:
    harness.notify_addr = str(short_dir / "n")
    harness.link.fail_start = "no driver"
    harness.start(wait_ready=False)
    assert harness.thread is not None
    harness.thread.join(10)
    msgs = listener.drain()
    assert not any("READY" in m for m in msgs)
    assert any(m.get("STOPPING") == "1" for m in msgs)
