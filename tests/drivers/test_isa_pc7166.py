"""pc7166 driver against the LS7166 board emulator, under the emulated port-I/O layer."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicd.cli.cmd_probe import index_check
from drivers.base import DriverError, DriverFault, DriverState
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.isa import EmulatorParams, attach_pc7166
from drivers.emulators.source import ScriptedSource
from drivers.pc7166 import (
    PC7166Driver,
    PC7166Params,
    layout_offsets,
    sign_extend24,
    wrap_delta24,
)


def rig(vclock, pos, **params):
    """A pc7166 driver on an emulated board whose load/motor channels follow ``pos``."""
    p = PC7166Params.model_validate({"portio": {"backend": "emulated"}, **params})
    io = EmulatedPortIO(vclock)
    src = ScriptedSource(lambda t: (pos["load"], pos["motor"]))
    board = attach_pc7166(io, p.base, p.offsets, src, p.load_channel, p.motor_channel)
    return PC7166Driver(p, vclock, portio=io), io, board


def test_sign_extension_and_wrap_delta():
    assert sign_extend24(0x7FFFFF) == 2**23 - 1
    assert sign_extend24(0x800000) == -(2**23)
    assert sign_extend24(0xFFFFFF) == -1
    assert wrap_delta24(-(2**23), 2**23 - 1) == 1
    assert wrap_delta24(2**23 - 1, -(2**23)) == -1


def test_layouts():
    assert layout_offsets("hal_tiro") == [(0, 1), (2, 3), (4, 5), (6, 7)]
    assert layout_offsets("hal_stg") == [(0, 2), (1, 3), (4, 6), (5, 7)]


def test_init_sequence_is_the_consensus_one(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    drv, io, _board = rig(vclock, pos)
    log: list[tuple[str, int, int]] = []
    io.trace = lambda op, port, v: log.append((op, port, v))
    drv.configure()
    ctrl0 = [v for op, port, v in log if op == "w" and port == 0x301][:5]
    assert ctrl0 == [0x20, 0x04, 0x48, 0x80, 0xC3]
    # self-check on the load channel: 0x01, PR bytes LSB first, 0x08, latch 0x03
    data0 = [v for op, port, v in log if op == "w" and port == 0x300][:3]
    assert data0 == [0x3C, 0xA5, 0x5A]


def test_counts_follow_the_encoder_and_unwrap_across_24_bits(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    drv, _io, board = rig(vclock, pos, max_counts_per_sample=3000)
    drv.configure()
    assert drv.read()[:2] == (0, 0)
    # drive the load through +2^23 (wrap of the 24-bit counter) in legal steps
    for k in range(1, 1400):
        pos["load"] = k * 2999.0 * 2 + 0.5
        pos["motor"] = -k * 100.0 + 0.5
        vclock.advance_us(200)
        r = drv.read()
    assert r.load_counts == 1399 * 5998 and r.load_counts > 2**23
    assert r.motor_counts == -139900
    assert board.chips[0].cntr == (1399 * 5998) % 2**24  # the chip really wrapped
    assert math.isnan(r.current_a)


def test_inverted_channel_and_hal_stg_layout(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    drv, _io, _board = rig(vclock, pos, layout="hal_stg", load_channel=2, load_invert=True)
    drv.configure()
    pos["load"] = 123.5
    assert drv.read().load_counts == -123


def test_impossible_jump_is_a_fault(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    drv, _io, _board = rig(vclock, pos, max_counts_per_sample=1000)
    drv.configure()
    vclock.advance_us(100)
    pos["load"] = 50_000.0
    with pytest.raises(DriverFault, match="jumped 50000 counts"):
        drv.read()
    assert drv.state is DriverState.FAULT


def test_jump_limit_scales_with_the_time_since_the_last_read(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    drv, _io, _board = rig(vclock, pos, max_counts_per_sample=1000)
    drv.configure()
    vclock.advance_us(100 * 60)  # 60 samples without a read
    pos["load"] = 50_000.0
    assert drv.read().load_counts == 50_000


def test_absent_card_is_refused_at_configure(vclock):
    p = PC7166Params.model_validate({"portio": {"backend": "emulated"}, "base": 0x300})
    io = EmulatedPortIO(vclock)  # nothing mapped: every port reads 0xFF
    drv = PC7166Driver(p, vclock, portio=io)
    with pytest.raises(DriverError, match="no LS7166 answers"):
        drv.configure()
    assert drv.state is DriverState.FAULT


def test_wrong_board_map_is_refused(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    p = PC7166Params.model_validate({"portio": {"backend": "emulated"}, "layout": "hal_stg"})
    io = EmulatedPortIO(vclock)
    src = ScriptedSource(lambda t: (0.0, 0.0))
    attach_pc7166(io, 0x300, layout_offsets("hal_tiro"), src, 0, 1)  # card is hal_tiro
    with pytest.raises(DriverError, match="self-check"):
        PC7166Driver(p, vclock, portio=io).configure()
    assert pos


def test_no_actuator(vclock):
    pos = {"load": 0.0, "motor": 0.0}
    drv, _io, _board = rig(vclock, pos)
    drv.configure()
    drv.activate()
    with pytest.raises(DriverError, match="no actuator"):
        drv.write_effort(0.1)


def test_driver_from_config_builds_its_own_emulator(vclock):
    drv = PC7166Driver({"portio": {"backend": "emulated"}}, vclock)
    drv.configure()
    assert drv.read().load_counts == 0
    assert "self-check ok" in "\n".join(drv.probe())
    drv.close()
    drv.close()


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"layout": "explicit"}, "4 \\[data, control\\]"),
        ({"ports": [[0, 1]] * 4}, "only for layout explicit"),
        ({"motor_channel": 0}, "must differ"),
        ({"quadrature": 3}, "quadrature"),
        ({"max_counts_per_sample": 1 << 22}, "max_counts_per_sample"),
        ({"emulator": {}}, "only with portio.backend: emulated"),
        ({"lod_channel": 1}, "Extra inputs"),
    ],
)
def test_bad_params_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        PC7166Params.model_validate(bad)


class StallingClock:
    """Virtual time that jumps during a read (a preemption between two latches)."""

    def __init__(self) -> None:
        self.t_ns = 1_000_000
        self.stall_at: int | None = None
        self.calls = 0

    def now_ns(self) -> int:
        self.calls += 1
        if self.stall_at is not None and self.calls == self.stall_at:
            self.t_ns += 50_000_000  # 50 ms inside the read
        return self.t_ns


def test_a_stall_inside_a_read_is_not_an_impossible_jump():
    clock = StallingClock()
    p = PC7166Params.model_validate({"portio": {"backend": "emulated"}})
    io = EmulatedPortIO(clock)
    src = ScriptedSource(lambda t: (t / 1e4, t / 1e4))  # 100 counts/ms, always legal
    attach_pc7166(io, p.base, p.offsets, src, 0, 1)
    drv = PC7166Driver(p, clock, portio=io)
    drv.configure()
    clock.t_ns += 100_000
    drv.read()
    clock.stall_at = clock.calls + 3  # during the latch of the load channel
    clock.t_ns += 100_000
    r = drv.read()  # the motor latch sees 50 ms of motion: credited, no fault
    assert r.load_counts < 100 < 4500 < r.motor_counts  # latched before / after the stall
    assert drv.state is DriverState.INACTIVE


@settings(max_examples=100, deadline=None)
@given(st.integers(-(2**23), 2**23 - 1), st.lists(st.integers(-4000, 4000), max_size=60))
def test_unwrap_of_24_bit_readings_recovers_the_true_position(start, steps):
    true, raw_last, counts = start, sign_extend24(start), 0
    for s in steps:
        true += s
        raw = sign_extend24(true)  # what the 24-bit counter shows
        counts += wrap_delta24(raw, raw_last)
        raw_last = raw
    assert counts == true - start


def indexed_rig(vclock, speed_counts_s, icr, pin, start=-100.0):
    """pc7166 on an emulated board whose load encoder turns at ``speed_counts_s`` from
    ``start``, with its index (every 16000 counts, at 0) wired to LS7166 ``pin``."""
    p = PC7166Params.model_validate({"portio": {"backend": "emulated"}, "icr": icr})
    io = EmulatedPortIO(vclock)
    t0 = vclock.now_ns()
    src = ScriptedSource(lambda t: (start + speed_counts_s * (t - t0) / 1e9, 0.0))
    emu = EmulatorParams(index_pin=pin)
    board = attach_pc7166(io, p.base, p.offsets, src, p.load_channel, p.motor_channel, emu)
    return PC7166Driver(p, vclock, portio=io), board


@pytest.mark.parametrize(("icr", "pin", "snaps"), [(0x48, 4, True), (0x68, 3, False)])
def test_the_count_snaps_at_the_index_under_0x48_on_pin_4_and_not_under_0x68_on_pin_3(
    vclock, icr, pin, snaps
):
    drv, board = indexed_rig(vclock, 0.0, icr, pin)
    drv.configure()  # the load is at -100 counts: zero here
    src = board.chips[0].signal
    assert src is not None
    src.position = lambda t: 100.0  # turned 200 counts, through the index at 0
    vclock.advance_us(100)
    r = drv.read()
    assert board.chips[0].index_events == 1
    # a silent error (200 counts is within the jump limit): 100 counts lost under the snap
    assert r.load_counts == (100 if snaps else 200)


def test_a_revolution_through_a_resetting_index_is_a_jump_fault(vclock):
    drv, _board = indexed_rig(vclock, 16000 * 2.0, 0x48, 4, start=10.0)  # 2 rev/s
    drv.configure()
    with pytest.raises(DriverFault, match=r"jumped -159\d\d counts"):
        for _ in range(20000):  # 100 us samples; the pulse at 16000 snaps ~15990 counts
            vclock.advance_us(100)
            drv.read()


@pytest.mark.parametrize(
    ("icr", "pin", "speed", "verdict"),
    [
        (0x48, 4, 20000.0, "FAILED"),
        (0x68, 3, 20000.0, "ok"),
        (0x48, None, 20000.0, "ok"),
        (0x48, 4, 0.0, "INCONCLUSIVE"),
    ],
)
def test_probe_index_check(vclock, icr, pin, speed, verdict):
    drv, _board = indexed_rig(vclock, speed, icr, pin, start=-3000.0)
    drv.configure()
    drv_p = drv.params
    assert drv_p.max_counts_per_sample == 4000  # the 1 ms snap of 16000 would not trip it
    ok, lines = index_check(drv.read, lambda s: vclock.advance_us(s * 1e6), 2.0, 1e-3, 16000, 500)
    text = "\n".join(lines)
    assert verdict in text and ok is (verdict == "ok")
    if verdict == "FAILED":
        assert "load count stepped" in text and "icr: 0x68" in text


@pytest.mark.parametrize("motor_channel", [1, None])
def test_abilities_follow_the_motor_channel(vclock, motor_channel):
    pos = {"load": 0.0, "motor": 0.0}
    drv, _io, _board = rig(vclock, pos, motor_channel=motor_channel)
    assert drv.has_motor_encoder is (motor_channel is not None) and not drv.has_current_sense
    drv.configure()
    pos.update(load=200.5, motor=300.5)
    vclock.advance_us(100)
    r = drv.read()
    assert math.isnan(r.current_a)
    # without a motor encoder the motor count repeats the load count (a rigid axis)
    assert (r.load_counts, r.motor_counts) == ((200, 300) if motor_channel else (200, 200))
    assert drv.status()["abilities"]["motor_encoder"] is (motor_channel is not None)
    drv.close()
