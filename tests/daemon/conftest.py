"""Fixtures for the daemon tests (see daemon_harness.py)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from daemon_harness import Harness


@pytest.fixture
def short_dir() -> Iterator[Path]:
    """A short directory path (AF_UNIX socket paths are limited to 107 bytes)."""
    d = Path(tempfile.mkdtemp(prefix="aicd-"))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def harness(short_dir: Path) -> Iterator[Harness]:
    h = Harness(short_dir)
    yield h
    h.stop()


@pytest.fixture
def daemon(harness: Harness) -> Harness:
    harness.start()
    return harness


@pytest.fixture
def tiny_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 64 KiB tmpfs (needs root and a kernel that lets us mount)."""
    d = tmp_path / "tiny"
    d.mkdir()
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {proc.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)
