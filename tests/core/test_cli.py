"""The three console scripts answer --help, and every shipped config validates."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "module", ["aicd.cli.aicd_main", "aicd.cli.aicctl_main", "aicd.cli.aicbench_main"]
)
def test_help(module: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", module, "--help"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def test_unknown_subcommand_is_a_usage_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "aicd.cli.aicd_main", "frobnicate"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2 and "unknown command 'frobnicate'" in proc.stderr


SHIPPED = sorted(p for p in (ROOT / "config").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_configs_validate(path: Path) -> None:
    from aicd.config import load_config

    loaded = load_config(path)
    assert loaded.config.driver.name
