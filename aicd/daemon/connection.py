"""One socket connection of :mod:`aicd.daemon.server`: a bounded output queue drained by
its own writer task, so that nothing ever waits on a client.

``send`` never blocks: when the queue (``client_queue_max`` messages) is full the client
is disconnected and counted (a slow or stuck reader). ``close_after_flush`` lets the
writer send what is queued first; ``abort`` closes at once and cancels the client's
running requests (never the engine commands they started).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import time
from typing import TYPE_CHECKING, Any

import structlog

from aicd.daemon import rpc
from aicd.daemon.roles import Role

if TYPE_CHECKING:
    from aicd.daemon.server import RpcServer

log = structlog.get_logger("aicd.server")


class Client:
    """One connection. ``send`` never blocks; a full queue disconnects the client."""

    _ids = itertools.count(1)

    def __init__(
        self,
        server: RpcServer,
        reader: asyncio.StreamReader,
        writer: asyncio.StreamWriter,
        creds: tuple[int, int, int],
        role: Role = "control",
    ) -> None:
        self.id = next(self._ids)
        self.role: Role = role
        self.last_activity_s = time.monotonic()
        self.server = server
        self.reader = reader
        self.writer = writer
        self.pid, self.uid, self.gid = creds
        self.queue: asyncio.Queue[bytes | None] = asyncio.Queue(server.queue_max)
        self.subscriptions: frozenset[str] = frozenset()
        self.status_interval_s = 0.0
        self.last_status_s = 0.0
        self.inflight: set[asyncio.Task[None]] = set()
        self.writer_task: asyncio.Task[None] | None = None
        self.closed = False
        self.close_reason: str | None = None
        self.sent = 0

    def send(self, message: dict[str, Any]) -> bool:
        if self.closed:
            return False
        try:
            self.queue.put_nowait(rpc.dumps_line(message))
        except asyncio.QueueFull:
            self.server.slow_disconnects += 1
            self.abort("output queue full (client reads too slowly)")
            return False
        self.sent += 1
        self.last_activity_s = time.monotonic()
        return True

    def close_after_flush(self, reason: str) -> None:
        if not self.closed:
            self.close_reason = reason
            with contextlib.suppress(asyncio.QueueFull):
                self.queue.put_nowait(None)

    def abort(self, reason: str) -> None:
        if self.closed:
            return
        self.closed = True
        self.close_reason = reason
        log.info("client dropped", client=self.id, uid=self.uid, reason=reason)
        for task in list(self.inflight):
            task.cancel()
        if self.writer_task is not None:
            self.writer_task.cancel()
        with contextlib.suppress(Exception):
            self.writer.transport.abort()

    async def writer_loop(self) -> None:
        try:
            while True:
                data = await self.queue.get()
                if data is None:
                    break
                self.writer.write(data)
                await self.writer.drain()
        except (ConnectionError, OSError):
            pass
        finally:
            self.closed = True
            for task in list(self.inflight):
                task.cancel()
            with contextlib.suppress(Exception):
                self.writer.close()


async def first_line(reader: asyncio.StreamReader, timeout_s: float) -> bytes | None:
    """One request line (or what came before EOF), None on timeout or a broken stream."""
    try:
        return await asyncio.wait_for(reader.readuntil(b"\n"), timeout_s)
    except asyncio.IncompleteReadError as exc:
        return exc.partial if exc.partial.strip() else None
    except (TimeoutError, asyncio.LimitOverrunError, ConnectionError, OSError):
        return None


async def write_and_close(writer: asyncio.StreamWriter, data: bytes) -> None:
    try:
        writer.write(data)
        await asyncio.wait_for(writer.drain(), 1.0)
    except (TimeoutError, ConnectionError, OSError):
        pass
    finally:
        writer.close()
