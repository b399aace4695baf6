"""The simulated drive's links to the host: a pullable virtual cable, and its host watch.

:class:`HostWatch`, the drive's watch on a living host (times in monotonic ns)::

    heartbeat consumer 0x1016:1 = producer << 16 | ms: once the producer's first heartbeat
        came, a gap longer than ms is a lost host
    life guarding (0x100C guard time ms x 0x100D life time factor = life, both non-zero):
        each guard request is answered with the NMT state | toggle bit 7 (the toggle flips
        per answer); once the first came, a gap longer than life is a lost host
    ``lost(now, life_ns)`` is True once per loss (``tripped``), until ``reset``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import can
from can.interfaces.virtual import VirtualBus


class CableBus(VirtualBus):
    """A virtual bus whose cable can be pulled: then nothing is sent or received."""

    pulled = False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        # a pulled cable sends nothing; neither does a drive whose bus was shut down (a
        # python-can cyclic task may fire once more after its stop())
        if not self.pulled and self._open:
            super().send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg, filtered = super()._recv_internal(timeout)
        if self.pulled:
            return None, filtered
        return msg, filtered


class GuardListener(can.Listener):
    """canopen drops remote frames: node-guarding requests for ``cob_id`` come here."""

    def __init__(self, cob_id: int, on_request: Callable[[], None]) -> None:
        self.cob_id = cob_id
        self.on_request = on_request

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_remote_frame and msg.arbitration_id == self.cob_id:
            self.on_request()


class HostWatch:
    """Heartbeat consumer and life guarding of one host."""

    def __init__(self) -> None:
        self.producer: int | None = None
        self.consumer_ms = 0
        self.hb_last_ns: int | None = None
        self.guard_last_ns: int | None = None
        self.toggle = 0
        self.tripped = False

    def reset(self) -> None:
        """Communication reset: no consumer, no guarding seen."""
        self.producer, self.consumer_ms, self.hb_last_ns = None, 0, None
        self.guard_last_ns, self.toggle, self.tripped = None, 0, False

    def consume(self, value: int) -> int | None:
        """0x1016:1 written: the producer to listen to (None: consumer off)."""
        self.producer = (value >> 16) & 0x7F or None
        self.consumer_ms = value & 0xFFFF
        self.hb_last_ns = None
        self.tripped = False
        return self.producer

    def heartbeat(self, can_id: int) -> None:
        if self.producer is not None and can_id == 0x700 + self.producer:
            self.hb_last_ns = time.monotonic_ns()

    def guard(self, nmt_state: int) -> bytes:
        """A guard request: the answer to send."""
        self.guard_last_ns = time.monotonic_ns()
        reply = bytes([(nmt_state & 0x7F) | self.toggle])
        self.toggle ^= 0x80
        return reply

    def lost(self, now_ns: int, life_ns: int) -> bool:
        hb, g = self.hb_last_ns, self.guard_last_ns
        hb_late = bool(self.consumer_ms) and hb is not None
        hb_late = hb_late and now_ns - (hb or 0) > self.consumer_ms * 1_000_000
        g_late = life_ns > 0 and g is not None and now_ns - g > life_ns
        if (hb_late or g_late) and not self.tripped:
            self.tripped = True
            return True
        return False
