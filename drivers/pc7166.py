"""US Digital PC7166: four LS7166 24-bit quadrature counters on an ISA card (port I/O).

Per channel x the card has a data port and a control port (the LS7166 C/D pin on an
address line). The board map is **UNCONFIRMED** (no PC7166 manual or code was found), so it
is configuration, ``layout``:

    hal_tiro (default)  data = base + 2x,          control = base + 2x + 1
    hal_stg             data = base + 2x - x%2,    control = base + 2(x+1) - x%2
    explicit            ``ports: [[data_offset, control_offset], ...]`` (4 pairs)

The default layout is a GUESS. It is named after LinuxCNC's hal_tiro.c, which is no evidence
for it: hal_tiro defines ``rtapi_outb`` as the kernel's ``outb(value, port)`` and then calls
it with the arguments swapped, so it wrote port numbers to ports 0x49, 0xC3, 0x80 and 0x03
and never set up or latched a chip (HARDWARE.md 1.9); it was also its author's own PC/104
board. The self-check below still refuses a wrong map (it fails safe). The default ``base``
0x300 is hal_tiro's default too, also UNCONFIRMED for this card: set it to the jumpers.

Index hazard: ICR 0x48 leaves LS7166 pin 3 loading CNTR from PR (0) and pin 4 resetting CNTR
(GreenSpring ls7166.h ARM_POS_LATCH 0x20, ARM_POS_CLEAR 0x00). If the card wires the
encoder's index to pin 3 or 4, the count snaps to 0 once per revolution: a silent position
error, or a jump fault when the snap exceeds the jump limit. hal_stg uses ICR 0x68 because its
index goes to pin 3 (pin 3 then latches OL instead). Which pin, if any, the PC7166 wires is
unknown: ``aicd probe --index-check`` at bring-up (docs/hardware.md).

Algorithm (all writes to a channel's control port unless "data")
    init, every channel:  0x20 master reset, 0x04 reset CNTR, ICR ``icr`` (0x48: enable
                          A/B), OCCR ``occr`` (0x80: binary, wrap, carry/borrow low),
                          QR 0xC0 | mode (0xC3 = x4)
    self-check, each used channel (refuses a card that does not answer):
                          for pattern in (0x5AA53C, 0xA55AC3): 0x01 reset pointer; data <-
                          3 bytes LSB first (PR); 0x08 PR -> CNTR; 0x03 latch; 3 data reads;
                          the value must equal the pattern within ``self_check_tolerance_counts``
                          (the axis may move); then PR <- 0 and 0x04 reset CNTR. An absent
                          card reads 0xFF on every port and fails.
    read:                 0x03 (reset pointer + latch CNTR -> OL), 3 data reads LSB -> MSB,
                          raw = b0 | b1 << 8 | b2 << 16, sign-extend bit 23
    unwrap:               delta = ((raw - last_raw + 2^23) mod 2^24) - 2^23,
                          counts += delta (Python int, unbounded); inverted channels negate.
    jump check:           |delta| > max_counts_per_sample * max(1, dt / sample_period_us)
                          is a DriverFault (impossible motion; 0 = off); the state is left
                          unchanged. dt runs from the previous read's start to this read's
                          end on the driver's clock (a stall inside a read is credited).
Counts are zero at configure (the counters are reset; there is no absolute reference).
ICR bits other than 0x08, OSR bit order and QR 0xC0 are UNCONFIRMED (HARDWARE.md 1.4-1.8).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

from pydantic import Field, model_validator

from drivers.base import DriverError, DriverFault, DriverParams, Reading
from drivers.emulators.bus import EmulatedPortIO
from drivers.emulators.isa import EmulatorParams, attach_pc7166
from drivers.emulators.source import AxisSource, make_source
from drivers.isa_driver import ISAParams, PortIOCard, PortIODriver
from drivers.portio import Claim, PortIO

HALF24 = 1 << 23
FULL24 = 1 << 24
SELF_CHECK_PATTERNS = (0x5AA53C, 0xA55AC3)
N_CHANNELS = 4


def sign_extend24(raw: int) -> int:
    """24-bit two's complement -> signed int."""
    raw &= FULL24 - 1
    return raw - FULL24 if raw & HALF24 else raw


