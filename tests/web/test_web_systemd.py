"""systemd/aicd-web.service: ``systemd-analyze verify`` as for the daemon's unit
(tests/daemon/test_daemon_systemd.py: a copy whose ExecStart names this checkout's venv
binary, no warning allowed), and the settings that make it a read-only, unprivileged,
loopback-only client."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from aicd.cli.aicd_main import SUBCOMMANDS

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "aicd-web.service"
_spec = importlib.util.spec_from_file_location(
    "daemon_systemd_checks", ROOT / "tests" / "daemon" / "test_daemon_systemd.py"
)
assert _spec is not None and _spec.loader is not None
checks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(checks)


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_verify(tmp_path: Path) -> None:
    text = UNIT.read_text()
    assert checks.INSTALLED_BIN in text
    copy = tmp_path / UNIT.name  # its own name: After=aicd.service must not name itself
    copy.write_text(text.replace(checks.INSTALLED_BIN, str(Path(sys.executable).parent / "aicd")))
    r = subprocess.run(["systemd-analyze", "verify", str(copy)], capture_output=True, text=True)
    assert (r.returncode, r.stderr.strip()) == (0, ""), r.stderr


def test_unit_is_a_read_only_unprivileged_loopback_client() -> None:
    s = checks._settings(UNIT.read_text())
    (start,) = s["ExecStart"]  # the control variant is commented out
    argv = start.split()
    assert argv[1] == "web" and "web" in SUBCOMMANDS
    assert argv[argv.index("--listen") + 1].startswith("127.0.0.1:")
    assert "--token-file" not in argv and "--allow-remote" not in argv
    assert s["DynamicUser"] == ["yes"] and s["SupplementaryGroups"] == ["aicd"]
    assert s["CapabilityBoundingSet"] == [""] and s["NoNewPrivileges"] == ["yes"]
    assert s["IPAddressDeny"] == ["any"] and s["IPAddressAllow"] == ["localhost"]
    assert "Requires" not in s and "BindsTo" not in s  # it must not pull the daemon down
