"""Fixtures for the web view's tests: those of tests/daemon (a supervisor on a real socket
against the fake engine: ``short_dir``, ``harness``, ``daemon``) are reused as they are."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
_spec = importlib.util.spec_from_file_location(
    "daemon_conftest", Path(__file__).parents[1] / "daemon" / "conftest.py"
)
assert _spec is not None and _spec.loader is not None
_daemon_conftest = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_daemon_conftest)

short_dir = _daemon_conftest.short_dir
harness = _daemon_conftest.harness
daemon = _daemon_conftest.daemon
