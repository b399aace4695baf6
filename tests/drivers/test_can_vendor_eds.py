"""can-servo against object dictionaries nobody here wrote, and against variants of our own.

The third-party EDS files (tests/drivers/eds/SOURCES.md: where each comes from, its commit,
licence and sha256) run in the simulated drive's state machine: the driver must either
complete the whole cycle (configure, activate, pulse, deactivate, fault, host loss) or refuse
the drive by name before a frame is sent. Variants of ``sim_drive.eds`` (written into
tmp_path) cover what the third-party files may not: no host-loss watch at all, a truncated
PDO map, a drive default inhibit time, a slow enable, a drive in local control.
"""

from __future__ import annotations

import hashlib
import os
import re
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import canopen
import pytest

from drivers.base import DriverError, DriverFault
from drivers.can_servo.driver import CanServoDriver, CanServoParams
from drivers.can_servo.sim_drive import EDS_PATH, SimulatedDrive

# where the third-party files are: beside this file, or where AICD_THIRD_PARTY_EDS_DIR says
EDS_DIR = Path(os.environ.get("AICD_THIRD_PARTY_EDS_DIR") or Path(__file__).with_name("eds"))
THIRD_PARTY = {  # file -> sha256 of the upstream file (SOURCES.md)
    "e35.eds": "9bd986f09e0228562c0f43393251be63188908b60547b7a4b770ad6daf6dbaee",
    "cia402_slave.eds": "163e77a11b207be949b3178063ba6db97328763eb46af3e742453edbaaf197fd",
    "prbt_0_1.dcf": "7a632a60290d9658f94125ee5082cc2d486bc55308371b5ea98241a23da04ee1",
}


def third_party(name: str) -> str:
    path = EDS_DIR / name
    if not path.exists():
        pytest.skip(
            f"{name} is not in {EDS_DIR} (tests/drivers/eds/SOURCES.md says where to get it; "
            "AICD_THIRD_PARTY_EDS_DIR may point elsewhere)"
        )
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    assert digest == THIRD_PARTY[name], f"{name} is not the upstream file (sha256 {digest})"
    return str(path)


class Clock:
    def now_ns(self) -> int:
        return time.monotonic_ns()


