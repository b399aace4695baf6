"""Register-level model of the LSI LS7166 24-bit quadrature counter and the PC7166 board.

Chip model (HARDWARE.md section 1; 'model assumption' marks what the data sheet leaves open)
    control write (C/D=1), family by D7..D6:
      00 MCR  bit0 reset byte pointer, bit1 CNTR->OL, bit2 reset CNTR, bit3 PR->CNTR,
              bit4 reset compare flag, bit5 master reset (all registers and flags to 0).
              Combined bits act in the order master reset, pointer, CNTR reset, PR->CNTR,
              latch, compare reset.
      01 ICR  stored (6 bits); bit3 (0x08) enables the A/B inputs: while clear, edges move the
              signal but do not count. Bits 5 and 4 choose what pins 3 and 4 do with an
              index wired to them (HARDWARE.md 1.4; GreenSpring ls7166.h ARM_POS_LATCH 0x20,
              ARM_POS_CLEAR 0x00; hal_stg's 0x68 "OL Load (P3)"):
                pin 3, bit5 = 0: LCTR, CNTR <- PR      bit5 = 1: LLTC, OL <- CNTR
                pin 4, bit4 = 0: RCTR, CNTR <- 0       bit4 = 1: ABGT, an A/B count gate
              ABGT's polarity is UNCONFIRMED and *not modelled* (``unmodelled`` reports it
              when an index is on pin 4). Bits 0..2 are stored only.
      10 OCCR stored; bit0 BCD and bit2 divide-by-N are *not modelled* (binary wrap-around
              counting is always used; ``unmodelled`` reports which were requested).
      11 QR   bits1..0: 1 = x1, 2 = x2, 3 = x4; 0 (non-quadrature, UNCONFIRMED) counts nothing.
    data write (C/D=0): PR[ptr] = byte, ptr += 1 (cycling 0,1,2,0: model assumption).
    data read  (C/D=0): OL[ptr], ptr += 1 (same pointer).
    control read: OSR = BWT b0 | CYT b1 | COMPT b2 | SIGN b3 | U/D b4 (bit order inferred
              from the data sheet's listing order, UNCONFIRMED); bits 7..5 read 0.

Counting from the quadrature signal
    The input is a :class:`QuadratureSignal`: position ``p`` (float, x4 edges) gives the
    phase ``n = floor(p)`` and (A, B) = ((0,0), (1,0), (1,1), (0,1))[n mod 4]. A changes at
    boundaries into odd n, B into even n. Net counts between phases n0 and n1 are
    ``f(n1) - f(n0)`` with f(n) = n (x4), ceil(n/2) (x2: A edges only), ceil(n/4) (x1: the
    A edge into n = 1 mod 4), which equals edge-by-edge decoding of every A/B transition in
    between (tested against an explicit state-table decoder). CNTR wraps modulo 2^24; each
    wrap up toggles CYT and sets SIGN, each wrap down toggles BWT and clears SIGN; COMPT
    toggles once per pass of CNTR through PR. The input is sampled at every control-port
    access (``t_ns`` from the emulated bus), so the count is exact at the moment of a latch,
    reset or transfer; data-port accesses touch only PR/OL and need no sample.

Index (optional, ``index_pin`` 3 or 4): one pulse per revolution, at phases
``index_offset + k * index_period`` (x4 edges). Moving from phase n0 to n1, the pulse is
met when such a phase lies in (n0, n1] (up) or [n1, n0) (down); the pin's function acts
once, at the last pulse met in the direction of travel, between counting the edges before
it and the edges after it. So under RCTR a turn through the index leaves CNTR = the edges
counted since the pulse: the count "snaps" to 0 there, once per revolution.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

MASK24 = 0xFFFFFF
QUAD_TABLE = ((0, 0), (1, 0), (1, 1), (0, 1))


class QuadratureSignal:
    """A/B outputs of an incremental encoder whose position (x4 edges) is ``position(t_ns)``."""

    def __init__(self, position: Callable[[int], float]) -> None:
        self.position = position

    def phase(self, t_ns: int) -> int:
        return math.floor(self.position(t_ns))

    def ab(self, t_ns: int) -> tuple[int, int]:
        return QUAD_TABLE[self.phase(t_ns) % 4]


def decoded_counts(phase: int, mode: int) -> int:
    """Cumulative decoded count at ``phase`` for QR mode 1 (x1), 2 (x2), 3 (x4); 0 -> 0."""
    if mode == 3:
        return phase
    if mode == 2:
        return -((-phase) // 2)
    if mode == 1:
        return -((-phase) // 4)
    return 0


class LS7166:
    """One LS7166 chip; ``write_control``/``write_data``/``read_data``/``read_status``."""

    def __init__(
        self,
        signal: QuadratureSignal | None = None,
        index_pin: int | None = None,
        index_period: int = 16000,
        index_offset: int = 0,
    ) -> None:
        if index_pin not in (None, 3, 4):
            raise ValueError(f"LS7166: index_pin {index_pin!r} (expected 3, 4 or None)")
        if index_period < 1:
            raise ValueError(f"LS7166: index_period {index_period} (expected >= 1)")
        self.signal = signal
        self.index_pin = index_pin
        self.index_period = index_period
        self.index_offset = index_offset
        self.index_events = 0
        self._phase: int | None = None
        self.master_reset()

    def master_reset(self) -> None:
        self.mcr = 0
        self.icr = 0
        self.occr = 0
        self.qr = 0
        self.pr = 0
        self.cntr = 0
        self.ol = 0
        self.ptr = 0
        self.bwt = self.cyt = self.compt = self.sign = 0
        self.up = 1

    # -- input -------------------------------------------------------------------------
    def sync(self, t_ns: int) -> None:
        """Count the edges the signal made since the last access."""
        if self.signal is None:
            return
        n = self.signal.phase(t_ns)
        old = self._phase
        self._phase = n
        if old is None or n == old:
            return
        pulse = self._index_met(old, n)
        if pulse is None:
            self._count_edges(old, n)
            return
        self._count_edges(old, pulse)
        self._index()
        self._count_edges(pulse, n)

    def _count_edges(self, n0: int, n1: int) -> None:
        if not (self.icr & 0x08):
            return  # A/B inputs disabled
        delta = decoded_counts(n1, self.qr) - decoded_counts(n0, self.qr)
        if delta:
            self._count(delta)

    def _index_met(self, n0: int, n1: int) -> int | None:
        """The last index phase met going from n0 to n1, or None."""
        if self.index_pin is None:
            return None
        per, off = self.index_period, self.index_offset
        if n1 > n0:
            last = off + ((n1 - off) // per) * per  # largest index phase <= n1
            return last if last > n0 else None
        first = off - ((off - n1) // per) * per  # smallest index phase >= n1
        return first if first < n0 else None

    def _index(self) -> None:
        """The index pulse on pin 3 or 4, as ICR bits 5/4 make that pin act."""
        self.index_events += 1
        if self.index_pin == 3:
            if self.icr & 0x20:
                self.ol = self.cntr  # LLTC
            else:
                self.cntr = self.pr  # LCTR
        elif self.index_pin == 4 and not self.icr & 0x10:
            self.cntr = 0  # RCTR

    def _count(self, delta: int) -> None:
        raw = self.cntr + delta
        wraps = raw >> 24
        if wraps > 0:
            self.cyt ^= wraps & 1
            self.sign = 1
        elif wraps < 0:
            self.bwt ^= (-wraps) & 1
            self.sign = 0
        lo, hi = (self.cntr, raw) if delta > 0 else (raw, self.cntr)
        # passes through PR: values v = pr + k*2^24 with lo < v <= hi (up) or lo <= v < hi
        if delta > 0:
            passes = (hi - self.pr) // (1 << 24) - (lo - self.pr) // (1 << 24)
        else:
            passes = (hi - 1 - self.pr) // (1 << 24) - (lo - 1 - self.pr) // (1 << 24)
        self.compt ^= passes & 1
        self.up = 1 if delta > 0 else 0
        self.cntr = raw & MASK24

    # -- bus ---------------------------------------------------------------------------
    def write_control(self, value: int, t_ns: int) -> None:
        self.sync(t_ns)
        family, bits = value >> 6, value & 0x3F
        if family == 0:
            self.mcr = bits
            if bits & 0x20:
                self.master_reset()
            if bits & 0x01:
                self.ptr = 0
            if bits & 0x04:
                self.cntr = 0
            if bits & 0x08:
                self.cntr = self.pr
            if bits & 0x02:
                self.ol = self.cntr
            if bits & 0x10:
                self.compt = 0
        elif family == 1:
            self.icr = bits
        elif family == 2:
            self.occr = bits
        else:
            self.qr = bits & 0x03
            if self.qr == 0:
                self.up = 1

    def write_data(self, value: int, t_ns: int) -> None:
        shift = 8 * self.ptr
        self.pr = (self.pr & ~(0xFF << shift) & MASK24) | ((value & 0xFF) << shift)
        self.ptr = (self.ptr + 1) % 3

    def read_data(self, t_ns: int) -> int:
        value = (self.ol >> (8 * self.ptr)) & 0xFF
        self.ptr = (self.ptr + 1) % 3
        return value

    def read_status(self, t_ns: int) -> int:
        self.sync(t_ns)
        return self.osr()

    def osr(self) -> int:
        """OSR without sampling the input."""
        return self.bwt | self.cyt << 1 | self.compt << 2 | self.sign << 3 | self.up << 4

    def unmodelled(self) -> list[str]:
        out = []
        if self.occr & 0x01:
            out.append("OCCR BCD count")
        if self.occr & 0x04:
            out.append("OCCR divide-by-N")
        if self.qr == 0:
            out.append("QR non-quadrature mode")
        if self.index_pin == 4 and self.icr & 0x10:
            out.append("ICR bit 4 ABGT gate with an index on pin 4")
        return out

    def status(self) -> dict[str, Any]:
        return {
            "icr": self.icr,
            "occr": self.occr,
            "qr": self.qr,
            "pr": self.pr,
            "cntr": self.cntr,
            "ol": self.ol,
            "ptr": self.ptr,
            "osr": self.osr(),
            "index_pin": self.index_pin,
            "index_events": self.index_events,
            "unmodelled": self.unmodelled(),
        }


class PC7166Board:
    """Four LS7166 chips at per-channel (data, control) offsets from the board base.

    ``ports[x] = (data_offset, control_offset)`` (the board map is UNCONFIRMED; the driver
    computes these from its ``layout`` option and the emulator is built from the same list).
    Offsets no channel uses read 0xFF.
    """

    def __init__(self, chips: Sequence[LS7166], ports: Sequence[tuple[int, int]]) -> None:
        if len(chips) != len(ports):
            raise ValueError("PC7166Board: one (data, control) offset pair per chip")
        self.chips = list(chips)
        self._by_offset: dict[int, tuple[LS7166, bool]] = {}
        for chip, (data, ctrl) in zip(self.chips, ports, strict=True):
            for off, is_ctrl in ((data, False), (ctrl, True)):
                if off in self._by_offset:
                    raise ValueError(f"PC7166Board: offset {off} used twice")
                self._by_offset[off] = (chip, is_ctrl)
        self.size = max(self._by_offset) + 1

    def status(self) -> dict[str, Any]:
        return {f"chip{i}": c.status() for i, c in enumerate(self.chips)}

    def read(self, offset: int, t_ns: int) -> int:
        hit = self._by_offset.get(offset)
        if hit is None:
            return 0xFF
        chip, is_ctrl = hit
        return chip.read_status(t_ns) if is_ctrl else chip.read_data(t_ns)

    def write(self, offset: int, value: int, t_ns: int) -> None:
        hit = self._by_offset.get(offset)
        if hit is None:
            return
        chip, is_ctrl = hit
        if is_ctrl:
            chip.write_control(value, t_ns)
        else:
            chip.write_data(value, t_ns)
