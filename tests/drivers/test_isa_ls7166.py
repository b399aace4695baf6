"""LS7166 register model: registers, byte pointer, wrap, flags, x1/x2/x4 decoding."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.emulators.ls7166 import (
    LS7166,
    QUAD_TABLE,
    PC7166Board,
    QuadratureSignal,
    decoded_counts,
)


def reference_decode(phases: list[int], mode: int) -> int:
    """Edge-by-edge decoder: walk every A/B transition with a state table."""
    count = 0
    for a, b in itertools.pairwise(phases):
        step = 1 if b > a else -1
        for n in range(a, b, step):
            (a0, b0), (a1, b1) = QUAD_TABLE[n % 4], QUAD_TABLE[(n + step) % 4]
            assert (a0 != a1) + (b0 != b1) == 1  # one signal changes per edge
            if (
                mode == 3
                or (mode == 2 and a0 != a1)
                or (mode == 1 and a0 != a1 and (a1 == 1 if step > 0 else a0 == 1) and b0 == 0)
            ):
                count += step
    return count


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-50, 50), min_size=2, max_size=12), st.sampled_from([1, 2, 3]))
def test_closed_form_equals_edge_by_edge_decoding(phases, mode):
    total = decoded_counts(phases[-1], mode) - decoded_counts(phases[0], mode)
    assert total == reference_decode(phases, mode)


class Pos:
    def __init__(self) -> None:
        self.p = 0.0

    def __call__(self, t_ns: int) -> float:
        return self.p


def chip_with(pos: Pos, mode: int = 3) -> LS7166:
    c = LS7166(QuadratureSignal(pos))
    c.sync(0)
    for b in (0x20, 0x04, 0x48, 0x80, 0xC0 | mode):
        c.write_control(b, 0)
    return c


def latch(c: LS7166) -> int:
    c.write_control(0x03, 0)
    return c.read_data(0) | c.read_data(0) << 8 | c.read_data(0) << 16


def test_x4_x2_x1_counts():
    for mode, expect in ((3, 400), (2, 200), (1, 100)):
        pos = Pos()
        c = chip_with(pos, mode)
        pos.p = 400.7
        assert latch(c) == expect


def test_inputs_disabled_do_not_count():
    pos = Pos()
    c = chip_with(pos)
    c.write_control(0x40, 0)  # ICR without 0x08
    pos.p = 100
    assert latch(c) == 0
    c.write_control(0x48, 0)
    pos.p = 150
    assert latch(c) == 50


def test_preset_transfer_and_byte_pointer_cycles():
    c = LS7166()
    c.write_control(0x01, 0)
    for b in (0x3C, 0xA5, 0x5A):
        c.write_data(b, 0)
    assert c.pr == 0x5AA53C
    c.write_control(0x08, 0)
    assert c.cntr == 0x5AA53C
    c.write_control(0x03, 0)
    assert [c.read_data(0) for _ in range(4)] == [0x3C, 0xA5, 0x5A, 0x3C]


def test_master_reset_clears_everything():
    c = LS7166()
    c.write_control(0x48, 0)
    c.write_control(0xC3, 0)
    c.write_data(7, 0)
    c.write_control(0x08, 0)
    c.write_control(0x20, 0)
    assert (c.icr, c.qr, c.pr, c.cntr, c.ol, c.ptr) == (0, 0, 0, 0, 0, 0)


def test_wrap_toggles_carry_borrow_and_sign():
    pos = Pos()
    c = chip_with(pos)
    c.cntr = 0xFFFFFE
    pos.p = 3
    c.sync(0)
    assert c.cntr == 1 and c.cyt == 1 and c.sign == 1 and c.up == 1
    assert c.read_status(0) & 0b11010 == 0b11010  # CYT b1, SIGN b3, U/D b4
    pos.p = 0
    c.sync(0)
    assert c.cntr == 0xFFFFFE and c.bwt == 1 and c.sign == 0 and c.up == 0


def test_compare_toggle_once_per_pass():
    pos = Pos()
    c = chip_with(pos)
    c.pr = 10
    pos.p = 20
    c.sync(0)
    assert c.compt == 1
    pos.p = 5
    c.sync(0)
    assert c.compt == 0
    c.write_control(0x10, 0)
    assert c.compt == 0


def test_unmodelled_modes_are_reported():
    c = LS7166()
    c.write_control(0x85, 0)
    assert "OCCR BCD count" in c.unmodelled() and "OCCR divide-by-N" in c.unmodelled()


def test_board_dispatches_data_and_control_ports():
    chips = [LS7166() for _ in range(4)]
    board = PC7166Board(chips, [(0, 2), (1, 3), (4, 6), (5, 7)])  # hal_stg map
    board.write(6, 0x01, 0)
    board.write(4, 0x77, 0)
    assert chips[2].pr == 0x77 and board.size == 8
    assert board.read(6, 0) == chips[2].osr()


def indexed_chip(pos: Pos, icr: int, pin: int | None) -> LS7166:
    """A chip whose encoder has an index at phase 0 (every 16000 edges) on ``pin``."""
    c = LS7166(QuadratureSignal(pos), index_pin=pin, index_period=16000)
    c.sync(0)
    for b in (0x20, 0x04, icr, 0x80, 0xC3):
        c.write_control(b, 0)
    return c


@pytest.mark.parametrize(
    ("icr", "pin", "after"),
    [
        (0x48, 4, 100),  # RCTR: the count snaps to 0 at the index
        (0x48, 3, 100),  # LCTR: snaps to PR, which is 0
        (0x68, 4, 100),  # bit 5 only changes pin 3: pin 4 still resets
        (0x68, 3, 200),  # hal_stg's setting for an index on pin 3: OL latched, CNTR kept
        (0x48, None, 200),  # no index wired
    ],
)
def test_index_on_pin_3_or_4_under_icr(icr: int, pin: int | None, after: int) -> None:
    pos = Pos()
    pos.p = -100.0
    c = indexed_chip(pos, icr, pin)
    pos.p = 100.0  # through the index at 0
    c.sync(0)
    assert latch(c) == after
    assert c.index_events == (0 if pin is None else 1)


def test_index_meets_are_counted_per_revolution_and_both_ways() -> None:
    pos = Pos()
    c = indexed_chip(pos, 0x48, 4)
    pos.p = 16000.5  # one revolution up: the pulse at 16000 (0 was the start, not met)
    c.sync(0)
    assert c.cntr == 0 and c.index_events == 1
    pos.p = 15990.0  # down, leaving the pulse phase: not met again
    c.sync(0)
    assert c.cntr == (-10) & 0xFFFFFF and c.index_events == 1
    pos.p = 16005.0  # up through it again
    c.sync(0)
    assert c.cntr == 5 and c.index_events == 2
    pos.p = 8000.0  # down through 16000, half a revolution
    c.sync(0)
    assert c.cntr == (-8000) & 0xFFFFFF and c.index_events == 3
    pos.p = 7000.0  # no pulse between
    c.sync(0)
    assert c.index_events == 3
    pos.p = -3.0  # down through 0: one event, at the last pulse met
    c.sync(0)
    assert c.cntr == (-3) & 0xFFFFFF and c.index_events == 4


def test_lltc_latches_ol_and_abgt_is_reported_unmodelled() -> None:
    pos = Pos()
    pos.p = -50.0
    c = indexed_chip(pos, 0x68, 3)
    pos.p = 30.0
    c.sync(0)
    assert c.ol == 50 and c.cntr == 80  # OL took CNTR at the pulse
    gate = indexed_chip(Pos(), 0x58, 4)
    assert "ICR bit 4 ABGT gate with an index on pin 4" in gate.unmodelled()


def test_bad_index_wiring_is_refused() -> None:
    with pytest.raises(ValueError, match="index_pin 2"):
        LS7166(index_pin=2)
