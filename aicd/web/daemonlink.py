"""The web view's one connection to the daemon's Unix socket (an asyncio JSON-RPC client).

Life cycle (:meth:`DaemonLink.run`, forever until cancelled)::

    connect(socket)                                   fails -> wait backoff_s, retry
    subscribe(events = every event kind + "samples", samples_hz, status_interval_s)
    status, map.get                                   the page's starting picture
    read lines: answers -> the waiting call; events -> cache + publish
    connection lost -> publish {"type": "daemon", "connected": false}, fail pending calls,
                       wait backoff_s (0.5 s doubling to 5 s), reconnect

Alongside, every ``status_poll_s`` a ``status`` call refreshes the full status (the
daemon's periodic ``status`` event is the brief one). Everything the page needs to draw
its first frame is cached here (:meth:`snapshot`): the last status, the map, the last
``PULSE_HISTORY`` pulses and ``DONE_HISTORY`` move results.

``publish`` receives each message for the browsers (see :mod:`aicd.web.hub`); it must
not block. This connection has no rights of its own: what the daemon allows the web
process's uid is what it can do.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import structlog

from aicd.client import RemoteError

log = structlog.get_logger("aicd.web.daemon")

EVENT_KINDS = ("pulse", "done", "fault", "error", "map", "state", "ack", "status", "samples")
PULSE_HISTORY = 1000
DONE_HISTORY = 200
LINE_LIMIT_BYTES = 16 << 20
CALL_TIMEOUT_S = 30.0

Publish = Callable[[dict[str, Any]], None]


class DaemonUnavailable(Exception):
    """The daemon is not connected (down, restarting, or refusing us)."""


class DaemonLink:
    def __init__(
        self,
        socket_path: str,
        publish: Publish,
        samples_hz: float = 1000.0,
        status_poll_s: float = 1.0,
        status_timeout_s: float = 10.0,
    ) -> None:
        self.socket_path = socket_path
        self.publish = publish
        self.samples_hz = samples_hz
        self.status_poll_s = status_poll_s
        self.status_timeout_s = status_timeout_s
        self.connected = False
        self.last_error: str | None = "not connected yet"
        self.connects = 0
        self.samples_received = 0
        self.status: dict[str, Any] | None = None
        self.map: dict[str, Any] | None = None
        self.pulses: deque[dict[str, Any]] = deque(maxlen=PULSE_HISTORY)
        self.dones: deque[dict[str, Any]] = deque(maxlen=DONE_HISTORY)
        self._ids = itertools.count(1)
        self._pending: dict[int, asyncio.Future[Any]] = {}
        self._writer: asyncio.StreamWriter | None = None

    # --- calls -------------------------------------------------------------------------

    async def call(
        self, method: str, params: dict[str, Any] | None = None, timeout_s: float = CALL_TIMEOUT_S
    ) -> Any:
        """One request; raises RemoteError (the daemon's answer) or DaemonUnavailable."""
        writer = self._writer
        if writer is None:
            raise DaemonUnavailable(f"the daemon is not connected ({self.last_error})")
        rid = next(self._ids)
        msg: dict[str, Any] = {"jsonrpc": "2.0", "id": rid, "method": method}
        if params is not None:
            msg["params"] = params
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        try:
            writer.write((json.dumps(msg, allow_nan=False) + "\n").encode())
            await writer.drain()
            return await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            raise DaemonUnavailable(
                f"{method}: no answer from the daemon in {timeout_s} s"
            ) from None
        except (ConnectionError, OSError) as exc:
            raise DaemonUnavailable(f"{method}: {exc}") from None
        finally:
            self._pending.pop(rid, None)

    # --- the connection ----------------------------------------------------------------

    async def run(self) -> None:
        backoff_s = 0.5
        while True:
            try:
                await self._session()
                backoff_s = 0.5
            except (ConnectionError, OSError, ValueError, RemoteError, DaemonUnavailable) as exc:
                self._lost(f"{type(exc).__name__}: {exc}" if not str(exc) else str(exc))
            except Exception as exc:  # a bug: say so, and keep the view reconnecting
                log.exception("daemon link error", error=f"{type(exc).__name__}: {exc}")
                self._lost(f"internal error: {type(exc).__name__}: {exc}")
            await asyncio.sleep(backoff_s)
            backoff_s = min(5.0, backoff_s * 2)

    async def _session(self) -> None:
        reader, writer = await asyncio.open_unix_connection(
            self.socket_path, limit=LINE_LIMIT_BYTES
        )
        self._writer = writer  # calls work from here; "connected" once subscribed
        reading = asyncio.create_task(self._read_loop(reader))
        reading.add_done_callback(lambda _t: self._fail_pending("the connection closed"))
        poll: asyncio.Task[None] | None = None
        try:
            await self.call(
                "subscribe",
                {
                    "events": list(EVENT_KINDS),
                    "status_interval_s": 0.5,
                    "samples_hz": self.samples_hz,
                },
            )
            self.status = await self.call("status")
            got = await self.call("map.get")
            self.map = got if isinstance(got, dict) else None
            self.connected = True
            self.connects += 1
            self.last_error = None
            log.info("connected to the daemon", socket=self.socket_path, connects=self.connects)
            self.publish({"type": "daemon", **self.daemon_info()})
            self.publish({"type": "status", "status": self.status})
            self.publish({"type": "map", "map": self.map})
            poll = asyncio.create_task(self._poll_status())
            await asyncio.wait({reading, poll}, return_when=asyncio.FIRST_COMPLETED)
            stalled = poll.exception() if poll.done() else None
            if stalled is not None:
                raise stalled
            raise ConnectionError("the daemon closed the connection")
        finally:
            for task in (reading, poll):
                if task is not None:
                    task.cancel()
                    with contextlib.suppress(BaseException):
                        await task
            self._writer = None
            with contextlib.suppress(Exception):
                writer.close()

    def _lost(self, reason: str) -> None:
        was = self.connected or self.last_error is None
        self.connected = False
        self.last_error = reason
        self._fail_pending(reason)
        if was:
            log.warning("lost the daemon", socket=self.socket_path, reason=reason)
        self.publish({"type": "daemon", **self.daemon_info()})

    def _fail_pending(self, reason: str) -> None:
        for fut in self._pending.values():
            if not fut.done():
                fut.set_exception(DaemonUnavailable(f"connection to the daemon lost: {reason}"))
        self._pending.clear()

    async def _poll_status(self) -> None:
        """Poll the status; a daemon that keeps the socket open but stops answering (hung,
        SIGSTOPped, or a dead supervisor whose socket a child still holds) ends the
        session, so the view shows it disconnected instead of a frozen status."""
        while True:
            await asyncio.sleep(self.status_poll_s)
            try:
                self.status = await self.call("status", timeout_s=self.status_timeout_s)
            except RemoteError:
                continue
            except DaemonUnavailable as exc:
                raise ConnectionError(f"the daemon stopped answering: {exc}") from None
            self.publish({"type": "status", "status": self.status})

    async def _read_loop(self, reader: asyncio.StreamReader) -> None:
        while True:
            line = await reader.readline()
            if not line:
                return
            try:
                msg = json.loads(line)
            except ValueError:
                log.warning("the daemon sent a line that is not JSON", line=line[:200])
                continue
            if not isinstance(msg, dict):
                continue
            if "id" in msg and msg["id"] is not None:
                self._answer(msg)
            elif msg.get("method") == "event" and isinstance(msg.get("params"), dict):
                self._event(msg["params"])
            elif "error" in msg:  # id null: refused at connect (permission, too many)
                err = msg["error"] if isinstance(msg["error"], dict) else {}
                raise ConnectionError(str(err.get("message", "the daemon refused us")))

    def _answer(self, msg: dict[str, Any]) -> None:
        fut = self._pending.get(msg["id"]) if isinstance(msg["id"], int) else None
        if fut is None or fut.done():
            return
        if "error" in msg:
            err = msg["error"] if isinstance(msg["error"], dict) else {}
            fut.set_exception(
                RemoteError(
                    int(err.get("code", -32603)), str(err.get("message", "error")), err.get("data")
                )
            )
        else:
            fut.set_result(msg.get("result"))

    def _event(self, ev: dict[str, Any]) -> None:
        kind = ev.get("kind")
        if kind == "samples":
            self.samples_received += len(ev.get("t_s") or ())
            self.publish({"type": "samples", **ev})
            return
        if kind == "pulse":
            self.pulses.append(ev)
        elif kind == "done":
            self.dones.append(ev)
        elif kind == "map":
            self.map = {**(self.map or {}), "map": ev.get("map")}
            self.publish({"type": "map", "map": self.map})
            return
        elif kind == "status" and self.status is not None:
            self.status = {**self.status, **{k: v for k, v in ev.items() if k != "kind"}}
        self.publish({"type": "event", "event": ev})

    # --- what the page starts from -----------------------------------------------------

    def daemon_info(self) -> dict[str, Any]:
        return {
            "connected": self.connected,
            "socket": self.socket_path,
            "reason": self.last_error,
            "connects": self.connects,
            "at_s": time.time(),
        }

    def snapshot(self) -> dict[str, Any]:
        return {
            "daemon": self.daemon_info(),
            "status": self.status,
            "map": self.map,
            "pulses": list(self.pulses)[-200:],
            "dones": list(self.dones)[-50:],
        }
