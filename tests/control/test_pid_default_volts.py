"""The daemon's default PID reads the source's gains as DAC volts, as the calibration does."""

from __future__ import annotations

import pytest

from aicd.bench.calibrate_closed import VOLTS_FULL_SCALE
from aicd.config import AicdConfig, DriverSection
from aicd.control.config import ControllerConfig, PIDConfig
from aicd.engine.config import EngineConfig
from aicd.engine.link import LocalEngineLink


def test_the_default_full_scale_is_the_dac_volts_of_the_calibration() -> None:
    assert PIDConfig().volts_full_scale == VOLTS_FULL_SCALE["dac"] == pytest.approx(10 / 5.08)


def _move(pid: PIDConfig) -> dict[str, object]:
    cfg = AicdConfig(
        driver=DriverSection(
            name="sim", params={"preset": "ecp220", "seed": 1, "clock": "virtual"}
        ),
        engine=EngineConfig(pid_max_s=2.0, watchdog_ms=0),
        controller=ControllerConfig(method="pid", pid=pid),
    )
    link = LocalEngineLink(cfg, samples=False)
    link.start()
    try:
        return link.move(2000, 1, "pid")
    finally:
        link.stop()


def test_the_default_pid_positions_the_simulated_rig_and_motor_volts_would_not() -> None:
    done = _move(PIDConfig())
    assert done["met"] is True and abs(int(done["y"]) - 2000) <= 1, done
    # the same gains read as motor volts (5.08x less gain) hunt at hundreds of counts
    hunting = _move(PIDConfig(volts_full_scale=10.0))
    assert hunting["met"] is False and abs(int(hunting["y"]) - 2000) > 10, hunting
