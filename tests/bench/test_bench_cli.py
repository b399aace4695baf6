"""Every bench command refuses an unknown plant preset with a usage error, not a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "command",
    ["calibrate", "evolution", "response", "sim-speed", "study", "tune-yt", "virtual-speed"],
)
def test_unknown_preset_is_a_usage_error(command: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "aicd.cli.aicbench_main", command, "--preset", "no-such-rig"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "argument --preset: plant preset 'no-such-rig'" in proc.stderr
    assert "ecp220-light" in proc.stderr  # names what was expected
    assert "Traceback" not in proc.stderr