def wrap_delta24(new: int, old: int) -> int:
    """Shortest signed difference of two 24-bit counter values."""
    return ((new - old + HALF24) % FULL24) - HALF24


def layout_offsets(
    layout: str, ports: list[tuple[int, int]] | None = None
) -> list[tuple[int, int]]:
    """(data_offset, control_offset) of channels 0..3 for a board layout."""
    if layout == "hal_tiro":
        return [(2 * x, 2 * x + 1) for x in range(N_CHANNELS)]
    if layout == "hal_stg":
        return [(2 * x - x % 2, 2 * (x + 1) - x % 2) for x in range(N_CHANNELS)]
    if layout == "explicit" and ports is not None:
        return [(int(d), int(c)) for d, c in ports]
    raise ValueError(f"unknown layout {layout!r} (expected hal_tiro, hal_stg or explicit)")


class PC7166CardParams(DriverParams):
    """The encoder card (the ``encoder`` section of ecp220-isa)."""

    base: int = Field(0x300, ge=0, le=0xFFF8, description="I/O base (UNCONFIRMED default)")
    layout: Literal["hal_tiro", "hal_stg", "explicit"] = Field(
        "hal_tiro", description="per-channel data/control port map (UNCONFIRMED)"
    )
    ports: list[tuple[int, int]] | None = Field(
        None, description="explicit layout: [[data_offset, control_offset]] for channels 0..3"
    )
    load_channel: int = Field(0, ge=0, le=3, description="channel of the load encoder")
    motor_channel: int | None = Field(1, ge=0, le=3, description="motor encoder; null = none")
    load_invert: bool = Field(False, description="negate the load counts")
    motor_invert: bool = Field(False, description="negate the motor counts")
    quadrature: Literal[1, 2, 4] = Field(4, description="x1/x2/x4 decoding (QR 0xC1..0xC3)")
    icr: int = Field(
        0x48, ge=0x40, le=0x7F, description="ICR byte (0x48: enable A/B; 0x68: pin 3 latches)"
    )
    occr: int = Field(0x80, ge=0x80, le=0xBF, description="OCCR byte (0x80: binary, wrap)")
    self_check: bool = Field(True, description="preset-register self-check at configure")
    self_check_tolerance_counts: int = Field(64, ge=0, le=4096)
    max_counts_per_sample: int = Field(
        4000, ge=0, lt=1 << 22, description="encoder jump limit per sample; 0 = off"
    )
    sample_period_us: float = Field(100.0, gt=0, description="nominal time between reads")

    @model_validator(mode="after")
    def _check(self) -> PC7166CardParams:
        if self.layout == "explicit":
            if self.ports is None or len(self.ports) != N_CHANNELS:
                raise ValueError("layout explicit needs ports: 4 [data, control] offset pairs")
            flat = [o for pair in self.ports for o in pair]
            if len(set(flat)) != len(flat) or min(flat) < 0 or max(flat) > 63:
                raise ValueError("ports: offsets must be distinct and within 0..63")
        elif self.ports is not None:
            raise ValueError(f"ports is only for layout explicit (layout is {self.layout})")
        if self.motor_channel is not None and self.motor_channel == self.load_channel:
            raise ValueError("motor_channel must differ from load_channel")
        if self.base + self.span > 0x10000:
            raise ValueError(f"base 0x{self.base:x} + {self.span} ports exceeds 0xffff")
        return self

    @property
    def offsets(self) -> list[tuple[int, int]]:
        return layout_offsets(self.layout, self.ports)

    @property
    def span(self) -> int:
        return max(o for pair in self.offsets for o in pair) + 1


class _Channel:
    __slots__ = ("ch", "counts", "ctrl", "data", "invert", "last_delta", "last_raw", "role")

    def __init__(self, role: str, ch: int, data: int, ctrl: int, invert: bool) -> None:
        self.role = role
        self.ch = ch
        self.data = data
        self.ctrl = ctrl
        self.invert = invert
        self.last_raw = 0
        self.counts = 0
        self.last_delta = 0


