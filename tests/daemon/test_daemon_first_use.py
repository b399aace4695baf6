"""First use, as issue 11 states it: ``aicd run --config config/sim.yaml`` followed at once
by ``aicctl move 2000 --tol 0``. aicctl waits for the daemon to come up, the move waits
behind the cold-start training in the motion queue, and then it is met, exit status 0."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]
AICCTL = [sys.executable, "-m", "aicd.cli.aicctl_main"]
SIM = str(Path(__file__).resolve().parents[2] / "config" / "sim.yaml")


def test_run_then_move_at_once_waits_for_the_training_and_meets(short_dir: Path) -> None:
    sock = str(short_dir / "s")
    log = short_dir / "log"
    with open(log, "wb") as out:
        daemon = subprocess.Popen(
            [*AICD, "run", "--config", SIM, "--socket", sock, "--state-dir",
             str(short_dir / "state")],
            stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        r = subprocess.run(
            [*AICCTL, "--socket", sock, "--json", "move", "2000", "--tol", "0"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert r.returncode == 0, (r.stdout, r.stderr, log.read_text()[-3000:])
        result = json.loads(r.stdout)
        assert result["met"] is True and result["y"] == 2000
        lines = [json.loads(x) for x in log.read_text().splitlines() if x.startswith("{")]
        events = [x.get("event") for x in lines]
        # the move was posted only after the training that the cold start queued first
        posted = [x.get("cmd") for x in lines if x.get("event") == "posted"]
        assert posted[:2] == ["law.train", "move"], posted
        assert "cold start: training" in events
    finally:
        os.kill(daemon.pid, signal.SIGTERM)
        assert daemon.wait(60) == 0
