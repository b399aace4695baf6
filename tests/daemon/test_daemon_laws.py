"""The supervisor's method lists come from the law registry (aicd.control.registry): a
law installed as an ``aicd.laws`` entry point (a real dist-info on sys.path) is accepted
by ``move --method NAME`` and ``method.set`` with no change to aicd."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import daemon_harness
import pytest
from daemon_harness import Harness

from aicd.client import RemoteError
from aicd.control import registry
from aicd.daemon import rpc


@pytest.fixture
def plugin_law(tmp_path: Path) -> Iterator[str]:
    with daemon_harness.plugin_law(tmp_path / "site", "test-plugin-law", "a test law") as name:
        yield name


def test_a_plugin_law_is_accepted_by_move_and_method_set(plugin_law: str, daemon: Harness) -> None:
    assert plugin_law in registry.law_names()
    res = daemon.call("move", {"reference": 100, "method": plugin_law})
    assert res["met"] is True
    moves = [c for c in daemon.link.posted if c["cmd"] == "move"]
    assert moves[-1]["method"] == plugin_law
    assert daemon.call("method.set", {"method": plugin_law})["confirmed"] is True
    assert daemon.link.method == plugin_law


def test_an_unknown_method_is_refused_naming_the_installed_laws(
    plugin_law: str, daemon: Harness
) -> None:
    posted = len(daemon.link.posted)
    with pytest.raises(RemoteError) as exc:
        daemon.call("move", {"reference": 100, "method": "no-such-law"})
    assert exc.value.code == rpc.INVALID_PARAMS
    assert "'no-such-law'" in exc.value.message
    assert "'aic'" in exc.value.message and f"'{plugin_law}'" in exc.value.message
    assert len(daemon.link.posted) == posted  # nothing was posted
