"""Registers the test plug-ins through a real entry point (a dist-info on sys.path)."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

PLUGINS = Path(__file__).parent / "plugins"

ENTRY_POINTS = """\
[aicd.drivers]
good = aicd_test_plugins:GoodDriver
fail-init = aicd_test_plugins:FailInit
fail-configure = aicd_test_plugins:FailConfigure
fail-activate = aicd_test_plugins:FailActivate
fail-deactivate = aicd_test_plugins:FailDeactivate
fail-close = aicd_test_plugins:FailClose
fail-read = aicd_test_plugins:FailRead
fail-write = aicd_test_plugins:FailWrite
not-a-driver = aicd_test_plugins:NotADriver
broken-import = aicd_broken_plugin:Anything
"""


@pytest.fixture
def test_plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[object]:
    dist = tmp_path / "aicd_test_plugins-0.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: aicd-test-plugins\nVersion: 0.0\n")
    (dist / "entry_points.txt").write_text(ENTRY_POINTS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(PLUGINS))
    importlib.invalidate_caches()
    module = importlib.import_module("aicd_test_plugins")
    module.AXES.clear()
    yield module
    sys.modules.pop("aicd_test_plugins", None)
