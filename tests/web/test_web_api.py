"""``aicd web``'s JSON API against a real supervisor on a real socket (the fake engine of
tests/daemon): the daemon's answers pass through with their errors as HTTP statuses, and
every refused request changes nothing in the daemon."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from webproc import AICD, TOKEN, WebProcess, write_token


@pytest.fixture
def control_web(daemon: Any, short_dir: Path) -> Iterator[WebProcess]:
    w = WebProcess(daemon.socket, short_dir, "--token-file", str(write_token(short_dir)))
    w.wait_connected()
    yield w
    w.stop()


@pytest.fixture
def readonly_web(daemon: Any, short_dir: Path) -> Iterator[WebProcess]:
    w = WebProcess(daemon.socket, short_dir)
    w.wait_connected()
    yield w
    w.stop()


def test_get_endpoints_mirror_the_daemon(readonly_web: WebProcess, daemon: Any) -> None:
    code, st = readonly_web.request("GET", "/api/status")
    assert code == 200 and st["state"] == "ready" and st["web"]["mode"] == "read-only"
    assert st["web"]["daemon"]["connected"] is True
    code, m = readonly_web.request("GET", "/api/map")
    assert code == 200 and set(m) >= {"map", "source"}
    code, p = readonly_web.request("GET", "/api/pulses?limit=5")
    assert code == 200 and p["pulses"] == [] and p["motion"] is None
    for bad in ("0", "1001", "x", "-1"):
        code, body = readonly_web.request("GET", f"/api/pulses?limit={bad}")
        assert code == 400 and "limit" in body["error"]["message"]


def test_read_only_refuses_every_control_and_posts_nothing(
    readonly_web: WebProcess, daemon: Any
) -> None:
    before = list(daemon.link.posted)
    for path, body in (("/api/move", {"reference": 100}), ("/api/run", {"references": [1]}),
                       ("/api/stop", {}), ("/api/method", {"method": "pid"})):  # fmt: skip
        code, ans = readonly_web.request("POST", path, body, token=TOKEN)
        assert code == 403 and ans["error"]["code"] == "read_only", (path, ans)
    assert daemon.link.posted == before


def test_control_needs_the_token(control_web: WebProcess, daemon: Any) -> None:
    before = list(daemon.link.posted)
    for token in (None, "wrong-token-0123456789", TOKEN + "x"):
        code, ans = control_web.request("POST", "/api/move", {"reference": 100}, token=token)
        assert code == 401 and ans["error"]["code"] == "unauthorized"
    assert daemon.link.posted == before
    code, st = control_web.request("GET", "/api/status")
    assert st["web"]["mode"] == "control"


@pytest.mark.parametrize(
    ("raw", "status", "needle"),
    [
        (b"{not json", 400, "not JSON"),
        (b"[1, 2]", 400, "expected a JSON object"),
        (b'{"reference": NaN}', 400, "NaN"),
        (b'{"reference": "100"}', 400, "param 'reference'"),
        (b'{"reference": 100, "speed": 3}', 400, "unknown param"),
        (b'{"reference": 99999999999}', 400, "param 'reference'"),
    ],
)
def test_bad_moves_get_4xx_with_a_reason_and_change_nothing(
    control_web: WebProcess, daemon: Any, raw: bytes, status: int, needle: str
) -> None:
    before = list(daemon.link.posted)
    code, ans = control_web.request("POST", "/api/move", raw=raw, token=TOKEN)
    assert code == status and needle in ans["error"]["message"], ans
    assert daemon.link.posted == before


def test_unknown_control_is_404(control_web: WebProcess) -> None:
    code, ans = control_web.request("POST", "/api/teleport", {}, token=TOKEN)
    assert code == 404 and "/api/move" in ans["error"]["message"]


def test_move_busy_and_stop(control_web: WebProcess, daemon: Any) -> None:
    daemon.link.pulses_per_move = 1_000_000  # the fake engine keeps moving until stopped
    code, ans = control_web.request(
        "POST", "/api/move", {"reference": 300, "wait": False}, token=TOKEN
    )
    assert code == 200 and ans["accepted"] is True, ans
    code, busy = control_web.request(
        "POST", "/api/move", {"reference": 1, "queue": False}, token=TOKEN
    )  # a move asked not to queue behind the running one
    assert code == 409 and busy["error"]["code"] == -32001
    code, st = control_web.request("POST", "/api/stop", None, token=TOKEN)
    assert code == 200 and st["stopped"] == ans["cmd_id"]
    assert [c["cmd"] for c in daemon.link.posted if c["cmd"] in ("move", "stop")] == [
        "move",
        "stop",
    ]


def test_daemon_down_is_503_and_comes_back(daemon: Any, short_dir: Path) -> None:
    w = WebProcess(str(short_dir / "absent.sock"), short_dir)
    try:
        code, ans = w.request("GET", "/api/status")
        assert code == 503 and ans["error"]["code"] == "daemon_unavailable"
        assert ans["error"]["data"]["web"]["daemon"]["connected"] is False
    finally:
        w.stop()


def run_web(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*AICD, "web", *args], capture_output=True, text=True, timeout=60)


def test_bad_options_exit_2_with_a_reason(short_dir: Path) -> None:
    r = run_web("--listen", "0.0.0.0:8080")
    assert (
        r.returncode == 2 and "not a loopback address" in r.stderr and "--allow-remote" in r.stderr
    )
    r = run_web("--listen", "8080")
    assert r.returncode == 2 and "expected HOST:PORT" in r.stderr
    r = run_web("--token-file", str(write_token(short_dir, 0o644)))
    assert r.returncode == 2 and "lets any user read it" in r.stderr
    short = short_dir / "short.token"
    short.write_text("abc")
    short.chmod(0o600)
    r = run_web("--token-file", str(short))
    assert r.returncode == 2 and "at least 16" in r.stderr
    r = run_web("--token-file", str(short_dir / "nope"))
    assert r.returncode == 2 and "No such file" in r.stderr


def test_beyond_loopback_needs_the_option_and_logs_a_warning(short_dir: Path) -> None:
    w = WebProcess(str(short_dir / "absent.sock"), short_dir, "--allow-remote")
    w.stop()
    w2 = subprocess.Popen(
        [*AICD, "web", "--socket", str(short_dir / "a.sock"), "--listen", "0.0.0.0:0",
         "--allow-remote", "--log-format", "json"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert w2.stdout is not None
        first = w2.stdout.readline()
        assert "listening beyond loopback" in first and '"warning"' in first
    finally:
        w2.terminate()
        w2.wait(15)


def test_the_view_reconnects_after_a_daemon_restart(short_dir: Path) -> None:
    from daemon_harness import Harness

    first = Harness(short_dir)
    first.start()
    w = WebProcess(first.socket, short_dir)
    try:
        assert w.wait_connected()["web"]["daemon"]["connects"] == 1
        first.stop()
        code, ans = w.request("GET", "/api/status")
        assert code == 503 and ans["error"]["code"] == "daemon_unavailable"
        second = Harness(short_dir)  # same socket path and state dir
        second.start()
        try:
            deadline = time.monotonic() + 30
            while (st := w.request("GET", "/api/status"))[0] != 200 or not st[1]["web"]["daemon"][
                "connected"
            ]:
                assert time.monotonic() < deadline, st
                time.sleep(0.1)
            assert st[1]["web"]["daemon"]["connects"] == 2
        finally:
            second.stop()
    finally:
        w.stop()


def test_killing_the_view_mid_move_leaves_the_motion_to_the_daemon(
    daemon: Any, short_dir: Path
) -> None:
    """The view's end is a socket client's end: the daemon and its move go on (closing a
    connection never cancels a motion), and the daemon's stop zeroes the output."""
    daemon.link.pulses_per_move = 1_000_000
    w = WebProcess(daemon.socket, short_dir, "--token-file", str(write_token(short_dir)))
    w.wait_connected()
    code, ans = w.request("POST", "/api/move", {"reference": 500, "wait": False}, token=TOKEN)
    assert code == 200, ans
    w.proc.kill()
    w.proc.wait(10)
    st = daemon.call("status")
    assert st["state"] == "ready" and st["motion"]["cmd_id"] == ans["cmd_id"]
    assert daemon.call("stop")["stopped"] == ans["cmd_id"]
    assert daemon.link.effort == 0.0 and daemon.call("status")["motion"] is None
