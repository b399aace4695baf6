"""The fan-out to browsers never waits: a browser that does not read gets no more sample
messages above a quarter of its queue, and is dropped when the queue is full; the others
get everything (aicd.web.hub)."""

from __future__ import annotations

import asyncio
from typing import Any

from aicd.web.hub import SKIP_SHARE, Hub


class StuckSocket:
    """A websocket whose peer never reads: every send waits forever."""

    def __init__(self) -> None:
        self.sent: list[str] = []
        self.closed_with: int | None = None

    async def send_str(self, data: str) -> None:
        self.sent.append(data)
        await asyncio.Event().wait()

    async def close(self, code: int = 1000, message: bytes = b"") -> None:
        self.closed_with = code


class ReadingSocket(StuckSocket):
    async def send_str(self, data: str) -> None:
        self.sent.append(data)


def test_a_stuck_browser_is_decimated_then_dropped_and_the_others_get_everything() -> None:
    async def go() -> tuple[Hub, Any, Any]:
        hub = Hub(queue_max=20)
        stuck, good = StuckSocket(), ReadingSocket()
        viewers = [hub.add(stuck), hub.add(good)]  # type: ignore[arg-type]
        writers = [asyncio.create_task(v.writer_loop()) for v in viewers]
        for i in range(40):
            hub.publish({"type": "samples", "i": i})
            await asyncio.sleep(0)
        skipped_before_events = viewers[0].skipped
        for i in range(40):  # events are never skipped: the stuck queue fills up
            hub.publish({"type": "event", "i": i})
            await asyncio.sleep(0)
        await asyncio.sleep(0.01)
        writers[0].cancel()
        assert skipped_before_events >= 40 - int(SKIP_SHARE * 20) - 2
        return hub, stuck, good

    hub, stuck, good = asyncio.run(go())
    assert hub.dropped == 1 and len(hub.viewers) == 1
    assert len(good.sent) == 80  # every message, in order
    assert [int(s.split('"i": ')[1].rstrip("}")) for s in good.sent[:40]] == list(range(40))
    assert len(stuck.sent) == 1  # it took one message and never came back
