"""The simulated drive's own CiA 402 state machine and OD behaviour (no host driver)."""

from __future__ import annotations

import struct
import uuid
from collections.abc import Iterator

import canopen
import pytest

from drivers.can_servo.cia402 import State
from drivers.can_servo.sim_drive import SimulatedDrive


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
