"""The heartbeat helper: a real forked process that beats into memory it shares with the
link, only while the supervisor's loop is alive, and dies with the supervisor."""

from __future__ import annotations

import os
import signal
import time

from daemon_harness import Harness
from fake_engine import FakeEngineLink

from aicd.daemon.heartbeat import Heartbeat


def _wait(pred: object, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():  # type: ignore[operator]
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


def test_beats_cross_process_and_stop_when_the_loop_stalls() -> None:
    link = FakeEngineLink()
    hb = Heartbeat(link, interval_s=0.01, loop_stall_s=0.3, priority=0)
    hb.start()
    try:
        assert hb.pid is not None and hb.pid != os.getpid()
        _wait(lambda: link.heartbeats >= 5)  # written by the helper, seen here
        # the loop stops reporting: within loop_stall_s the beats stop. Positive signal:
        # the helper keeps running and counts the beats it withholds
        _wait(lambda: hb.status()["withheld"] > 0)
        n = link.heartbeats
        w = hb.status()["withheld"]
        _wait(lambda: hb.status()["withheld"] >= w + 5)
        assert link.heartbeats == n
        hb.loop_alive()
        _wait(lambda: link.heartbeats > n)
    finally:
        hb.stop()
    assert hb.pid is None


def test_helper_is_restarted_if_it_dies(daemon: Harness) -> None:
    st = daemon.call("status")["heartbeat"]
    os.kill(st["pid"], signal.SIGKILL)
    _wait(lambda: daemon.call("status")["heartbeat"]["restarts"] == 1)
    n = daemon.link.heartbeats
    _wait(lambda: daemon.link.heartbeats > n)


def test_helper_dies_with_its_parent() -> None:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # a stand-in supervisor: start a helper, report its pid, then vanish
        try:
            os.close(r)
            hb = Heartbeat(FakeEngineLink(), 0.01, 10.0, 0)
            hb.start()
            os.write(w, str(hb.pid).encode())
            os.close(w)
            time.sleep(0.2)
        finally:
            os.kill(os.getpid(), signal.SIGKILL)
    os.close(w)
    helper = int(os.read(r, 100))
    os.close(r)
    os.waitpid(pid, 0)

    def gone() -> bool:
        try:
            return open(f"/proc/{helper}/stat").read().split()[2] == "Z"
        except OSError:
            return True

    _wait(gone)
