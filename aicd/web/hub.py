"""Fan-out of daemon messages to the browsers' websockets, never waiting for one.

Each browser (:class:`Viewer`) has a bounded queue (``queue_max`` messages) drained by
its own writer task. :meth:`Hub.publish` serialises a message once and, per viewer::

    samples message and queue > SKIP_SHARE * queue_max  -> skipped (counted): the slow
                                                           browser's scope gets coarser
    queue full (any message)                            -> the viewer is dropped (closed
                                                           with 1013 "try again later";
                                                           the page reconnects)
    otherwise                                           -> put_nowait

So a slow browser costs the daemon nothing: the daemon's own stream to this process is
drained at full speed whatever the browsers do (and the daemon itself skips sample
messages to this process if it were to fall behind; see aicd.daemon.samplestream).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
from typing import Any

import structlog
from aiohttp import web

log = structlog.get_logger("aicd.web.hub")

SKIP_SHARE = 0.25
QUEUE_MAX = 400


class Viewer:
    _ids = itertools.count(1)

    def __init__(self, ws: web.WebSocketResponse, queue_max: int) -> None:
        self.id = next(self._ids)
        self.ws = ws
        self.queue: asyncio.Queue[str | None] = asyncio.Queue(queue_max)
        self.skipped = 0
        self.sent = 0
        self.dropped_reason: str | None = None

    async def writer_loop(self) -> None:
        with contextlib.suppress(ConnectionError, OSError, RuntimeError):
            while True:
                data = await self.queue.get()
                if data is None:
                    break
                await self.ws.send_str(data)
                self.sent += 1
        with contextlib.suppress(Exception):
            await self.ws.close(code=1013, message=(self.dropped_reason or "bye").encode()[:100])


class Hub:
    def __init__(self, queue_max: int = QUEUE_MAX) -> None:
        self.queue_max = queue_max
        self.viewers: dict[int, Viewer] = {}
        self.published = 0
        self.skipped = 0
        self.dropped = 0

    def add(self, ws: web.WebSocketResponse) -> Viewer:
        viewer = Viewer(ws, self.queue_max)
        self.viewers[viewer.id] = viewer
        return viewer

    def remove(self, viewer: Viewer) -> None:
        self.viewers.pop(viewer.id, None)

    def send_to(self, viewer: Viewer, message: dict[str, Any]) -> None:
        self._offer(viewer, json.dumps(message, allow_nan=False), False)

    def publish(self, message: dict[str, Any]) -> None:
        self.published += 1
        if not self.viewers:
            return
        data = json.dumps(message, allow_nan=False)
        is_samples = message.get("type") == "samples"
        for viewer in list(self.viewers.values()):
            self._offer(viewer, data, is_samples)

    def _offer(self, viewer: Viewer, data: str, is_samples: bool) -> None:
        if viewer.dropped_reason is not None:
            return
        if is_samples and viewer.queue.qsize() > SKIP_SHARE * self.queue_max:
            viewer.skipped += 1
            self.skipped += 1
            return
        try:
            viewer.queue.put_nowait(data)
        except asyncio.QueueFull:
            self.dropped += 1
            viewer.dropped_reason = "browser reads too slowly"
            log.info("browser dropped", viewer=viewer.id, reason=viewer.dropped_reason)
            self.remove(viewer)
            # make room for the end marker: the writer closes the socket after it
            with contextlib.suppress(asyncio.QueueEmpty):
                viewer.queue.get_nowait()
            viewer.queue.put_nowait(None)

    def status(self) -> dict[str, Any]:
        return {
            "viewers": len(self.viewers),
            "published": self.published,
            "skipped": self.skipped,
            "dropped": self.dropped,
        }
