"""``aicbench response`` takes every law of the registry: a plug-in law installed from a
dist-info outside aicd (tests/laws/pluginkit.py) is a choice and runs its step response."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "laws"))

import pluginkit

pytestmark = pytest.mark.slow


def test_a_plugin_law_runs_in_aicbench_response(tmp_path: Path) -> None:
    site = pluginkit.install(tmp_path / "site")
    r = subprocess.run(
        [*pluginkit.AICBENCH, "response", "--method", pluginkit.NAME, "--step", "2000",
         "--tol", "10", "--json", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=300, env=pluginkit.env(site),
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads(r.stdout.splitlines()[-1])
    assert doc["method"] == pluginkit.NAME and doc["met"] is True and doc["pulses"] >= 1
    assert all(Path(f).exists() for f in doc["figures"])
    # an unknown law is a usage error naming the registry's laws
    bad = subprocess.run(
        [*pluginkit.AICBENCH, "response", "--method", "no-such-law"],
        capture_output=True, text=True, timeout=300, env=pluginkit.env(site),
    )  # fmt: skip
    assert bad.returncode == 2 and "'no-such-law'" in bad.stderr and pluginkit.NAME in bad.stderr
