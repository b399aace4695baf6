from __future__ import annotations

from daemon_harness import Harness


def test_status_and_move(daemon: Harness) -> None:
    st = daemon.call("status")
    assert st["state"] == "ready"
    res = daemon.call("move", {"reference": 1000, "tolerance": 0})
    assert res["met"] is True and res["reference"] == 1000
