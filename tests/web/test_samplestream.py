"""The daemon's ``samples`` subscription: min/max decimation, carry between blocks, and
never waiting for a slow client (aicd.daemon.samplestream), alone and in the supervisor."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np
import pytest

from aicd.daemon.samplestream import SKIP_QUEUE_SHARE, SampleStream
from aicd.engine.api import SAMPLE_COLUMNS

RATE_HZ = 10_000.0
EFFORT = SAMPLE_COLUMNS.index("effort")


class FakeClient:
    """What the stream uses of server.Client: id, subscriptions, closed, queue, send."""

    def __init__(self, cid: int, queue_max: int = 100) -> None:
        self.id = cid
        self.subscriptions = frozenset({"samples"})
        self.closed = False
        self.queue: asyncio.Queue[bytes | None] = asyncio.Queue(queue_max)
        self.messages: list[dict[str, Any]] = []

    def send(self, message: dict[str, Any]) -> bool:
        self.messages.append(message["params"])
        return True


def block(t0_s: float, n: int, effort: np.ndarray | None = None) -> np.ndarray:
    rows = np.zeros((n, len(SAMPLE_COLUMNS)))
    rows[:, 0] = t0_s + np.arange(n) / RATE_HZ
    rows[:, 1] = np.arange(n)  # load_counts ramp
    rows[:, 3] = 0.5
    if effort is not None:
        rows[:, EFFORT] = effort
    return rows


def test_a_2ms_pulse_survives_10_bins_per_second() -> None:
    stream = SampleStream(RATE_HZ)
    client = FakeClient(1)
    stream.configure(client, 10.0)  # 1000 samples per bin
    effort = np.zeros(3000)
    effort[1500:1520] = 0.8  # 2 ms at 10 kS/s, inside the second bin
    stream.push(block(0.0, 3000, effort), [client], now_s=0.0)
    (msg,) = client.messages
    assert msg["bin_s"] == pytest.approx(0.1)
    assert msg["t_s"] == pytest.approx([0.0, 0.1, 0.2])
    assert msg["max"]["effort"] == [0.0, 0.8, 0.0]
    assert msg["min"]["load_counts"] == [0.0, 1000.0, 2000.0]
    assert msg["max"]["load_counts"] == [999.0, 1999.0, 2999.0]


def test_bins_carry_across_blocks_and_flush_every_50_ms() -> None:
    stream = SampleStream(RATE_HZ)
    client = FakeClient(1)
    stream.configure(client, 1000.0)  # 10 samples per bin
    stream.push(block(0.0, 15), [client], now_s=0.0)  # 1 bin out, 5 rows carried
    stream.push(block(0.0015, 15), [client], now_s=0.01)  # before the next flush: held
    assert len(client.messages) == 1 and client.messages[0]["t_s"] == pytest.approx([0.0])
    stream.push(block(0.003, 0), [client], now_s=0.06)
    assert client.messages[1]["t_s"] == pytest.approx([0.001, 0.002])
    # bin 2 = rows 10..14 of block 1 and 0..4 of block 2; bin 3 = rows 5..14 of block 2
    assert client.messages[1]["min"]["load_counts"] == [0.0, 5.0]
    assert client.messages[1]["max"]["load_counts"] == [14.0, 14.0]


def test_non_finite_values_go_out_as_null() -> None:
    stream = SampleStream(RATE_HZ)
    client = FakeClient(1)
    stream.configure(client, 10_000.0)
    rows = block(0.0, 2)
    rows[:, SAMPLE_COLUMNS.index("current_a")] = math.nan
    stream.push(rows, [client], now_s=0.0)
    assert client.messages[0]["max"]["current_a"] == [None, None]


def test_a_slow_client_is_skipped_and_the_others_are_not() -> None:
    stream = SampleStream(RATE_HZ)
    slow, fast = FakeClient(1, queue_max=8), FakeClient(2, queue_max=8)
    for c in (slow, fast):
        stream.configure(c, 100.0)
    for _ in range(int(SKIP_QUEUE_SHARE * 8) + 1):
        slow.queue.put_nowait(b"unread\n")
    for i in range(3):
        stream.push(block(i * 0.1, 1000), [slow, fast], now_s=i * 0.1)
    assert len(fast.messages) == 3 and slow.messages == []
    assert stream.skipped_by_client[1] == 3 and stream.messages_skipped == 3
    slow.queue = asyncio.Queue(8)  # it caught up: the next message says how many it missed
    stream.push(block(0.3, 1000), [slow, fast], now_s=0.3)
    assert slow.messages[0]["skipped"] == 3


def test_clients_without_samples_or_gone_are_forgotten() -> None:
    stream = SampleStream(RATE_HZ)
    c = FakeClient(1)
    stream.configure(c, 100.0)
    c.closed = True
    stream.push(block(0.0, 1000), [c], now_s=0.0)
    assert c.messages == [] and stream.status()["subscribers"] == 0


def test_supervisor_subscribe_samples_and_refuses_bad_rates(daemon: Any) -> None:
    from aicd.client import RemoteError

    with daemon.client() as c:
        with pytest.raises(RemoteError) as err:
            c.call("subscribe", {"events": ["samples"], "samples_hz": 0})
        assert err.value.code == -32602 and "samples_hz" in err.value.message
        with pytest.raises(RemoteError):
            c.call("subscribe", {"events": ["samples", "teleport"]})
        assert daemon.sup.sample_stream.status()["subscribers"] == 0  # nothing changed
        res = c.call("subscribe", {"events": ["samples"], "samples_hz": 100})
        assert res["samples_hz"] == 100 and res["events"] == ["samples"]
        got: list[dict[str, Any]] = []
        for ev in c.events():
            got.append(ev)
            if len(got) >= 3:
                break
    assert all(ev["kind"] == "samples" and ev["t_s"] for ev in got)
    assert all(ev["bin_s"] == res["bin_s"] for ev in got)
