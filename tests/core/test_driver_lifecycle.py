"""The driver life cycle and registry, exercised through real entry-point plug-ins."""

from __future__ import annotations

import math

import pytest

from drivers.base import DriverError, DriverInactiveError, DriverState
from drivers.registry import DriverLoadError, available, load


class _Clock:
    def now_ns(self) -> int:
        return 0


def make(name: str, **params: object):  # type: ignore[no-untyped-def]
    return load(name)(params, _Clock())


def test_registry_lists_without_importing(test_plugins: object) -> None:
    names = available()
    for expected in ("sim", "pc7166", "das08", "ecp220-isa", "can-servo", "good", "fail-init"):
        assert expected in names


def test_unknown_driver_names_it_and_lists_known() -> None:
    with pytest.raises(DriverLoadError, match=r"'nope' is not registered \(known drivers: .*sim"):
        load("nope")


def test_broken_import_gives_one_error_naming_the_driver(test_plugins: object) -> None:
    with pytest.raises(DriverLoadError, match=r"'broken-import' .* failed to import"):
        load("broken-import")
    # one broken plug-in does not affect the others
    assert load("good").__name__ == "GoodDriver"


def test_non_driver_entry_point_is_refused(test_plugins: object) -> None:
    with pytest.raises(DriverLoadError, match=r"not a drivers\.base\.Driver subclass"):
        load("not-a-driver")


def test_full_life_cycle_and_idempotence(test_plugins) -> None:  # type: ignore[no-untyped-def]
    d = make("good")
    axis = test_plugins.AXES["default"]
    assert d.state is DriverState.UNCONFIGURED
    with pytest.raises(DriverError, match="configure\\(\\) first"):
        d.read()
    d.configure()
    d.configure()
    assert d.state is DriverState.INACTIVE and axis.open
    assert d.read().load_counts == 0
    with pytest.raises(DriverInactiveError, match="outputs need ACTIVE"):
        d.write_effort(0.5)
    assert axis.writes == []
    d.activate()
    d.activate()
    d.write_effort(0.25)
    assert axis.effort == 0.25
    d.deactivate()
    d.deactivate()
    assert d.state is DriverState.INACTIVE and axis.effort == 0.0 and not axis.enabled
    with pytest.raises(DriverInactiveError):
        d.write_effort(0.1)
    d.activate()
    d.write_effort(-0.5)
    d.close()
    d.close()
    assert d.state is DriverState.CLOSED and axis.effort == 0.0 and not axis.open


@pytest.mark.parametrize("bad", [1.5, -1.01, math.nan, math.inf])
def test_out_of_range_effort_is_refused_and_changes_nothing(test_plugins, bad: float) -> None:  # type: ignore[no-untyped-def]
    d = make("good")
    d.configure()
    d.activate()
    d.write_effort(0.3)
    with pytest.raises(ValueError, match=r"outside \[-1, 1\]"):
        d.write_effort(bad)
    assert test_plugins.AXES["default"].effort == 0.3
    assert d.state is DriverState.ACTIVE
    d.close()


def test_bad_params_name_the_key(test_plugins: object) -> None:
    with pytest.raises(Exception, match="counts_per_rev"):
        make("good", counts_per_rev=-3)
    with pytest.raises(Exception, match="bogus"):
        make("good", bogus=1)


@pytest.mark.parametrize("stage", ["configure", "activate"])
def test_failure_while_coming_up_leaves_nothing_active(test_plugins, stage: str) -> None:  # type: ignore[no-untyped-def]
    d = make(f"fail-{stage}")
    axis = test_plugins.AXES["default"]
    with pytest.raises(DriverError, match=f"fail-{stage}: {stage} failed"):
        d.configure()
        d.activate()
    assert d.state is DriverState.FAULT
    assert axis.effort == 0.0 and not axis.enabled
    with pytest.raises(DriverInactiveError):
        d.write_effort(1.0)
    assert axis.writes == []
    d.close()
    assert d.state is DriverState.CLOSED


def test_failure_while_deactivating_still_zeroes(test_plugins) -> None:  # type: ignore[no-untyped-def]
    d = make("fail-deactivate")
    axis = test_plugins.AXES["default"]
    d.configure()
    d.activate()
    d.write_effort(0.9)
    with pytest.raises(DriverError, match="deactivate failed"):
        d.deactivate()
    assert d.state is DriverState.FAULT and axis.effort == 0.0 and not axis.enabled
    d.close()
    assert d.state is DriverState.CLOSED


def test_failure_while_closing_is_recorded_not_raised(test_plugins) -> None:  # type: ignore[no-untyped-def]
    d = make("fail-close")
    axis = test_plugins.AXES["default"]
    d.configure()
    d.activate()
    d.write_effort(-0.7)
    d.close()
    assert d.state is DriverState.CLOSED and axis.effort == 0.0
    assert d.last_error is not None and "close failed" in d.last_error


@pytest.mark.parametrize("stage", ["read", "write"])
def test_io_failure_faults_and_zeroes(test_plugins, stage: str) -> None:  # type: ignore[no-untyped-def]
    d = make(f"fail-{stage}")
    axis = test_plugins.AXES["default"]
    d.configure()
    d.activate()
    axis.effort = 0.8  # as if a previous write had succeeded
    with pytest.raises(DriverError, match=f"{stage} failed"):
        if stage == "read":
            d.read()
        else:
            d.write_effort(0.5)
    assert d.state is DriverState.FAULT and axis.effort == 0.0 and not axis.enabled
    with pytest.raises(DriverInactiveError):
        d.write_effort(0.5)


def test_safe_stop_on_half_built_driver_never_raises(test_plugins) -> None:  # type: ignore[no-untyped-def]
    cls = load("fail-init")
    with pytest.raises(RuntimeError, match="init failed on purpose"):
        cls({}, _Clock())
    half = cls.__new__(cls)  # __init__ never ran
    half.safe_stop()
    half.close()
    assert half.state is DriverState.CLOSED
