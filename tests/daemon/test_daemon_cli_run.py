"""``aicd run`` as a process: config errors, unusable paths; and the log format."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import structlog

from aicd.config import DEFAULT_CONFIG
from aicd.daemon.logsetup import configure_logging

AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]


def test_bad_config_exits_2_with_file_line(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("driver:\n  name: sim\ndaemon:\n  socket_mode: 4096\n")
    r = subprocess.run([*AICD, "run", "--config", str(cfg)], capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 2
    assert f"{cfg}:4: daemon.socket_mode:" in r.stderr


def test_unusable_state_dir_exits_1_with_reason(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = subprocess.run(
        [*AICD, "run", "--config", str(DEFAULT_CONFIG),
         "--socket", str(tmp_path / "s"), "--state-dir", str(blocker / "state")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 1
    lines = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    failed = [x for x in lines if x["event"] == "start-up failed"]
    assert failed and "--state-dir" in failed[0]["error"]


@pytest.fixture(autouse=True)
def _keep_logging() -> Iterator[None]:
    saved = structlog.get_config()
    yield
    structlog.configure(**saved)


def test_json_logs_when_not_a_terminal() -> None:
    out = io.StringIO()
    configure_logging("auto", "info", stream=out)
    structlog.get_logger("t").info("hello", x=float("nan"), n=1)
    structlog.get_logger("t").debug("hidden")
    (line,) = out.getvalue().splitlines()
    rec = json.loads(line)
    assert rec["event"] == "hello" and rec["level"] == "info" and rec["x"] is None
    assert rec["timestamp"].endswith("Z")


def test_console_logs_in_a_terminal() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Tty()
    configure_logging("auto", "info", stream=out)
    structlog.get_logger("t").info("hello", n=1)
    text = out.getvalue()
    assert "hello" in text and not text.lstrip().startswith("{")
