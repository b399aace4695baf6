"""aicctl against a live daemon on a real socket: output, --json, exit codes."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from daemon_harness import Harness

from aicd.client.cli import main, read_trajectory


def ctl(h: Harness, *args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    rc = main(["--socket", h.socket, *args], out=out, err=err)
    return rc, out.getvalue(), err.getvalue()


def test_status_human_and_json(daemon: Harness) -> None:
    rc, out, _ = ctl(daemon, "status")
    assert rc == 0 and "state      ready" in out
    rc, out, _ = ctl(daemon, "--json", "status")
    assert rc == 0 and json.loads(out)["state"] == "ready"


def test_move_met_and_not_met(harness: Harness) -> None:
    harness.start()
    rc, out, _ = ctl(harness, "move", "2000", "--tol", "0")
    assert rc == 0 and out.startswith("met: y=2000 r=2000")
    harness.link.miss = True
    rc, out, _ = ctl(harness, "move", "3000")
    assert rc == 1 and "NOT met" in out


def test_options_after_the_subcommand(daemon: Harness) -> None:
    out, err = io.StringIO(), io.StringIO()
    rc = main(["status", "--json", "--socket", daemon.socket, "--timeout", "5"], out=out, err=err)
    assert rc == 0 and json.loads(out.getvalue())["state"] == "ready"


def test_default_requests_work_with_the_daemon_in_this_tree(daemon: Harness) -> None:
    """Without --no-wait or --detach aicctl sends no option a daemon may not know."""
    f = daemon.root / "t.txt"
    f.write_text("5\n-5\n")
    assert ctl(daemon, "move", "20")[0] == 0
    assert ctl(daemon, "run", str(f))[0] == 0
    assert ctl(daemon, "map", "train")[0] == 0  # stdin is no terminal here: no question
    posted = [c for c in daemon.link.posted if c["cmd"] in ("move", "run", "law.train")]
    assert [c["cmd"] for c in posted[-3:]] == ["move", "run", "law.train"]


def test_detach_and_no_wait(harness: Harness) -> None:
    harness.link.pulses_per_move = 500
    harness.link.paused = True  # the detached move is still running at the second command
    harness.start()
    rc, out, _ = ctl(harness, "--json", "move", "-10", "--detach")
    assert rc == 0 and json.loads(out)["accepted"] is True
    rc, _, err = ctl(harness, "move", "200", "--no-wait")
    assert rc == 1 and err.startswith("aicctl: busy") and err.count("busy") == 1
    ctl(harness, "stop")


def test_run_file_with_comments(daemon: Harness, tmp_path: Path) -> None:
    f = tmp_path / "traj.txt"
    f.write_text("# the source's trajectory format\n2000\n0  # back\n\n-500\n")
    rc, out, err = ctl(daemon, "run", "--tol", "0", str(f))
    assert rc == 0, err
    assert out.strip() == "3/3 met"
    posted = [c for c in daemon.link.posted if c["cmd"] == "run"][-1]
    assert posted["references"] == [2000, 0, -500] and posted["tolerance"] == 0


def test_run_not_all_met_exits_1(harness: Harness, tmp_path: Path) -> None:
    harness.link.miss = True
    harness.start()
    f = tmp_path / "t"
    f.write_text("10\n20\n")
    rc, out, _ = ctl(harness, "--json", "run", str(f))
    assert rc == 1 and json.loads(out)["met"] is False


def test_bad_trajectory_is_a_usage_error(daemon: Harness, tmp_path: Path) -> None:
    f = tmp_path / "bad.txt"
    f.write_text("100\n12.5\n")
    before = list(daemon.link.posted)
    rc, _, err = ctl(daemon, "run", str(f))
    assert rc == 2 and f"{f}:2: expected one integer" in err
    assert err.count("\n") == 1  # one line
    assert daemon.link.posted == before


def test_read_trajectory_stdin() -> None:
    assert read_trajectory("-", io.StringIO("1\n# c\n-2\n")) == [1, -2]
    with pytest.raises(Exception, match="no references"):
        read_trajectory("-", io.StringIO("# nothing\n"))


def test_connection_error_exits_2(short_dir: Path) -> None:
    out, err = io.StringIO(), io.StringIO()
    rc = main(["--socket", str(short_dir / "nope"), "status"], out=out, err=err)
    assert rc == 2 and "no such socket" in err.getvalue()


def test_daemon_refusal_exits_1_invalid_exits_2(harness: Harness) -> None:
    harness.start()
    harness.link.inject_fault("runaway", "test")
    deadline = time.monotonic() + 10
    while harness.call("status")["fault"] is None:
        assert time.monotonic() < deadline, "the fault never showed"
        time.sleep(0.01)
    rc, _, err = ctl(harness, "move", "200")
    assert rc == 1 and "fault" in err
    ctl(harness, "reset")
    rc, _, err = ctl(harness, "move", str(10**9))
    assert rc == 2 and "reference" in err


def test_no_wait_is_busy_behind_a_running_move(harness: Harness) -> None:
    harness.link.pulses_per_move = 100_000
    harness.start()
    with harness.client() as running:
        running.send("move", {"reference": 100})  # waits on this open connection
        deadline = time.monotonic() + 10
        while harness.call("status")["motion"] is None:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        rc, _, err = ctl(harness, "move", "200", "--no-wait")
        assert rc == 1 and err.startswith("aicctl: busy: move #") and err.count("\n") == 1
        ctl(harness, "stop")


def test_map_show_export_import(daemon: Harness, tmp_path: Path) -> None:
    rc, out, _ = ctl(daemon, "map", "show")
    assert rc == 0 and "d [counts]" in out
    f = tmp_path / "map.json"
    rc, _, _ = ctl(daemon, "map", "export", str(f))
    assert rc == 0 and json.loads(f.read_text())["schema"] == "aicd-law-state"
    rc, out, _ = ctl(daemon, "map", "import", str(f))
    assert rc == 0 and "imported" in out
    f.write_text("{broken")
    rc, _, err = ctl(daemon, "map", "import", str(f))
    assert rc == 2 and "not JSON" in err


def test_method_record_stop(daemon: Harness) -> None:
    assert ctl(daemon, "method")[1].strip() == "aic"
    rc, out, _ = ctl(daemon, "method", "yt-output")
    assert rc == 0 and out.strip() == "method yt-output"
    rc, out, _ = ctl(daemon, "record", "start", "--name", "r1")
    assert rc == 0 and "r1.h5" in out
    rc, out, _ = ctl(daemon, "record", "stop")
    assert rc == 0 and "samples" in out
    rc, out, _ = ctl(daemon, "stop")
    assert rc == 0


def test_usage_errors_exit_2(daemon: Harness) -> None:
    assert ctl(daemon, "move")[0] == 2
    assert ctl(daemon, "move", "abc")[0] == 2
    assert ctl(daemon, "method", "bang-bang")[0] == 2
    assert ctl(daemon)[0] == 2


def test_installed_aicctl_binary(daemon: Harness) -> None:
    exe = Path(sys.executable).parent / "aicctl"
    r = subprocess.run(
        [str(exe), "--socket", daemon.socket, "--json", "move", "42"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["y"] == 42


def test_watch_prints_events(daemon: Harness) -> None:
    exe = Path(sys.executable).parent / "aicctl"
    p = subprocess.Popen(
        [str(exe), "--socket", daemon.socket, "watch", "--events", "pulse,done"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert p.stdout is not None
        deadline = time.monotonic() + 10
        while daemon.call("status")["server"]["subscribers"] < 1:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        daemon.call("move", {"reference": 55})
        lines = [p.stdout.readline()]
        while not lines[-1].startswith("done "):
            assert lines[-1], "aicctl watch ended"
            lines.append(p.stdout.readline())
        assert lines[0].startswith("pulse    r=55 ")
        assert all(line.startswith("pulse    r=55 ") for line in lines[:-1])
        assert lines[-1].startswith("done     #") and " met: y=55 r=55 in " in lines[-1]
    finally:
        p.terminate()
        p.wait(10)


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_only() -> None:
    from aicd.client.motion import Progress

    tty = _Tty()
    bar = Progress(4, tty, enabled=True)
    for i, met in enumerate([True, True, False, True]):
        bar.update({"kind": "done", "met": met, "y": i})
        bar.update({"kind": "pulse"})
    bar.finish()
    text = tty.getvalue()
    assert "\r[" + "#" * 30 + "] 4/4 met 3 (y=3)" in text and text.endswith("\n")
    plain = io.StringIO()
    bar = Progress(4, plain, enabled=True)
    bar.update({"kind": "done", "met": True})
    bar.finish()
    assert plain.getvalue() == ""  # not a terminal: no bar in logs or pipes


def test_socket_from_environment(daemon: Harness, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AICD_SOCKET", daemon.socket)
    out, err = io.StringIO(), io.StringIO()
    assert main(["status"], out=out, err=err) == 0, err.getvalue()


def test_one_prefix_and_reset_without_a_fault(daemon: Harness) -> None:
    rc, _, err = ctl(daemon, "record", "stop")
    assert rc == 1 and err == "aicctl: record.stop: no recording is running\n"
    rc, out, _ = ctl(daemon, "reset")
    assert rc == 0 and out == "no fault to clear\n"


def test_status_warns_of_a_failed_training(harness: Harness) -> None:
    def failing_train(command: dict[str, Any]) -> None:
        harness.link.events.append(
            {"ev": "done", "cmd_id": command["id"], "met": False, "reason": "fault", "pulses": 3}
        )

    harness.link.train_hook = failing_train
    harness.start()
    deadline = time.monotonic() + 10
    while harness.call("status")["map"]["source"] != "none":
        assert time.monotonic() < deadline
        time.sleep(0.01)
    rc, out, _ = ctl(harness, "status")
    lines = out.splitlines()
    assert rc == 0 and "warning: no map: aicctl map train to train" in lines
    assert "warning: training failed: fault" in lines


def test_ctrl_c_on_a_waiting_move_stops_it_output_zero(harness: Harness) -> None:
    import signal

    harness.link.pulses_per_move = 100_000
    harness.start()
    p = subprocess.Popen(
        [sys.executable, "-m", "aicd.cli.aicctl_main", "--socket", harness.socket,
         "move", "5000"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 20
    while harness.link.active is None:  # the move is under way in the engine
        assert p.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert out == "stopped\n"
    assert harness.link.posted[-1]["cmd"] == "stop" and harness.link.effort == 0.0
    assert harness.link.active is None
    assert harness.call("status")["motion"] is None


def _read_terminal(fd: int, needle: bytes, proc: subprocess.Popen[str]) -> bytes:
    import os
    import select

    buf = b""
    deadline = time.monotonic() + 30
    while needle not in buf:
        assert proc.poll() is None, f"aicctl exited {proc.returncode}: {buf!r}"
        assert time.monotonic() < deadline, f"never saw {needle!r}: {buf!r}"
        if select.select([fd], [], [], 0.1)[0]:
            buf += os.read(fd, 4096)
    return buf


def _aicctl_on_a_terminal(h: Harness, *args: str) -> tuple[subprocess.Popen[str], int]:
    """aicctl with its stderr on a pseudo-terminal (so it draws its progress line)."""
    import os

    master, slave = os.openpty()
    p = subprocess.Popen(
        [sys.executable, "-m", "aicd.cli.aicctl_main", "--socket", h.socket, *args],
        stdout=subprocess.PIPE, stderr=slave, text=True,
    )  # fmt: skip
    os.close(slave)
    return p, master


def test_move_right_after_start_waits_for_the_training_and_shows_it(harness: Harness) -> None:
    import os

    from test_daemon_motion_queue import _finish_training, _training_that_waits

    pending = _training_that_waits(harness)
    harness.start()
    p, term = _aicctl_on_a_terminal(harness, "move", "700", "--tol", "0")
    try:
        _read_terminal(term, b"waiting for train #", p)
        _finish_training(harness, pending[0])
        out, _ = p.communicate(timeout=30)
    finally:
        os.close(term)
    assert p.returncode == 0 and out.startswith("met: y=700 r=700")


def test_ctrl_c_on_a_queued_move_takes_only_it_off_the_queue(harness: Harness) -> None:
    import os
    import signal

    from test_daemon_motion_queue import _training_that_waits

    _training_that_waits(harness)
    harness.start()
    p, term = _aicctl_on_a_terminal(harness, "move", "5")
    try:
        _read_terminal(term, b"waiting for train #", p)
        assert len(harness.call("status")["queue"]) == 1
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=30)
    finally:
        os.close(term)
    assert p.returncode == 130 and out == "stopped\n"
    st = harness.call("status")
    assert st["queue"] == [] and st["motion"]["kind"] == "train"  # the training goes on
    assert not any(c["cmd"] in ("move", "stop") for c in harness.link.posted)


def test_jog_position_enable_disable(daemon: Harness) -> None:
    rc, out, err = ctl(daemon, "jog", "100", "--tol", "0")
    assert rc == 0 and out.startswith("met: y=100 r=100"), err
    assert [c for c in daemon.link.posted if c["cmd"] == "jog"]
    rc, out, _ = ctl(daemon, "position", "set", "1000")
    assert rc == 0 and out == "position 1000 counts (offset 900)\n"
    assert ctl(daemon, "position")[1] == "position 1000 counts (offset 900)\n"
    assert ctl(daemon, "position", "zero")[1] == "position 0 counts (offset -100)\n"
    rc, out, _ = ctl(daemon, "disable")
    assert rc == 0 and out == "disabled (driver inactive, output zero)\n"
    lines = ctl(daemon, "status")[1].splitlines()
    assert "enabled    no (output zero; aicctl enable)" in lines
    assert "position   0 counts (offset -100)" in lines
    assert any(line.startswith("warning: ") and "disabled" in line for line in lines)
    rc, _, err = ctl(daemon, "move", "5")
    assert rc == 1 and err.startswith("aicctl: ") and "disabled" in err and err.count("\n") == 1
    rc, out, _ = ctl(daemon, "enable")
    assert rc == 0 and out == "enabled\n"
    assert ctl(daemon, "move", "5")[0] == 0
