"""The ``samples`` subscription: the 10 kS/s sample stream, decimated, to socket clients.

The supervisor's pump hands every block it drains from the engine's sample ring to
:meth:`SampleStream.push` (rows of :data:`aicd.engine.api.SAMPLE_COLUMNS`). A client that
subscribed with ``events`` containing ``"samples"`` and ``samples_hz`` = F (bins per
second, 1 … the sample rate) receives ``event`` notifications of ``kind: "samples"``.

Algorithm (per distinct bin width; clients with the same F share one decimator)::

    bin_n      = max(1, round(rate_hz / F))         samples per bin
    rows       = carry ++ block                     carry: < bin_n rows left last time
    k          = len(rows) // bin_n                 whole bins; the rest is the new carry
    t_s[j]     = rows[j*bin_n, t_s]                 engine time of the bin's first sample
    min[c][j]  = min(rows[j*bin_n:(j+1)*bin_n, c])  c in load_counts, motor_counts,
    max[c][j]  = max(...)                           current_a, effort
    state      = the last row's engine state code

Bins pile up and go out as one message every ``flush_s`` (50 ms: 20 messages per second
per client, whatever F is), so the message count stays far below the client's queue
limit. min and max (not a mean) keep every extreme: a 2 ms pulse of effort shows in the
max of its bin at any F.

Never blocking: sending is :meth:`aicd.daemon.server.Client.send`, a ``put_nowait`` on the
client's bounded queue. Before that, a client whose queue is already more than a quarter
full is skipped for this message (``skipped`` counts them, in every later message): a slow
reader gets fewer sample messages (decimated harder), its events still go through, and a
client that stops reading altogether is dropped by the queue limit as for any event.

Message (``params`` of the ``event`` notification; values rounded, non-finite -> null)::

    {"kind": "samples", "bin_s": bin_n / rate_hz, "t_s": [...],
     "min": {"load_counts": [...], "motor_counts": [...], "current_a": [...], "effort": [...]},
     "max": {...}, "state": 2.0, "skipped": 0}
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from aicd.daemon import rpc
from aicd.engine.api import SAMPLE_COLUMNS

#: columns sent, with the decimals they are rounded to (counts are integers)
STREAM_COLUMNS: dict[str, int] = {
    "load_counts": 0,
    "motor_counts": 0,
    "current_a": 4,
    "effort": 5,
}
_INDEX = {name: SAMPLE_COLUMNS.index(name) for name in STREAM_COLUMNS}
_T = SAMPLE_COLUMNS.index("t_s")
_STATE = SAMPLE_COLUMNS.index("state")
DEFAULT_SAMPLES_HZ = 1000.0
FLUSH_S = 0.05
#: a client whose queue is fuller than this share of its limit gets no sample message
SKIP_QUEUE_SHARE = 0.25


class StreamClient(Protocol):
    """What the stream needs of :class:`aicd.daemon.server.Client`."""

    id: int
    subscriptions: frozenset[str]
    closed: bool

    def send(self, message: dict[str, Any]) -> bool: ...

    @property
    def queue(self) -> Any: ...


@dataclass
class _Decimator:
    bin_n: int
    rate_hz: float
    carry: np.ndarray
    t: list[np.ndarray] = field(default_factory=list)
    lo: list[np.ndarray] = field(default_factory=list)
    hi: list[np.ndarray] = field(default_factory=list)
    state: float = math.nan

    def add(self, block: np.ndarray) -> None:
        rows = np.concatenate((self.carry, block)) if len(self.carry) else block
        k = len(rows) // self.bin_n
        self.carry = rows[k * self.bin_n :].copy()
        if k == 0:
            return
        whole = rows[: k * self.bin_n].reshape(k, self.bin_n, rows.shape[1])
        self.t.append(whole[:, 0, _T])
        self.lo.append(whole.min(axis=1))
        self.hi.append(whole.max(axis=1))
        self.state = float(rows[k * self.bin_n - 1, _STATE])

    def take(self) -> dict[str, Any] | None:
        if not self.t:
            return None
        t = np.concatenate(self.t)
        lo = np.concatenate(self.lo)
        hi = np.concatenate(self.hi)
        self.t, self.lo, self.hi = [], [], []
        return {
            "kind": "samples",
            "bin_s": self.bin_n / self.rate_hz,
            "t_s": _values(t, 6),
            "min": {c: _values(lo[:, _INDEX[c]], d) for c, d in STREAM_COLUMNS.items()},
            "max": {c: _values(hi[:, _INDEX[c]], d) for c, d in STREAM_COLUMNS.items()},
            "state": self.state if math.isfinite(self.state) else None,
        }


def _values(a: np.ndarray, decimals: int) -> list[float | None]:
    r = np.round(a, decimals)
    if np.isfinite(r).all():
        out: list[float | None] = r.tolist()
        return out
    return [float(v) if math.isfinite(v) else None for v in r.tolist()]


class SampleStream:
    """Decimated min/max sample chunks to ``samples`` subscribers; see the module header."""

    def __init__(self, rate_hz: float, flush_s: float = FLUSH_S) -> None:
        self.rate_hz = float(rate_hz)
        self.flush_s = flush_s
        self.hz_by_client: dict[int, float] = {}
        self.skipped_by_client: dict[int, int] = {}
        self._decimators: dict[int, _Decimator] = {}
        self._last_flush_s = -math.inf
        self.messages_sent = 0
        self.messages_skipped = 0

    def bin_n(self, samples_hz: float) -> int:
        return max(1, round(self.rate_hz / samples_hz))

    def configure(self, client: StreamClient, samples_hz: float | None) -> None:
        """``samples_hz`` bins per second for this client, or None: no samples."""
        if samples_hz is None:
            self.hz_by_client.pop(client.id, None)
            self.skipped_by_client.pop(client.id, None)
        else:
            self.hz_by_client[client.id] = samples_hz
            self.skipped_by_client.setdefault(client.id, 0)

    def push(self, block: np.ndarray, clients: Iterable[StreamClient], now_s: float) -> None:
        """One drained block; send what is due. Never waits for a client."""
        subscribers = [
            c
            for c in clients
            if "samples" in c.subscriptions and c.id in self.hz_by_client and not c.closed
        ]
        self._forget_gone({c.id for c in subscribers})
        if not subscribers:
            self._decimators.clear()
            return
        wanted = {self.bin_n(self.hz_by_client[c.id]) for c in subscribers}
        for n in list(self._decimators):
            if n not in wanted:
                del self._decimators[n]
        for n in wanted:
            dec = self._decimators.get(n)
            if dec is None:
                dec = _Decimator(n, self.rate_hz, np.empty((0, len(SAMPLE_COLUMNS))))
                self._decimators[n] = dec
            if len(block):
                dec.add(block)
        if now_s - self._last_flush_s < self.flush_s:
            return
        self._last_flush_s = now_s
        chunks = {n: dec.take() for n, dec in self._decimators.items()}
        for c in subscribers:
            chunk = chunks.get(self.bin_n(self.hz_by_client[c.id]))
            if chunk is None:
                continue
            if c.queue.qsize() > SKIP_QUEUE_SHARE * c.queue.maxsize:
                self.skipped_by_client[c.id] += 1
                self.messages_skipped += 1
                continue
            message = rpc.notification_message(
                "event", {**chunk, "skipped": self.skipped_by_client[c.id]}
            )
            if c.send(message):
                self.messages_sent += 1

    def _forget_gone(self, live: set[int]) -> None:
        for cid in [cid for cid in self.hz_by_client if cid not in live]:
            self.hz_by_client.pop(cid, None)
            self.skipped_by_client.pop(cid, None)

    def status(self) -> dict[str, Any]:
        return {
            "subscribers": len(self.hz_by_client),
            "bins": sorted(self._decimators),
            "messages_sent": self.messages_sent,
            "messages_skipped": self.messages_skipped,
        }
