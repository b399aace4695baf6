"""When the engine dies, the supervisor zeroes the actuator through the driver's own safe
stop before it exits 1, and logs "output zero" only when it read the zero back.

Against the engine test double with the simulated ECP 220's output latch
(drivers.latch) as the actuator: a latch outlives the process that wrote it, as a DAC
does, so a dead engine leaves the pulse's effort in it exactly as it would on hardware.
The real engine process is killed in tests/daemon/test_daemon_e2e.py."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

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


def test_can_servo_left_on_by_a_dead_engine_is_quick_stopped_by_the_safe_stop() -> None:
    """CiA 402 on the virtual bus: the drive lives outside the 'engine' (as a real one
    does); the engine's driver dies without a word (its heartbeat and SYNC stop, nothing
    is zeroed); the drive's own host-loss stop is set 10 s out, so only the supervisor's
    safe stop (aicd.safestop: a fresh driver's quick-stop SDOs) can stop it in time."""
    import time

    from aicd.safestop import safe_stop_driver
    from drivers.can_servo.driver import CanServoDriver, CanServoParams
    from drivers.can_servo.sim_drive import SimulatedDrive

    channel = f"death-{uuid.uuid4().hex[:8]}"
    params = CanServoParams(
        interface="virtual", channel=channel, sync_period_us=2000, host_heartbeat_ms=10,
        drive_heartbeat_ms=10, drive_consumer_timeout_ms=10_000,
        drive_heartbeat_timeout_ms=500, tpdo_timeout_ms=500,
    )  # fmt: skip
    drive = SimulatedDrive(channel)

    class Mono:
        def now_ns(self) -> int:
            return time.monotonic_ns()

    engine_driver = CanServoDriver(params, Mono())
    try:
        engine_driver.configure()
        engine_driver.activate()
        engine_driver.write_effort(0.9)
        deadline = time.monotonic() + 5
        while drive.status()["applied_permille"] != 900:
            assert time.monotonic() < deadline, "the pulse never reached the drive"
            time.sleep(0.005)
        # the engine process dies: its threads stop mid-air, nothing zeroes
        engine_driver._stop_task(engine_driver._hb_task)
        engine_driver._stop_task(engine_driver.network.sync._task)
        engine_driver.network.disconnect()
        time.sleep(0.1)
        assert drive.status()["applied_permille"] == 900, "the drive stopped by itself"
        t0 = time.monotonic()
        report = safe_stop_driver("can-servo", params)
        assert report.zeroed, report.message
        assert report.readback is None and "cannot read its output back" in report.message
        while drive.status()["applied_permille"] != 0:
            assert time.monotonic() - t0 < 2, "the drive kept its torque"
            time.sleep(0.005)
        assert drive.status()["state"] != "OPERATION ENABLED"
    finally:
        drive.close()


def test_a_failed_final_map_save_exits_1_and_leaves_no_temp_file(
    tiny_tmpfs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 11, failure 3: SIGTERM after a failed final save exited 0 and left a 0-byte
    map.json.tmp-PID behind."""
    import os

    state = tiny_tmpfs / "state"
    h = Harness(tiny_tmpfs.parent, state_dir=str(state), map_save_interval_s=3600.0)
    h.socket = str(tiny_tmpfs.parent / "s")
    h.daemon["socket_path"] = h.socket
    h.start()
    # fill the state dir's file system, then give the daemon a map to save
    fd = os.open(tiny_tmpfs / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError:
        pass
    finally:
        os.close(fd)
    h.call("move", {"reference": 100})  # learns: the map is dirty
    assert h.stop() == 1
    out = capsys.readouterr().out
    assert "the final map save failed" in out
    assert not [p for p in os.listdir(state) if ".tmp-" in p]
