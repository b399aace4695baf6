"""The simulated drive's own CiA 402 state machine and OD behaviour (no host driver)."""

from __future__ import annotations

import struct
import uuid
from collections.abc import Iterator

import canopen
import pytest

from drivers.can_servo.cia402 import State
from drivers.can_servo.sim_drive import SimulatedDrive
from drivers.can_servo.sim_torque import TorqueRamp, end_ns, impulse, value_at


@pytest.fixture
def sim(monkeypatch: pytest.MonkeyPatch) -> Iterator[SimulatedDrive]:
    monkeypatch.setattr(canopen.Network, "NOTIFIER_SHUTDOWN_TIMEOUT", 0.0)
    d = SimulatedDrive(f"sim-{uuid.uuid4().hex[:8]}", 3)
    yield d
    d.close()


def cw(sim: SimulatedDrive, *words: int) -> State:
    for w in words:
        sim.node.set_data(0x6040, 0, struct.pack("<H", w))
    return sim.state


def test_enable_and_disable_paths(sim: SimulatedDrive) -> None:
    assert sim.state is State.SWITCH_ON_DISABLED
    assert cw(sim, 0x0E) is State.READY_TO_SWITCH_ON  # shutdown, bit 3 either way
    assert cw(sim, 0x07) is State.SWITCHED_ON
    assert cw(sim, 0x0F) is State.OPERATION_ENABLED
    assert cw(sim, 0x07) is State.SWITCHED_ON  # disable operation
    assert cw(sim, 0x0F, 0x00) is State.SWITCH_ON_DISABLED  # disable voltage
    assert cw(sim, 0x0F) is State.SWITCH_ON_DISABLED  # no skipping states


@pytest.mark.parametrize(
    ("option", "end"), [(2, State.SWITCH_ON_DISABLED), (6, State.QUICK_STOP_ACTIVE)]
)
def test_quick_stop_follows_0x605A(sim: SimulatedDrive, option: int, end: State) -> None:
    sim.node.set_data(0x605A, 0, struct.pack("<h", option))
    sim.node.set_data(0x6060, 0, struct.pack("<b", 4))
    cw(sim, 0x06, 0x07, 0x0F)
    sim.node.set_data(0x6071, 0, struct.pack("<h", 400))
    assert sim.applied_permille == 400  # profile torque: applied on reception
    assert cw(sim, 0x02) is end
    assert sim.applied_permille == 0


def test_fault_reset_needs_a_rising_edge(sim: SimulatedDrive) -> None:
    sim.inject_fault(0x3210)
    assert sim.state is State.FAULT and sim.emcy_sent == [0x3210]
    assert int(sim.node.sdo[0x603F].raw) == 0x3210
    assert cw(sim, 0x0F) is State.FAULT
    assert cw(sim, 0x80) is State.SWITCH_ON_DISABLED


def test_cst_applies_at_the_next_sync(sim: SimulatedDrive) -> None:
    sim.node.set_data(0x6060, 0, struct.pack("<b", 10))
    cw(sim, 0x06, 0x07, 0x0F)
    sim.node.set_data(0x6071, 0, struct.pack("<h", -300))
    assert sim.applied_permille == 0
    sim._on_sync(0x80, bytearray(), 0.0)
    assert sim.applied_permille == -300 and sim.applied[-1][2] == -300


def test_live_objects_by_sdo(sim: SimulatedDrive) -> None:
    assert int(sim.node.sdo[0x6041].raw) & 0x4F == 0x40
    assert int(sim.node.sdo[0x6502].raw) == 0x208
    assert int(sim.node.sdo[0x1018][1].raw) == 0xACD0


def test_profile_torque_ramps_at_0x6087_and_clamps_at_0x6072(sim: SimulatedDrive) -> None:
    sim.node.set_data(0x6060, 0, struct.pack("<b", 4))
    sim.node.set_data(0x6087, 0, struct.pack("<I", 10_000))  # per-mille per second
    sim.node.set_data(0x6072, 0, struct.pack("<H", 400))
    cw(sim, 0x06, 0x07, 0x0F)
    sim.node.set_data(0x6071, 0, struct.pack("<h", 500))
    seg = sim.ramp.segments[-1]
    assert (seg.v0, seg.target, seg.slope) == (0.0, 400, 10_000)  # clamped silently
    assert value_at(seg, seg.t0_ns + 20_000_000) == pytest.approx(200.0)  # 20 ms in
    assert end_ns(seg) - seg.t0_ns == 40_000_000  # 400 per-mille at 10/ms


def test_ramp_impulse_is_exact() -> None:
    ramp = TorqueRamp()
    ramp.set(0, 300, 10_000)  # 0 -> 300 in 30 ms
    ramp.set(10_000_000, 0, 10_000)  # cut at 10 ms (100 per-mille), back to 0 in 10 ms
    # triangle: 100 per-mille x 20 ms / 2 = 1.0 per-mille x s
    assert impulse(ramp.segments, 0, 50_000_000) == pytest.approx(1.0)
    step = TorqueRamp()
    step.set(0, 500, 0)  # slope 0: a step
    step.set(4_000_000, 0, 0)
    assert impulse(step.segments, 0, 10_000_000) == pytest.approx(2.0)


def test_a_sync_rpdo_waits_for_the_sync_and_inhibit_thins_tpdos(sim: SimulatedDrive) -> None:
    sim.node.sdo[0x1400][2].raw = 1  # RPDO1 synchronous
    sim.node.sdo[0x1800][3].raw = 300  # TPDO1 inhibit 30 ms
    sim.node.nmt.state = "OPERATIONAL"
    sim._load_pdos()
    assert sim._tpdo_inhibit_ns[1] == 30_000_000
    rpdo = sim.node.rpdo[1]
    rpdo.data = bytearray(struct.pack("<Hh", 0x06, 0))
    sim._on_rpdo(rpdo)
    assert sim.controlword == 0  # not yet: type 1 is taken at the SYNC
    sim._on_sync(0x80, bytearray(), 0.0)
    assert sim.controlword == 0x06 and sim.state is State.READY_TO_SWITCH_ON
    sent = dict(sim._tpdo_last_ns)
    sim._on_sync(0x80, bytearray(), 0.0)  # within 30 ms of the last: not sent again
    assert sim._tpdo_last_ns == sent
