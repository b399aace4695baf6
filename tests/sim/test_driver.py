"""SimDriver life cycle: nothing moves unless ACTIVE, safe_stop zeroes, counters unwrap."""

from __future__ import annotations

import math

import pytest

from drivers.base import DriverError, DriverInactiveError, DriverState
from drivers.registry import load
from drivers.sim.driver import SimDriver
from drivers.sim.layout import S_I, S_V


class ManualClock:
    def __init__(self) -> None:
        self.t_ns = 0

    def now_ns(self) -> int:
        return self.t_ns


def make(**params: object) -> tuple[SimDriver, ManualClock]:
    clock = ManualClock()
    cls = load("sim")
    assert cls is SimDriver
    drv = cls({"preset": "ecp220", "seed": 1, "clock": "virtual", **params}, clock)
    assert isinstance(drv, SimDriver)
    return drv, clock


def test_abilities_in_status_and_probe() -> None:
    drv, _clock = make()
    assert drv.has_motor_encoder is True and drv.has_current_sense is True
    assert drv.status()["abilities"] == {"motor_encoder": True, "current_sense": True}
    assert drv.probe()[0] == "axis: load encoder, motor encoder, current sense"
    drv.configure()
    assert not math.isnan(drv.read().current_a)


def test_reset_after_a_fault_resumes_the_plant_where_it_is() -> None:
    drv, clock = make(output_latch=None)
    clock.t_ns = 1_000_000
    drv.configure()
    drv.activate()
    drv.write_effort(1.0)
    clock.t_ns += 20_000_000
    moving = drv.read().load_counts
    assert moving > 0
    clock.t_ns -= 1  # a clock that went backwards: a fault, the effort zeroed
    with pytest.raises(DriverError, match="backwards"):
        drv.read()
    assert drv.state is DriverState.FAULT and drv.effort == 0.0
    with pytest.raises(DriverError, match="cannot activate from state fault"):
        drv.activate()
    clock.t_ns += 50_000_000
    drv.reset()
    assert drv.state is DriverState.INACTIVE and drv.effort == 0.0
    with pytest.raises(DriverInactiveError):
        drv.write_effort(0.5)
    assert drv.read().load_counts >= moving  # the same plant, coasted on: not rebuilt
    drv.activate()
    drv.write_effort(-0.5)
    assert drv.effort == -0.5
    assert drv.status()["resets"] == 1 and "backwards" in drv.status()["last_reset_fault"]
    drv.close()


def test_bad_params_rejected() -> None:
    with pytest.raises(ValueError, match="clock"):
        make(clock="wall")
    with pytest.raises(ValueError, match="extra"):
        make(colour="red")
    with pytest.raises(FileNotFoundError, match="nonexistent"):
        make(preset="nonexistent")


def test_nothing_moves_unless_active() -> None:
    drv, clock = make()
    with pytest.raises(DriverError):
        drv.read()
    drv.configure()
    with pytest.raises(DriverInactiveError):
        drv.write_effort(1.0)
    clock.t_ns += 200_000_000
    r = drv.read()
    assert (r.load_counts, r.motor_counts) == (0, 0)
    assert r.current_a == 0.0
    drv.activate()
    assert drv.effort == 0.0
    clock.t_ns += 100_000_000
    assert drv.read().load_counts == 0


def test_pulse_moves_and_safe_stop_zeroes() -> None:
    drv, clock = make()
    drv.configure()
    drv.activate()
    drv.write_effort(1.0)
    clock.t_ns += 5_000_000
    r = drv.read()
    assert r.current_a > 1.0
    assert drv.plant.state[S_V] == 10.0
    drv.safe_stop()
    assert drv.effort == 0.0
    clock.t_ns += 300_000_000
    r = drv.read()
    assert r.load_counts > 20
    assert abs(r.current_a) < 0.01
    assert drv.plant.state[S_V] == 0.0
    # motor and load agree at rest to within the belt wind-up
    assert abs(r.motor_counts - r.load_counts) < 20
    drv.deactivate()
    assert drv.state is DriverState.INACTIVE
    with pytest.raises(DriverInactiveError):
        drv.write_effort(0.5)
    drv.close()
    assert drv.status()["state"] == DriverState.CLOSED.value


def test_deactivate_zeroes_effort() -> None:
    drv, clock = make()
    drv.configure()
    drv.activate()
    drv.write_effort(-0.5)
    clock.t_ns += 1_000_000
    drv.deactivate()
    assert drv.effort == 0.0
    clock.t_ns += 100_000_000
    drv.read()
    assert abs(drv.plant.state[S_I]) < 1e-3


def test_bad_effort_changes_nothing() -> None:
    drv, _clock = make()
    drv.configure()
    drv.activate()
    drv.write_effort(0.25)
    for bad in (1.5, -2.0, math.nan):
        with pytest.raises(ValueError):
            drv.write_effort(bad)
        assert drv.effort == 0.25
    drv.close()


def test_negative_positions_unwrap() -> None:
    drv, clock = make(initial_load_counts=-5)
    drv.configure()
    assert drv.read().load_counts == -5
    drv.activate()
    drv.write_effort(-1.0)
    clock.t_ns += 30_000_000
    drv.write_effort(0.0)
    clock.t_ns += 400_000_000
    r = drv.read()
    assert r.load_counts < -100
    assert abs(r.motor_counts - r.load_counts) < 20


def test_compiled_plant_shares_state() -> None:
    drv, _clock = make()
    cp = drv.compiled_plant()
    adv, rd, state, params = cp.advance, cp.read, cp.state, cp.params
    assert state is drv.plant.state
    assert params is drv.plant.params
    import numpy as np

    out = np.zeros(3)
    adv(state, params, 0.02, 1.0)
    adv(state, params, 0.3, 0.0)
    rd(state, params, out)
    assert out[0] > 20


def test_clock_backwards_faults_and_zeroes() -> None:
    drv, clock = make()
    clock.t_ns = 1_000_000
    drv.configure()
    drv.activate()
    drv.write_effort(1.0)
    clock.t_ns = 0
    with pytest.raises(DriverError, match="backwards"):
        drv.read()
    assert drv.state is DriverState.FAULT
    assert drv.effort == 0.0


def test_close_zeroes_and_half_built_safe_stop() -> None:
    drv, clock = make()
    drv.configure()
    drv.activate()
    drv.write_effort(1.0)
    clock.t_ns += 2_000_000
    drv.close()
    assert drv.effort == 0.0
    half = SimDriver.__new__(SimDriver)  # __init__ never ran
    half.safe_stop()  # must not raise
    assert half.state is DriverState.UNCONFIGURED


def test_status_shows_plant_state() -> None:
    drv, _clock = make()
    st = drv.status()
    assert st["preset"] == "ecp220"
    assert {"current_a", "load_bristle_rad", "motor_volts"} <= set(st["plant"])


@pytest.mark.parametrize("preset", ["ecp220", "ecp220-spring"])
def test_compiled_plant_runs_the_presets_kernel(preset: str) -> None:
    """The engine's compiled loop gets the integrator with the spring only if the preset
    has one (drivers.sim.plant.advance_kernel_for); both presets hold 0 V after the cut."""
    from drivers.sim import plant as pl

    drv, _clock = make(preset=preset)
    sprung = preset == "ecp220-spring"
    expected = pl.plant_advance_sprung_hold if sprung else pl.plant_advance_hold
    assert drv.compiled_plant().advance is expected
