"""Fixtures for the daemon tests (see daemon_harness.py)."""

from __future__ import annotations

import shutil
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
