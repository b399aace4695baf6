"""When the engine dies, the supervisor zeroes the actuator through the driver's own safe
stop before it exits 1, and logs "output zero" only when it read the zero back.

Against the engine test double with the simulated ECP 220's output latch
(drivers.latch) as the actuator: a latch outlives the process that wrote it, as a DAC
does, so a dead engine leaves the pulse's effort in it exactly as it would on hardware.
The real engine process is killed in tests/daemon/test_daemon_e2e.py."""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import pytest
from daemon_harness import Harness, make_loaded

from aicd.config import LoadedConfig
from drivers.latch import OutputLatch
from drivers.sim.driver import SimParams


@pytest.fixture
def latch() -> Iterator[OutputLatch]:
    la = OutputLatch(f"test-{uuid.uuid4().hex[:12]}")
    yield la
    la.unlink()


def _sim_config(harness: Harness, latch_key: str) -> LoadedConfig:
    params = {"preset": "ecp220", "clock": "realtime", "output_latch": latch_key}
    base = make_loaded(harness.daemon)
    raw = {**base.raw, "driver": {"name": "sim", "params": params}}
    cfg = base.config.model_copy(
        update={"driver": base.config.driver.model_copy(update={"name": "sim", "params": params})}
    )
    return LoadedConfig(source="test.yaml", config=cfg, driver_params=SimParams(**params), raw=raw)


def _wait_exit(harness: Harness) -> int | None:
    assert harness.thread is not None
    harness.thread.join(60)
    assert not harness.thread.is_alive(), "the supervisor did not exit"
    return harness.exit_code


def test_engine_killed_mid_pulse_is_zeroed_by_the_supervisor(
    harness: Harness, latch: OutputLatch, capsys: pytest.CaptureFixture[str]
) -> None:
    harness.start(loaded=_sim_config(harness, latch.key))
    latch.set(1.0)  # the dead engine's last write: a full-voltage pulse
    harness.link.die(-9)
    assert _wait_exit(harness) == 1
    assert latch.get() == 0.0, "the actuator was left on"
    log = capsys.readouterr().out
    assert "engine process ended" in log
    assert "output zero (read back 0.0)" in log
    assert "it zeroed the output itself" not in log


def test_engine_hung_is_killed_then_zeroed(
    harness: Harness, latch: OutputLatch, capsys: pytest.CaptureFixture[str]
) -> None:
    harness.daemon["engine_stall_s"] = 0.2
    harness.start(loaded=_sim_config(harness, latch.key))
    latch.set(-1.0)
    harness.link.frozen = True  # alive but its heartbeat stopped
    assert _wait_exit(harness) == 1
    assert latch.get() == 0.0
    out = capsys.readouterr().out
    assert "engine heartbeat stopped" in out and "output zero (read back 0.0)" in out


def test_a_clean_engine_exit_is_not_reported_as_a_safe_stop(
    harness: Harness, latch: OutputLatch, capsys: pytest.CaptureFixture[str]
) -> None:
    harness.start(loaded=_sim_config(harness, latch.key))
    assert harness.stop() == 0
    out = capsys.readouterr().out
    assert "it zeroed the output itself" in out and "safe stop" not in out


def test_a_safe_stop_that_cannot_build_the_driver_is_a_failure(
    harness: Harness, capsys: pytest.CaptureFixture[str]
) -> None:
    harness.start()  # driver "fake": no such driver to build
    harness.link.die(-9)
    assert _wait_exit(harness) == 1
    out = capsys.readouterr().out
    assert "safe stop FAILED" in out and "output zero" not in out
