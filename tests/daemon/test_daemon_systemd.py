"""systemd/: ``systemd-analyze verify`` of the unit, and the sysusers/tmpfiles snippets
applied to a scratch root.

``systemd-analyze verify`` checks that ExecStart's binary exists and is executable. The
unit names the installed path (/opt/aicd/venv/bin/aicd, see docs/operations.md), which
does not exist on a CI machine, so the test verifies a copy in which that path is
replaced by this checkout's venv binary -- the only change -- and fails on any warning
(verify exits 0 on unknown keys, so its stderr must be empty too)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from aicd.cli.aicd_main import SUBCOMMANDS

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "aicd.service"
INSTALLED_BIN = "/opt/aicd/venv/bin/aicd"


def _settings(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in text.splitlines():
        if "=" in line and not line.lstrip().startswith(("#", "[")):
            key, value = line.split("=", 1)
            out.setdefault(key.strip(), []).append(value.strip())
    return out


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_verify(tmp_path: Path) -> None:
    local_bin = Path(sys.executable).parent / "aicd"
    assert local_bin.exists(), "the venv has no aicd entry point (pip install -e .)"
    text = UNIT.read_text()
    assert INSTALLED_BIN in text
    copy = tmp_path / "aicd.service"
    copy.write_text(text.replace(INSTALLED_BIN, str(local_bin)))
    r = subprocess.run(
        ["systemd-analyze", "verify", str(copy)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == "", r.stderr


def test_unit_settings() -> None:
    s = _settings(UNIT.read_text())
    assert s["Type"] == ["notify"]
    assert s["NotifyAccess"] == ["main"]
    assert s["Restart"] == ["on-failure"]
    assert re.fullmatch(r"\d+s", s["WatchdogSec"][0])
    caps = {"CAP_SYS_RAWIO", "CAP_SYS_NICE", "CAP_IPC_LOCK"}
    assert set(s["CapabilityBoundingSet"][0].split()) == caps  # these and no more
    assert set(s["AmbientCapabilities"][0].split()) == caps
    assert s["LimitRTPRIO"] and s["LimitMEMLOCK"] == ["infinity"]
    assert s["RuntimeDirectory"] == ["aicd"] and s["StateDirectory"] == ["aicd"]
    start = s["ExecStart"][0].split()
    assert start[1:3] == ["run", "--config"]
    post = s["ExecStopPost"][0].split()
    assert post[1] == "safe-stop" and "safe-stop" in SUBCOMMANDS
    assert post[3] == start[3]  # safe-stop reads the same config
    for breaking in ("PrivateDevices", "RestrictRealtime", "MemoryDenyWriteExecute"):
        assert breaking not in s, f"{breaking} breaks port I/O, SCHED_FIFO or the JIT"
    assert "@raw-io" in s["SystemCallFilter"][0]  # ioperm/iopl


def _scratch_root(tmp_path: Path) -> Path:
    root = tmp_path / "root"
    (root / "etc").mkdir(parents=True)
    for name in ("passwd", "group", "shadow", "gshadow"):
        (root / "etc" / name).touch()
    return root


@pytest.mark.skipif(shutil.which("systemd-sysusers") is None, reason="no systemd-sysusers")
@pytest.mark.skipif(os.geteuid() != 0, reason="tmpfiles must chown to aicd: needs root")
def test_sysusers_and_tmpfiles(tmp_path: Path) -> None:
    root = _scratch_root(tmp_path)
    r = subprocess.run(
        ["systemd-sysusers", f"--root={root}", str(ROOT / "systemd" / "aicd.sysusers.conf")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert re.search(r"^aicd:x:\d+:\d+:", (root / "etc" / "passwd").read_text(), re.M)
    assert re.search(r"^aicd:x:\d+:", (root / "etc" / "group").read_text(), re.M)
    r = subprocess.run(
        ["systemd-tmpfiles", f"--root={root}", "--create",
         str(ROOT / "systemd" / "aicd.tmpfiles.conf")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    for d in ("run/aicd", "var/lib/aicd", "var/lib/aicd/recordings", "var/cache/aicd"):
        assert (root / d).is_dir()
        assert (root / d).stat().st_mode & 0o777 == 0o750
