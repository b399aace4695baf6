"""``aicd run`` on each hardware path's emulated twin, end to end, in real time.

The real drivers (pc7166 + das08 over the emulated port-I/O backend; can-servo over
python-can's virtual bus against the simulated CiA 402 drive), the real engine process
and supervisor, driven by the ``aicctl`` binary: cold start (AIC training), a move at
tolerance 0, SIGTERM. The output must be zero when the daemon has exited.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]
AICCTL = [sys.executable, "-m", "aicd.cli.aicctl_main"]


def _ctl(sock: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*AICCTL, "--socket", str(sock), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.mark.parametrize("config", ["ecp220-isa-emulated.yaml", "can-servo-simulated.yaml"])
def test_aicd_run_trains_and_moves_at_tol_0(config: str, tmp_path: Path) -> None:
    sock = tmp_path / "aicd.sock"
    log = (tmp_path / "aicd.log").open("wb")
    proc = subprocess.Popen(
        [*AICD, "run", "--config", str(ROOT / "config" / config), "--socket", str(sock),
         "--state-dir", str(tmp_path / "state")],
        stdout=log,
        stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        state = None
        while time.monotonic() < deadline:
            assert proc.poll() is None, (tmp_path / "aicd.log").read_text()[-2000:]
            st = _ctl(sock, "--json", "status", timeout=10)
            if st.returncode == 0:
                s = json.loads(st.stdout)
                state = (s["engine_state"], s["map"]["source"])
                if state in (("idle", "trained"), ("idle", "disk")):
                    break
                assert s["engine_state"] != "fault", s.get("fault")
            time.sleep(0.2)
        assert state == ("idle", "trained"), state
        moved = _ctl(sock, "--json", "move", "2000", "--tol", "0")
        assert moved.returncode == 0, moved.stdout + moved.stderr
        done = json.loads(moved.stdout)
        assert done["met"] is True and done["y"] == 2000
        final = json.loads(_ctl(sock, "--json", "status", timeout=10).stdout)
        assert final["engine"]["effort"] == 0.0  # idle after the move: no output
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=60)
        log.close()
    assert rc == 0, (tmp_path / "aicd.log").read_text()[-2000:]
    assert "engine stopped; it zeroed the output itself" in (tmp_path / "aicd.log").read_text()
    map_doc = json.loads((tmp_path / "state" / "map.json").read_text())
    assert map_doc["record"]["state"]["p_us"]  # the trained map was persisted