@pytest.fixture(autouse=True)
def quick_shutdown(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(canopen.Network, "NOTIFIER_SHUTDOWN_TIMEOUT", 0.0)
    monkeypatch.setattr(canopen.Network, "NOTIFIER_CYCLE", 0.05)


def until(cond: Callable[[], bool], within_s: float = 3.0) -> bool:
    deadline = time.monotonic() + within_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


@pytest.fixture
def make() -> Iterator[Callable[..., CanServoDriver]]:
    made: list[CanServoDriver] = []

    def _make(eds: str | None = None, **over: object) -> CanServoDriver:
        p: dict[str, object] = {
            "interface": "virtual",
            "channel": f"eds-{uuid.uuid4().hex[:8]}",
            "eds": eds,
            "simulated_drive": over.pop("simulated_drive", {}),
            # generous watches: the simulated drive shares this process (and a loaded
            # machine) with the host; 200 ms, 1 s and 3 s watches tripped at load averages 12-17
            "sync_period_us": 2000,
            "host_heartbeat_ms": 10,
            "drive_heartbeat_ms": 10,
            "drive_consumer_timeout_ms": 3000,
            "guard_time_ms": 100,
            "life_time_factor": 60,
            "drive_heartbeat_timeout_ms": 6000,
            "tpdo_timeout_ms": 6000,
            "sdo_timeout_s": 2.0,
            "boot_timeout_ms": 10000,
            "state_timeout_ms": 10000,
        }
        p.update(over)
        d = CanServoDriver(p, Clock())
        made.append(d)
        return d

    yield _make
    for d in made:
        d.close()


def sim_of(d: CanServoDriver) -> SimulatedDrive:
    sim: SimulatedDrive = d.sim
    return sim


def variant(tmp_path: Path, drop: tuple[str, ...] = (), add: str = "", **subs: str) -> str:
    """sim_drive.eds without the sections ``drop`` (an object and its sub-indices), with
    ``add`` appended and each ``old=new`` of ``subs`` (keys: section names) applied."""
    text = Path(EDS_PATH).read_text()
    for index in drop:
        text = re.sub(rf"\[{index}(sub\d+)?\]\n(?:[^\[]*\n)*?(?=\[|\Z)", "", text)
    for section, change in subs.items():
        old, new = change.split("=>")
        head = f"[{section}]\n"
        start = text.index(head)
        end = text.find("\n[", start + 1)
        end = len(text) if end < 0 else end
        text = text[:start] + text[start:end].replace(old, new) + text[end:]
    out = tmp_path / "variant.eds"
    out.write_text(text + add)
    return str(out)


GUARDING = """
[100C]
ParameterName=Guard time
ObjectType=0x7
DataType=0x0006
AccessType=rw
DefaultValue=0
PDOMapping=0

[100D]
ParameterName=Life time factor
ObjectType=0x7
DataType=0x0005
AccessType=rw
DefaultValue=0
PDOMapping=0
"""


def whole_cycle(d: CanServoDriver, host_loss: str) -> None:
    """configure, activate, pulse, deactivate, activate, fault; each step checked on the
    simulated drive's own state."""
    d.configure()
    assert d.setup.host_loss == host_loss
    sim = sim_of(d)
    d.activate()
    assert sim.status()["state"] == "OPERATION ENABLED"
    d.write_effort(0.3)
    assert until(lambda: sim.status()["applied_permille"] == 300)
    assert until(lambda: d.status()["torque_actual_permille"] == 300)
    d.write_effort(0.0)
    assert until(lambda: sim.status()["applied_permille"] == 0)
    d.deactivate()
    assert sim.status()["state"] == "SWITCH ON DISABLED"
    d.activate()
    d.write_effort(-0.2)
    assert until(lambda: sim.status()["applied_permille"] == -200)
    sim.inject_fault(0x2310)
    with pytest.raises(DriverFault, match="0x2310"):
        assert until(lambda: d.read() is None, 3.0)
    assert sim.status()["applied_permille"] == 0 and sim.status()["state"] == "FAULT"


def host_dies(d: CanServoDriver) -> SimulatedDrive:
    """The host freezes with torque applied: no heartbeat, no guard, no SYNC, nothing."""
    d.configure()
    d.activate()
    sim = sim_of(d)
    d.write_effort(0.6)
    assert until(lambda: sim.status()["applied_permille"] == 600)
    if d._hb_task is not None:
        d._hb_task.stop()
    d.node.nmt.stop_node_guarding()
    d.network.sync.stop()
    assert until(lambda: sim.status()["applied_permille"] == 0, 20.0)
    assert sim.status()["state"] != "OPERATION ENABLED"
    assert 0x8130 in sim.status()["emcy_sent"]
    return sim


# -- third-party object dictionaries -----------------------------------------------------
@pytest.mark.parametrize("mode", ["cst", "pt"])
def test_canopen_e35_completes_the_cycle_with_node_guarding(
    make: Callable[..., CanServoDriver], mode: str
) -> None:
    # e35 has no 0x1016, 0x6007 or 0x605A: node guarding, and the drive's own reactions
    d = make(third_party("e35.eds"), mode=mode, abort_connection_option=None)
    whole_cycle(d, "node_guarding")
    assert int(d.node.sdo[0x1800][3].raw) == 0  # its default inhibit time is 100 ms
    if mode == "cst":
        assert d.setup.interpolation == (2, -3)  # 2 ms
        assert (int(d.node.sdo[0x60C2][1].raw), int(d.node.sdo[0x60C2][2].raw)) == (2, -3)
    else:
        assert d.setup.torque_slope == int(d.node.sdo[0x6087].raw) == 0xFFFF_FFFF
    text = "\n".join(d.probe())
    assert "absent: 0x1016 heartbeat consumer, 0x6007" in text
    assert "host-loss stop: node_guarding (drive stops 6000 ms" in text


def test_canopen_e35_stops_itself_when_the_host_dies(make: Callable[..., CanServoDriver]) -> None:
    sim = host_dies(make(third_party("e35.eds"), abort_connection_option=None))
    assert sim.status()["state"] == "FAULT"  # no 0x6007: the CiA 402 default, 1 = fault


def test_e35_refuses_options_it_has_no_object_for(make: Callable[..., CanServoDriver]) -> None:
    d = make(third_party("e35.eds"), quick_stop_option=2)
    with pytest.raises(DriverError, match=r"no 0x605A .*set quick_stop_option: null"):
        d.configure()
    assert d.sim is None  # refused before the bus was touched


@pytest.mark.parametrize(
    ("name", "modes"), [("cia402_slave.eds", "PP, PV, HM, CSP"), ("prbt_0_1.dcf", "PP, VL, IP")]
)
def test_drives_without_a_torque_mode_are_refused_by_name(
    make: Callable[..., CanServoDriver], name: str, modes: str
) -> None:
    d = make(third_party(name))
    with pytest.raises(DriverError, match=rf"no 0x6071 target torque.*modes: {modes}\).*CST"):
        d.configure()
    assert d.sim is None and d.network.bus is None  # not a frame sent


# -- variants of the simulated drive's own EDS -------------------------------------------
def test_node_guarding_where_the_drive_has_no_heartbeat_consumer(
    make: Callable[..., CanServoDriver], tmp_path: Path
) -> None:
    eds = variant(tmp_path, drop=("1016",), add=GUARDING)
    whole_cycle(make(eds), "node_guarding")
    sim = host_dies(make(eds))
    assert sim.status()["guarded"] and sim.status()["state"] == "SWITCH ON DISABLED"


def test_a_drive_with_no_host_loss_watch_is_refused_unless_told(
    make: Callable[..., CanServoDriver], tmp_path: Path
) -> None:
    eds = variant(tmp_path, drop=("1016",))
    with pytest.raises(DriverError, match=r"neither heartbeat consumer 0x1016:1 nor node guard"):
        make(eds).configure()
    d = make(eds, host_loss_stop="none")
    d.configure()
    assert "KEEPS ITS LAST TORQUE" in "\n".join(d.probe())
    with pytest.raises(DriverError, match="cannot stop the drive"):
        make(variant(tmp_path, add=""), host_loss_stop="node_guarding").configure()


def test_a_truncated_tpdo_map_is_refused(
    make: Callable[..., CanServoDriver], tmp_path: Path
) -> None:
    # one mapping slot, as ISD860's EDS: canopen's save() would write only the first entry
    eds = variant(tmp_path, drop=("1A00sub2", "1A00sub3", "1A00sub4"), **{"1A00": "=5=>=2"})
    with pytest.raises(DriverError, match=r"gives TPDO1 \(0x1A00\) 1 mapping entries"):
        make(eds).configure()
    # an EDS that claims three slots, a drive that keeps one: the read-back catches it
    d = make(simulated_drive={"tpdo_map_slots": 1})
    with pytest.raises(DriverError, match=r"TPDO1 mapping did not stick.*0x1A00:0 reads 1"):
        d.configure()


def test_a_drive_default_inhibit_time_is_cleared(
    make: Callable[..., CanServoDriver], tmp_path: Path
) -> None:
    eds = variant(tmp_path, **{"1800sub3": "DefaultValue=0=>DefaultValue=300"})  # 30 ms
    d = make(eds)
    d.configure()
    assert int(d.node.sdo[0x1800][3].raw) == 0
    seq = d._tpdo_seq
    assert until(lambda: d._tpdo_seq >= seq + 20, 1.0)  # one per 2 ms SYNC, not per 30 ms


def test_a_slow_enable_fits_the_default_timeout_and_not_a_short_one(
    make: Callable[..., CanServoDriver],
) -> None:
    assert CanServoParams().state_timeout_ms == 2000  # was 100 cycles: 100 ms at 1 ms SYNC
    assert CanServoParams(sync_period_us=1000).state_timeout_cycles == 2000
    d = make(simulated_drive={"enable_delay_ms": 150})  # the fixture allows 10 s (load)
    d.configure()
    d.activate()
    assert sim_of(d).status()["state"] == "OPERATION ENABLED"
    # a 1 s enable against 50 ms (far apart: one late TPDO may take 100s of ms here)
    short = make(simulated_drive={"enable_delay_ms": 1000}, state_timeout_ms=50)
    short.configure()
    with pytest.raises(DriverError, match=r"OPERATION ENABLED not reached.*50 ms"):
        short.activate()
    assert sim_of(short).status()["applied_permille"] == 0


def test_a_drive_in_local_control_is_refused(make: Callable[..., CanServoDriver]) -> None:
    d = make()
    d.configure()
    sim_of(d).remote = False
    seq = d._tpdo_seq
    assert until(lambda: d._tpdo_seq > seq + 1)
    with pytest.raises(DriverError, match=r"bit 9 \(remote\) clear"):
        d.activate()


def test_emcy_warnings_are_kept_and_errors_fault(make: Callable[..., CanServoDriver]) -> None:
    d = make()
    d.configure()
    d.activate()
    sim = sim_of(d)
    sim.send_warning(0x4210)  # temperature warning, error register 0
    assert until(lambda: bool(d.status()["emcy_warnings"]))
    assert "0x4210" in d.status()["emcy_warnings"][0]
    d.read()  # not a fault
    sim.inject_fault(0x3210)
    with pytest.raises(DriverFault, match=r"0x3210 .*register 0x01"):
        assert until(lambda: d.read() is None)


def test_max_torque_below_full_scale_is_refused(make: Callable[..., CanServoDriver]) -> None:
    with pytest.raises(DriverError, match=r"exceeds the drive's max torque 0x6072 = 1000"):
        make(effort_full_scale_permille=1500).configure()


def test_profile_torque_ramps_at_the_configured_slope(make: Callable[..., CanServoDriver]) -> None:
    d = make(mode="pt", torque_slope_permille_per_s=5000)
    d.configure()
    assert d.setup.torque_slope == 5000 == int(sim_of(d).node.sdo[0x6087].raw)
    d.activate()
    d.write_effort(0.3)
    sim = sim_of(d)
    assert until(lambda: sim.ramp.segments[-1].target == 300)
    seg = sim.ramp.segments[-1]
    assert seg.slope == 5000 and seg.v0 == 0.0  # 0 -> 300 per-mille takes 60 ms
    assert until(lambda: d.status()["torque_actual_permille"] == 300, 2.0)


def test_rpdo_every_sync_repeats_and_safe_stop_switches_the_repeat(
    make: Callable[..., CanServoDriver],
) -> None:
    d = make(rpdo_every_sync=True)
    d.configure()
    sim = sim_of(d)
    assert sim.node.rpdo[1].trans_type == 1
    d.activate()
    d.write_effort(0.4)
    assert until(lambda: sim.status()["applied_permille"] == 400)
    n = len(sim.received)
    assert until(lambda: len(sim.received) > n + 10)  # repeated without new writes
    d.safe_stop()
    assert until(lambda: sim.status()["applied_permille"] == 0)
    n = len(sim.received)
    assert until(lambda: len(sim.received) > n + 5)  # still repeating: the quick stop
    assert all(permille == 0 for _t, permille in sim.received[n:])
    assert sim.status()["state"] != "OPERATION ENABLED"


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"mode_timeout_ms": 100}, "mode_timeout_ms"),
        ({"host_loss_stop": "maybe"}, "host_loss_stop"),
        ({"torque_slope_permille_per_s": 0}, "torque_slope"),
        ({"host_loss_stop": "node_guarding", "life_time_factor": 1}, "life_time_factor"),
    ],
)
def test_bad_new_params_are_refused(bad: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CanServoParams.model_validate(bad)
