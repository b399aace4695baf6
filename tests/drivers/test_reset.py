"""The way out of FAULT: ``reset()`` re-runs configure and lands in INACTIVE only if that
succeeded. A plug-in (through a real dist-info entry point) fails on purpose at each stage;
nothing may drive the output unless ACTIVE, and every failure leaves it at zero."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from drivers.base import Driver, DriverError, DriverInactiveError, DriverState
from drivers.registry import load

PLUGINS = Path(__file__).parent / "plugins"


class _Clock:
    def now_ns(self) -> int:
        return 0


@pytest.fixture
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[ModuleType]:
    dist = tmp_path / "aicd_reset_plugins-0.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: aicd-reset-plugins\nVersion: 0\n")
    (dist / "entry_points.txt").write_text(
        "[aicd.drivers]\nbench = aicd_reset_plugins:BenchDriver\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(PLUGINS))
    importlib.invalidate_caches()
    module = importlib.import_module("aicd_reset_plugins")
    module.BENCHES.clear()
    yield module
    sys.modules.pop("aicd_reset_plugins", None)


def _driving(plugins: ModuleType, effort: float) -> tuple[Driver, Any]:
    """A bench driver ACTIVE and driving ``effort``, and its bench."""
    d = load("bench")({}, _Clock())
    d.configure()
    d.activate()
    d.write_effort(effort)
    return d, plugins.BENCHES["default"]


def _fail_at(d: Driver, stage: str) -> None:
    """Bring ``d`` to ``stage`` and run it; the bench fails it on purpose."""
    if stage == "configure":
        d.configure()
        return
    d.configure()
    if stage == "activate":
        d.activate()
        return
    d.activate()
    d.write_effort(0.6)
    {"read": d.read, "write": lambda: d.write_effort(0.4), "deactivate": d.deactivate}[stage]()


def _only_active_drove(bench: object) -> None:
    driven = bench.driven  # type: ignore[attr-defined]
    assert driven and all(state is DriverState.ACTIVE for _effort, state in driven), driven


@pytest.mark.parametrize("stage", ["configure", "activate", "read", "write", "deactivate"])
def test_a_fault_at_each_stage_is_left_by_reset(plugins: ModuleType, stage: str) -> None:
    d = load("bench")({}, _Clock())
    bench = plugins.BENCHES["default"]
    bench.fail = {stage}
    with pytest.raises(DriverError, match=f"bench: {stage} failed: {stage} failed on purpose"):
        _fail_at(d, stage)
    assert d.state is DriverState.FAULT and bench.effort == 0.0
    with pytest.raises(DriverInactiveError):
        d.write_effort(0.5)
    assert bench.effort == 0.0
    bench.fail = set()  # the device came back
    d.reset()
    assert d.state is DriverState.INACTIVE and d.last_error is None
    assert bench.open and bench.opened == 2  # released, then configured once more
    assert d.status()["resets"] == 1 and stage in str(d.status()["last_reset_fault"])
    with pytest.raises(DriverInactiveError):  # reset does not activate
        d.write_effort(0.5)
    assert bench.effort == 0.0
    d.activate()
    d.write_effort(-0.3)
    assert bench.effort == -0.3
    _only_active_drove(bench)
    d.close()
    assert d.state is DriverState.CLOSED and bench.effort == 0.0 and not bench.open


def test_a_reset_whose_configure_fails_stays_in_fault_with_the_new_error(
    plugins: ModuleType,
) -> None:
    d, bench = _driving(plugins, 0.8)
    bench.fail = {"write"}
    with pytest.raises(DriverError, match="write failed"):
        d.write_effort(0.9)
    assert d.state is DriverState.FAULT and bench.effort == 0.0
    bench.fail = {"configure"}
    with pytest.raises(DriverError, match="bench: reset \\(configure\\) failed: configure failed"):
        d.reset()
    assert d.state is DriverState.FAULT and bench.effort == 0.0
    assert d.last_error is not None and "reset (configure) failed" in d.last_error
    with pytest.raises(DriverError, match="cannot activate from state fault"):
        d.activate()
    assert bench.effort == 0.0 and not bench.enabled
    bench.fail = set()
    d.reset()  # a second try, once the device answers
    assert d.state is DriverState.INACTIVE and d.status()["resets"] == 1
    d.activate()
    d.write_effort(0.1)
    _only_active_drove(bench)
    d.close()


def test_a_reset_whose_release_fails_still_configures(plugins: ModuleType) -> None:
    d = load("bench")({}, _Clock())
    bench = plugins.BENCHES["default"]
    d.configure()
    bench.fail = {"read", "close"}
    with pytest.raises(DriverError, match="read failed"):
        d.read()
    bench.fail = {"close"}
    d.reset()  # the release failed (recorded), the configure after it succeeded
    assert d.state is DriverState.INACTIVE and bench.open
    bench.fail = set()
    d.close()
    assert d.state is DriverState.CLOSED


def test_reset_without_a_fault(plugins: ModuleType) -> None:
    d = load("bench")({}, _Clock())
    bench = plugins.BENCHES["default"]
    with pytest.raises(DriverError, match="cannot reset from state unconfigured"):
        d.reset()
    assert d.state is DriverState.UNCONFIGURED and bench.opened == 0
    d.configure()
    d.reset()  # INACTIVE: nothing to leave, nothing reopened
    assert d.state is DriverState.INACTIVE and bench.opened == 1
    d.activate()
    d.write_effort(0.2)
    d.reset()  # ACTIVE: likewise, and the output is untouched
    assert d.state is DriverState.ACTIVE and bench.effort == 0.2 and bench.opened == 1
    d.close()
    with pytest.raises(DriverError, match="cannot reset from state closed"):
        d.reset()
    assert d.state is DriverState.CLOSED and bench.effort == 0.0


def test_a_close_that_fails_ends_in_closed_not_fault(plugins: ModuleType) -> None:
    d, bench = _driving(plugins, 0.7)
    bench.fail = {"close"}
    d.close()  # recorded, not raised; CLOSED is final: no reset from there
    assert d.state is DriverState.CLOSED and bench.effort == 0.0
    assert d.last_error is not None and "close failed" in d.last_error
    with pytest.raises(DriverError, match="cannot reset from state closed"):
        d.reset()
    with pytest.raises(DriverInactiveError):
        d.write_effort(0.5)
    assert bench.effort == 0.0
    _only_active_drove(bench)