class PC7166Card:
    """The card on a PortIO: init, self-check, latch-and-read, unwrap, jump check."""

    def __init__(self, io: PortIO, p: PC7166CardParams, owner: str = "pc7166") -> None:
        self.io = io
        self.p = p
        self.owner = owner
        self.claim: Claim | None = None
        offs = p.offsets
        self.ports = [(p.base + d, p.base + c) for d, c in offs]
        self.load = _Channel("load", p.load_channel, *self.ports[p.load_channel], p.load_invert)
        self.motor: _Channel | None = None
        if p.motor_channel is not None:
            self.motor = _Channel(
                "motor", p.motor_channel, *self.ports[p.motor_channel], p.motor_invert
            )
        self.last_read_ns: int | None = None
        self.role = "encoder"
        self.self_check_result: dict[int, str] = {}
        self.max_abs_delta = 0

    @property
    def used(self) -> list[_Channel]:
        return [self.load] if self.motor is None else [self.load, self.motor]

    def open(self, now_ns: int) -> None:
        self.claim = self.io.claim(self.p.base, self.p.span, self.owner)
        for _data, ctrl in self.ports:
            self._init_chip(ctrl)
        for c in self.used:
            if self.p.self_check:
                self._self_check(c)
            self._preset(c, 0)
            self.io.outb(c.ctrl, 0x04)
            c.last_raw = self.latch_raw(c)
            c.counts = 0
        self.last_read_ns = now_ns

    def close(self) -> None:
        if self.claim is not None:
            self.io.release(self.claim)
            self.claim = None

    def _init_chip(self, ctrl: int) -> None:
        out = self.io.outb
        out(ctrl, 0x20)  # master reset
        out(ctrl, 0x04)  # reset CNTR
        out(ctrl, self.p.icr)
        out(ctrl, self.p.occr)
        out(ctrl, 0xC0 | {1: 1, 2: 2, 4: 3}[self.p.quadrature])

    def _preset(self, c: _Channel, value: int) -> None:
        out = self.io.outb
        out(c.ctrl, 0x01)  # reset byte pointer
        out(c.data, value & 0xFF)
        out(c.data, (value >> 8) & 0xFF)
        out(c.data, (value >> 16) & 0xFF)
        out(c.ctrl, 0x08)  # PR -> CNTR

    def _self_check(self, c: _Channel) -> None:
        for pattern in SELF_CHECK_PATTERNS:
            self._preset(c, pattern)
            got = self.latch_raw(c) & (FULL24 - 1)
            if abs(wrap_delta24(got, pattern)) > self.p.self_check_tolerance_counts:
                self.self_check_result[c.ch] = f"wrote 0x{pattern:06X}, read 0x{got:06X}"
                raise DriverError(
                    f"{self.owner}: self-check of the {c.role} channel {c.ch} (data port "
                    f"0x{c.data:04x}, control 0x{c.ctrl:04x}) wrote preset 0x{pattern:06X} "
                    f"and read back 0x{got:06X}: no LS7166 answers there (expected the "
                    "same value; check the card's base address, the 'layout' board map "
                    "and that the card is seated)"
                )
        self.self_check_result[c.ch] = "ok"

    def latch_raw(self, c: _Channel) -> int:
        io = self.io
        io.outb(c.ctrl, 0x03)  # reset pointer + latch CNTR -> OL
        b0 = io.inb(c.data)
        b1 = io.inb(c.data)
        b2 = io.inb(c.data)
        return sign_extend24(b0 | b1 << 8 | b2 << 16)

    def read(self, clock: Callable[[], int]) -> tuple[int, int | None]:
        """(load_counts, motor_counts or None); raises DriverFault on an impossible jump.

        The jump limit is credited for the time from the previous read's start to this
        read's end: the longest time that can separate two latches of one channel (a stall
        inside a read must not look like an impossible jump).
        """
        t_start = clock()
        raws = [self.latch_raw(c) for c in self.used]
        t_end = clock()
        limit = self.p.max_counts_per_sample
        periods = 1.0
        if limit:
            last = self.last_read_ns if self.last_read_ns is not None else t_start
            periods = max(1.0, (t_end - last) / (self.p.sample_period_us * 1000.0))
            allowed = limit * periods
        else:
            allowed = math.inf
        deltas = [wrap_delta24(raw, c.last_raw) for raw, c in zip(raws, self.used, strict=True)]
        for d, c in zip(deltas, self.used, strict=True):
            if abs(d) > allowed:
                raise DriverFault(
                    f"{self.owner}: {c.role} encoder (channel {c.ch}) jumped {d} counts "
                    f"in one read (limit {allowed:.0f} = max_counts_per_sample "
                    f"{limit} x {periods:.2f} samples): more than physically "
                    "possible; check the encoder wiring and noise"
                )
        for raw, d, c in zip(raws, deltas, self.used, strict=True):
            c.last_raw = raw
            c.last_delta = d
            c.counts += -d if c.invert else d
            if abs(d) > self.max_abs_delta:
                self.max_abs_delta = abs(d)
        self.last_read_ns = t_start
        return self.load.counts, (self.motor.counts if self.motor is not None else None)

    def probe(self) -> list[str]:
        lines = [f"pc7166 at 0x{self.p.base:04x} ({self.p.layout} layout, x{self.p.quadrature})"]
        for c in self.used:
            lines.append(
                f"  {c.role} channel {c.ch}: data 0x{c.data:04x} control 0x{c.ctrl:04x}, "
                f"self-check {self.self_check_result.get(c.ch, 'not run')}, "
                f"raw 0x{c.last_raw & (FULL24 - 1):06X}"
            )
        return lines

    def status(self) -> dict[str, Any]:
        return {
            "base": self.p.base,
            "layout": self.p.layout,
            "channels": {
                c.role: {
                    "channel": c.ch,
                    "data_port": c.data,
                    "control_port": c.ctrl,
                    "raw": c.last_raw,
                    "counts": c.counts,
                    "last_delta": c.last_delta,
                }
                for c in self.used
            },
            "self_check": dict(self.self_check_result),
            "max_abs_delta": self.max_abs_delta,
        }


