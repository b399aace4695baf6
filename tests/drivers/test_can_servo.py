"""can-servo driver against the simulated CiA 402 drive on python-can's virtual bus.

Each fault drill ends with the driver in FAULT and the actuator at zero: the simulated drive
applies no torque (0x6077 = 0) and has left OPERATION ENABLED.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import canopen
import pytest

from aicd.config import load_config
from drivers.base import DriverError, DriverFault, DriverState
from drivers.can_servo.driver import CanServoDriver, CanServoParams
from drivers.can_servo.sim_drive import SimulatedDrive

CONFIG = Path(__file__).resolve().parents[2] / "config"


class Mono:
    def now_ns(self) -> int:
        return time.monotonic_ns()


@pytest.fixture(autouse=True)
def fast_canopen(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(canopen.Network, "NOTIFIER_SHUTDOWN_TIMEOUT", 0.0)
    monkeypatch.setattr(canopen.Network, "NOTIFIER_CYCLE", 0.05)


def wait_until(cond: Callable[[], bool], timeout_s: float = 15.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def params(channel: str, **over: object) -> dict[str, object]:
    base: dict[str, object] = {
        "interface": "virtual",
        "channel": channel,
        "simulated_drive": {},
        "sync_period_us": 2000,
        "host_heartbeat_ms": 10,
        "drive_heartbeat_ms": 10,
        # generous: the simulated drive shares this process and a loaded machine (200 ms
        # consumer and 0.3 s SDO timeouts tripped at load average 15, 1 s ones at 17)
        "drive_consumer_timeout_ms": 3000,
        "drive_heartbeat_timeout_ms": 3000,
        "tpdo_timeout_ms": 3000,
        "sdo_timeout_s": 2.0,
        "boot_timeout_ms": 10000,
        "state_timeout_ms": 10000,
    }
    base.update(over)
    return base


@pytest.fixture
def channel() -> str:
    return f"test-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def drv(channel: str) -> Iterator[CanServoDriver]:
    d = CanServoDriver(params(channel), Mono())
    yield d
    d.close()


def active(d: CanServoDriver) -> SimulatedDrive:
    d.configure()
    d.activate()
    sim: SimulatedDrive = d.sim
    assert sim.status()["state"] == "OPERATION ENABLED"
    return sim


def stopped(sim: SimulatedDrive) -> bool:
    st = sim.status()
    return st["applied_permille"] == 0 and st["state"] != "OPERATION ENABLED"


def read_until_fault(d: CanServoDriver, timeout_s: float = 15.0) -> DriverFault:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            d.read()
        except DriverFault as exc:
            return exc
        time.sleep(0.005)
    raise AssertionError("no fault")


def test_boot_enable_pulse_and_back(drv: CanServoDriver) -> None:
    sim = active(drv)
    assert drv.op_mode == 10  # cyclic synchronous torque
    assert "identity 0x1018: vendor 0x0000ACD0" in "\n".join(drv.probe())
    drv.write_effort(0.5)
    assert wait_until(lambda: sim.status()["applied_permille"] == 500)
    sent = drv.frames_sent
    drv.write_effort(0.5)  # unchanged: nothing sent
    assert drv.frames_sent == sent
    assert wait_until(lambda: drv.read().load_counts > 20)
    drv.write_effort(0.0)
    assert wait_until(lambda: sim.status()["applied_permille"] == 0)
    drv.deactivate()
    assert sim.status()["state"] == "SWITCH ON DISABLED"
    drv.activate()  # and up again
    assert sim.status()["state"] == "OPERATION ENABLED"


def test_profile_torque_where_the_drive_lacks_cst(channel: str) -> None:
    d = CanServoDriver(params(channel, simulated_drive={"supports_cst": False}), Mono())
    try:
        sim = active(d)
        assert d.op_mode == 4 and sim.status()["mode"] == 4
        d.write_effort(-0.25)
        assert wait_until(lambda: sim.status()["applied_permille"] == -250)
    finally:
        d.close()


def test_drive_heartbeat_consumer_and_abort_option_are_set(drv: CanServoDriver) -> None:
    sim = active(drv)
    assert sim.status()["heartbeat_consumer"] == (127, 3000, False)
    assert int(sim.node.sdo[0x6007].raw) == 3
    assert int(sim.node.sdo[0x1006].raw) == 2000


def test_safe_stop_is_a_quick_stop(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.write_effort(0.8)
    assert wait_until(lambda: sim.status()["applied_permille"] == 800)
    drv.safe_stop()
    assert wait_until(lambda: stopped(sim))
    assert sim.status()["target_permille"] == 0


def test_emcy_faults_and_the_drive_is_stopped(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.write_effort(0.6)
    assert wait_until(lambda: sim.status()["applied_permille"] == 600)
    sim.inject_fault(0x2310)
    exc = read_until_fault(drv)
    assert "EMCY 0x2310" in str(exc)
    assert drv.state is DriverState.FAULT
    assert wait_until(lambda: stopped(sim) and sim.status()["target_permille"] == 0)


def test_drive_dropping_off_the_bus(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.write_effort(0.4)
    assert wait_until(lambda: sim.status()["applied_permille"] == 400)
    sim.pull_cable()
    exc = read_until_fault(drv)
    assert "heartbeat lost" in str(exc) or "no TPDO" in str(exc)
    # nothing reaches the drive now: its own heartbeat consumer must stop it
    assert wait_until(lambda: stopped(sim))
    assert sim.status()["heartbeat_consumer"][2] is True


def test_host_dying_makes_the_drive_stop_itself(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.write_effort(0.7)
    assert wait_until(lambda: sim.status()["applied_permille"] == 700)
    drv._hb_task.stop()  # the host process froze: no heartbeat, no frames
    drv.network.sync.stop()
    assert wait_until(lambda: stopped(sim))
    assert 0x8130 in sim.status()["emcy_sent"]


def test_malformed_tpdo_faults(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.write_effort(0.3)
    sim.set_garbage_tpdo(True)
    exc = read_until_fault(drv)
    assert "malformed TPDO" in str(exc)
    sim.set_garbage_tpdo(False)
    assert wait_until(lambda: stopped(sim))


@pytest.mark.parametrize(
    ("cob", "data", "expect"),
    [
        (0x201, b"\x0f", "EMCY 0x8210"),  # RPDO shorter than its mapping: the drive objects
        (0x701, b"", "malformed heartbeat"),
        (0x081, b"\x00\x10", "malformed EMCY"),
        (0x181, b"\x27\x02\x00", "malformed TPDO"),
    ],
)
def test_malformed_frames_fault(
    drv: CanServoDriver, channel: str, cob: int, data: bytes, expect: str
) -> None:
    sim = active(drv)
    drv.write_effort(0.5)
    assert wait_until(lambda: sim.status()["applied_permille"] == 500)
    with can.Bus(interface="virtual", channel=channel) as rogue:
        rogue.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
    exc = read_until_fault(drv)
    assert expect in str(exc)
    assert wait_until(lambda: stopped(sim))


def test_no_drive_on_the_bus(channel: str) -> None:
    p = params(channel, simulated_drive=None, boot_timeout_ms=50)
    d = CanServoDriver(p, Mono())
    with pytest.raises(DriverError, match="no boot-up frame from node 1"):
        d.configure()
    assert d.state is DriverState.FAULT
    d.close()


@pytest.mark.parametrize("allow", [False, True])
def test_a_drive_found_in_fault(channel: str, allow: bool) -> None:
    sim = SimulatedDrive(channel, 1)
    sim.inject_fault(0x5000)  # before the host was there: its EMCY went unseen
    d = CanServoDriver(params(channel, simulated_drive=None, auto_fault_reset=allow), Mono())
    try:
        d.configure()  # inputs work; the FAULT survives the communication reset
        assert "state FAULT" in "\n".join(d.probe())
        if allow:
            d.activate()
            assert sim.status()["state"] == "OPERATION ENABLED"
        else:
            with pytest.raises(DriverError, match="in FAULT; reset it"):
                d.activate()
            assert sim.status()["state"] == "FAULT"
    finally:
        d.close()
        sim.close()


def test_close_is_clean_and_idempotent(channel: str) -> None:
    d = CanServoDriver(params(channel), Mono())
    sim = active(d)
    d.write_effort(0.2)
    d.close()
    assert stopped(sim)
    d.close()
    d.safe_stop()  # after close: does nothing, raises nothing


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"simulated_drive": {}}, "needs interface: virtual"),
        ({"host_node_id": 1}, "must differ"),
        ({"host_heartbeat_ms": 200}, "must exceed host_heartbeat_ms"),
        ({"abort_connection_option": 0}, "abort_connection_option"),
        ({"sync_period_us": 10}, "sync_period_us"),
        ({"mode": "csp"}, "mode"),
        ({"nodeid": 2}, "Extra inputs"),
    ],
)
def test_bad_params_are_refused(bad: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CanServoParams.model_validate(bad)


@pytest.mark.parametrize("name", ["can-servo-simulated.yaml", "can-servo.yaml"])
def test_config_files_validate(name: str) -> None:
    assert load_config(CONFIG / name).config.driver.name == "can-servo"


def test_simulated_config_runs_with_the_ecp220_plant() -> None:
    loaded = load_config(CONFIG / "can-servo-simulated.yaml")
    p = loaded.driver_params.model_copy(update={"channel": f"cfg-{uuid.uuid4().hex[:8]}"})
    d = CanServoDriver(p, Mono())
    try:
        active(d)
        d.write_effort(1.0)
        assert wait_until(lambda: d.read().load_counts > 10)
        d.write_effort(0.0)
    finally:
        d.close()


def test_safe_stop_on_a_half_built_driver() -> None:
    d = CanServoDriver.__new__(CanServoDriver)
    d.safe_stop()  # __init__ never ran: nothing to stop, nothing raised
    d2 = CanServoDriver(params("never-connected"), Mono())
    d2.safe_stop()
    d2.close()


def test_standalone_safe_stop_stops_a_running_drive(channel: str) -> None:
    sim = SimulatedDrive(channel, 1)
    running = CanServoDriver(params(channel, simulated_drive=None), Mono())
    try:
        running.configure()
        running.activate()
        running.write_effort(0.3)
        assert wait_until(lambda: sim.status()["applied_permille"] == 300)
        # what `aicd safe-stop` does when the daemon is wedged: a fresh, unconfigured driver
        rescuer = CanServoDriver(params(channel, simulated_drive=None), Mono())
        rescuer.safe_stop()
        assert rescuer.last_error is None
        assert wait_until(lambda: stopped(sim) and sim.status()["target_permille"] == 0)
        rescuer.close()
    finally:
        running.close()
        sim.close()


def test_standalone_safe_stop_reports_a_silent_bus(channel: str) -> None:
    d = CanServoDriver(params(channel, simulated_drive=None, sdo_timeout_s=0.05), Mono())
    d.safe_stop()
    assert d.last_error is not None and "did not answer the quick-stop SDOs" in d.last_error


def test_a_drive_that_reboots_is_a_fault(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.write_effort(0.5)
    assert wait_until(lambda: sim.status()["applied_permille"] == 500)
    sim.boot()  # power glitch: boot-up frame, defaults, PRE-OPERATIONAL
    exc = read_until_fault(drv)
    assert "NMT state" in str(exc) or "no TPDO" in str(exc) or "left OPERATION" in str(exc)
    assert stopped(sim)


def test_missing_eds_and_unknown_interface_are_clear_errors(tmp_path: Path) -> None:
    d = CanServoDriver(params("x", simulated_drive=None, eds=str(tmp_path / "drive.eds")), Mono())
    with pytest.raises(DriverError, match="cannot load the drive's EDS"):
        d.configure()
    d.close()
    d2 = CanServoDriver(params("x", simulated_drive=None, interface="nosuchbus"), Mono())
    with pytest.raises(DriverError, match="cannot open python-can interface 'nosuchbus'"):
        d2.configure()
    d2.close()


# the receive thread dies with the bus (as python-can's does when an adapter goes away)
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_bus_that_refuses_frames_is_a_fault(drv: CanServoDriver) -> None:
    sim = active(drv)
    drv.network.bus.shutdown()  # the adapter went away (USB unplugged, bus-off)
    with pytest.raises(DriverFault, match="bus refused the RPDO"):
        drv.write_effort(0.2)
    assert drv.state is DriverState.FAULT
    assert drv.last_error is not None  # safe_stop could not reach the bus: recorded, no raise
    assert wait_until(lambda: stopped(sim))  # the drive stops itself (host heartbeat lost)


def test_reset_reconnects_and_the_drive_can_be_enabled_again(channel: str) -> None:
    sim = SimulatedDrive(channel, 1)
    d = CanServoDriver(params(channel, simulated_drive=None, auto_fault_reset=True), Mono())
    try:
        d.configure()
        d.activate()
        d.write_effort(0.5)
        assert wait_until(lambda: sim.status()["applied_permille"] == 500)
        sim.inject_fault(0x2310)
        assert "EMCY 0x2310" in str(read_until_fault(d))
        assert d.state is DriverState.FAULT
        assert wait_until(lambda: sim.status()["applied_permille"] == 0)
        with pytest.raises(DriverError, match="cannot activate from state fault"):
            d.activate()
        d.reset()  # bus closed and opened again, the EMCY of the old link forgotten
        assert d.state is DriverState.INACTIVE and d.status()["emcy"] == []
        assert sim.status()["applied_permille"] == 0
        d.activate()  # the fault-reset edge, then OPERATION ENABLED
        assert sim.status()["state"] == "OPERATION ENABLED"
        d.write_effort(-0.2)
        assert wait_until(lambda: sim.status()["applied_permille"] == -200)
        assert d.status()["resets"] == 1 and "0x2310" in d.status()["last_reset_fault"]
    finally:
        d.close()
        sim.close()