class PC7166Params(PC7166CardParams, ISAParams):
    """The pc7166 driver alone: the card plus its port-I/O backend."""


class PC7166Driver(PortIODriver[PC7166Params]):
    """Encoders only (no actuator: ``write_effort`` faults). Use ecp220-isa for the axis."""

    name = "pc7166"
    params_model = PC7166Params

    card: PC7166Card | None = None
    source: AxisSource | None = None

    @property
    def has_motor_encoder(self) -> bool:
        return self.params.motor_channel is not None

    @classmethod
    def _port_ranges(cls, params: ISAParams) -> list[tuple[int, int]]:
        return [(params.base, params.span)] if isinstance(params, PC7166Params) else []

    def _map_emulators(self, io: EmulatedPortIO) -> None:
        p = self.params
        emu = p.emulator or EmulatorParams()
        self.source = make_source(emu.plant)
        self.emulators["pc7166"] = attach_pc7166(
            io, p.base, p.offsets, self.source, p.load_channel, p.motor_channel, emu
        )

    def _cards(self) -> list[PortIOCard]:
        return [self.card] if self.card is not None else []

    def _forget_cards(self) -> None:
        self.card = None

    def _on_configure(self) -> None:
        card = PC7166Card(self._open_io(), self.params)
        card.open(self.clock.now_ns())
        self.card = card

    def _zero_output(self) -> None:
        return None  # no actuator

    def _read(self) -> Reading:
        assert self.card is not None
        load, motor = self.card.read(self.clock.now_ns)
        return Reading(load, motor if motor is not None else load, math.nan)

    def _write(self, effort: float) -> None:
        raise DriverError("pc7166 has no actuator (encoders only); use the ecp220-isa driver")
