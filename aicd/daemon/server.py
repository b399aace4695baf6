"""The asyncio Unix-socket server: connections, peer checks, roles, framing, fair output.

Per connection:

* **Access.** ``SO_PEERCRED`` gives the peer's pid/uid/gid; :mod:`aicd.daemon.roles` maps
  it to a role (``control`` or ``observe``) or refuses it: one error line (-32000) and
  the connection is closed. A request for a method the peer's role may not call gets a
  -32000 error naming the method, the role needed and the peer's role; nothing runs.
* **The e-stop always gets through.** ``stop`` bypasses ``max_inflight_per_client``. At
  ``max_clients`` a new connection is not refused outright: it is read for one request
  (at most :data:`OVERFLOW_FIRST_LINE_S`, at most :data:`OVERFLOW_MAX` such connections at
  once). If that request is ``stop`` (and the peer may call it) it is run and answered;
  anything else gets a -32005 "too many clients" error with the request's id. Either way
  the connection is then closed. Reading first means the client's write never meets a
  closed socket (no ``Broken pipe``): it always reads the answer.
* **Idle connections time out.** A connection that sent nothing, was sent nothing, has no
  request running and no subscription for ``idle_timeout_s`` (0 = off) gets a
  ``closing`` notification and is closed. Subscribers are never idle: they wait for
  events on purpose.
* **Input.** Lines up to ``max_line_bytes``; a longer line gets a -32006 error and the
  connection is closed (the stream cannot be resynchronised). At most
  ``max_inflight_per_client`` requests run at once per client (-32005 beyond that).
* **Output.** Every message goes through a bounded queue (``client_queue_max``) drained
  by the connection's own writer task. Nothing else ever waits on a client: when the
  queue is full (a slow or stuck reader) the client is disconnected and counted. A
  vanished client (EOF, reset) is cleaned up; its running requests are cancelled, which
  never cancels the engine command they started (use ``stop`` for that).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, Final

import structlog

from aicd.daemon import rpc
from aicd.daemon.connection import Client, first_line, write_and_close
from aicd.daemon.roles import (
    OBSERVE_METHODS,
    AccessPolicy,
    may_call,
    peer_credentials,
    required_role,
)
from aicd.daemon.socketfile import prepare_socket_path, set_socket_access, socket_in_use

__all__ = ["PERMISSION_DENIED", "AccessPolicy", "Client", "RpcServer", "socket_in_use"]

log = structlog.get_logger("aicd.server")

Dispatch = Callable[["Client", rpc.Request], Awaitable[Any]]
PERMISSION_DENIED: Final = -32000
#: the method an over-the-limit connection may still call
ESTOP_METHOD: Final = "stop"
#: over-the-limit connections read for a stop at once; more are refused at once
OVERFLOW_MAX: Final = 8
#: how long an over-the-limit connection has to send its one request (s)
OVERFLOW_FIRST_LINE_S: Final = 2.0


class RpcServer:
    def __init__(
        self,
        dispatch: Dispatch,
        policy: AccessPolicy,
        max_line_bytes: int = 1 << 20,
        queue_max: int = 1000,
        max_clients: int = 64,
        max_inflight: int = 16,
        idle_timeout_s: float = 0.0,
        on_connect: Callable[[Client], None] | None = None,
        on_disconnect: Callable[[Client], None] | None = None,
    ) -> None:
        self.dispatch = dispatch
        self.policy = policy
        self.max_line_bytes = max_line_bytes
        self.queue_max = queue_max
        self.max_clients = max_clients
        self.max_inflight = max_inflight
        self.idle_timeout_s = idle_timeout_s
        self.on_connect = on_connect
        self.on_disconnect = on_disconnect
        self.clients: dict[int, Client] = {}
        self.path: Path | None = None
        self._server: asyncio.AbstractServer | None = None
        self.accepted = 0
        self.refused = 0
        self.slow_disconnects = 0
        self.requests = 0
        self.errors = 0
        self.role_refusals = 0
        self.idle_disconnects = 0
        self.overflow_now = 0
        self.overflow_stops = 0
        self._reaper: asyncio.Task[None] | None = None

    # --- lifecycle ---------------------------------------------------------------------

    async def start(self, path: str | Path, mode: int = 0o660, group: str | None = None) -> None:
        p = Path(path)
        prepare_socket_path(p)
        old_umask = os.umask(0o177)  # the socket is born 0600, widened below on purpose
        try:
            self._server = await asyncio.start_unix_server(
                self._on_connection, path=str(p), limit=self.max_line_bytes
            )
        finally:
            os.umask(old_umask)
        self.path = p
        set_socket_access(p, mode, group)
        self._reaper = asyncio.create_task(self._reap_idle())

    async def close(self) -> None:
        if self._reaper is not None:
            self._reaper.cancel()
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 1.0)
        for client in list(self.clients.values()):
            client.abort("daemon shutting down")
        if self.path is not None:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    # --- connections -------------------------------------------------------------------

    async def _on_connection(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        sock = writer.get_extra_info("socket")
        try:
            creds = peer_credentials(sock)
        except OSError:
            creds = (0, -1, -1)
        role = self.policy.role(*creds)
        if role is None:
            self.refused += 1
            log.warning("connection refused", pid=creds[0], uid=creds[1], gid=creds[2])
            msg = rpc.RpcError(
                PERMISSION_DENIED,
                f"permission denied: uid {creds[1]} gid {creds[2]} may not use aicd "
                "(ask an admin to add you to the socket group)",
            ).to_response()
            await write_and_close(writer, rpc.dumps_line(msg))
            return
        client = Client(self, reader, writer, creds, role)
        if len(self.clients) >= self.max_clients:
            await self._over_the_limit(client)
            return
        self.accepted += 1
        self.clients[client.id] = client
        if self.on_connect is not None:
            self.on_connect(client)
        wtask = asyncio.create_task(client.writer_loop())
        client.writer_task = wtask
        try:
            await self._read_loop(client)
        finally:
            self.clients.pop(client.id, None)
            if self.on_disconnect is not None:
                self.on_disconnect(client)
            await self._finish(client)

    async def _finish(self, client: Client) -> None:
        """Flush what is queued to the client (at most 2 s), then close it."""
        wtask = client.writer_task
        if not client.closed:
            client.close_after_flush(client.close_reason or "client closed")
        if wtask is None:
            return
        try:
            await asyncio.wait_for(wtask, 2.0)
        except TimeoutError:
            client.abort("could not flush on close")
        except asyncio.CancelledError:
            if not client.closed:  # we were cancelled, not the writer
                raise

    async def _over_the_limit(self, client: Client) -> None:
        """A connection beyond ``max_clients``: run its first request if it is ``stop``,
        else answer "too many clients"; then close (see the module docstring)."""
        self.refused += 1
        too_many = rpc.RpcError(
            rpc.TOO_MANY_REQUESTS,
            f"too many clients (limit {self.max_clients}); over the limit only "
            f"{ESTOP_METHOD!r} is accepted, then the connection is closed",
        )
        if self.overflow_now >= OVERFLOW_MAX:
            await write_and_close(client.writer, rpc.dumps_line(too_many.to_response()))
            return
        self.overflow_now += 1
        try:
            line = await first_line(client.reader, OVERFLOW_FIRST_LINE_S)
            req: rpc.Request | None = None
            answer: dict[str, Any] = too_many.to_response()
            if line is not None:
                try:
                    req = rpc.parse_request(line)
                    answer = too_many.to_response(req.id)
                except rpc.RpcError as exc:
                    answer = exc.to_response()
            if req is not None and req.method == ESTOP_METHOD and may_call(client.role, req.method):
                self.overflow_stops += 1
                log.warning("stop accepted over the client limit", uid=client.uid)
                client.writer_task = asyncio.create_task(client.writer_loop())
                await self._run_request(client, req)
                await self._finish(client)
                return
            if req is not None and req.method == ESTOP_METHOD:
                answer = self._role_error(client, req.method).to_response(req.id)
            await write_and_close(client.writer, rpc.dumps_line(answer))
        finally:
            self.overflow_now -= 1

    async def _reap_idle(self) -> None:
        """Close connections idle for ``idle_timeout_s`` (0 = off; see the docstring)."""
        while True:
            timeout = self.idle_timeout_s
            await asyncio.sleep(min(1.0, timeout / 4) if timeout > 0 else 1.0)
            if timeout <= 0:
                continue
            now = time.monotonic()
            for client in list(self.clients.values()):
                if client.closed or client.subscriptions or client.inflight:
                    continue
                if now - client.last_activity_s >= timeout:
                    self.idle_disconnects += 1
                    reason = f"idle for {timeout:g} s (daemon.client_idle_timeout_s)"
                    client.send(rpc.notification_message("closing", {"reason": reason}))
                    client.close_after_flush(reason)

    def _role_error(self, client: Client, method: str) -> rpc.RpcError:
        self.role_refusals += 1
        need = required_role(method)
        return rpc.RpcError(
            PERMISSION_DENIED,
            f"permission denied: {method} needs the {need} role; uid {client.uid} has the "
            f"{client.role} role (observers may call {', '.join(sorted(OBSERVE_METHODS))})",
            {"method": method, "role": client.role, "required": need},
        )

    async def _read_loop(self, client: Client) -> None:
        reader = client.reader
        while not client.closed:
            try:
                line = await reader.readuntil(b"\n")
            except asyncio.LimitOverrunError:
                self.errors += 1
                client.send(
                    rpc.RpcError(
                        rpc.LINE_TOO_LONG,
                        f"request line longer than {self.max_line_bytes} bytes; "
                        "closing the connection",
                    ).to_response()
                )
                client.close_after_flush("line too long")
                return
            except asyncio.IncompleteReadError as exc:
                if exc.partial.strip():
                    self._handle_line(client, exc.partial)
                return
            except (ConnectionError, OSError):
                return
            if len(line) > self.max_line_bytes:
                client.send(
                    rpc.RpcError(
                        rpc.LINE_TOO_LONG,
                        f"request line longer than {self.max_line_bytes} bytes",
                    ).to_response()
                )
                client.close_after_flush("line too long")
                return
            if line.strip():
                self._handle_line(client, line)

    def _handle_line(self, client: Client, line: bytes) -> None:
        self.requests += 1
        client.last_activity_s = time.monotonic()
        try:
            req = rpc.parse_request(line)
        except rpc.RpcError as exc:
            self.errors += 1
            client.send(exc.to_response())
            return
        if not may_call(client.role, req.method):
            self.errors += 1
            log.warning("method refused by role", method=req.method, uid=client.uid)
            if not req.is_notification:
                client.send(self._role_error(client, req.method).to_response(req.id))
            return
        if len(client.inflight) >= self.max_inflight and req.method != ESTOP_METHOD:
            self.errors += 1
            if not req.is_notification:
                client.send(
                    rpc.RpcError(
                        rpc.TOO_MANY_REQUESTS,
                        f"too many requests in flight on this connection "
                        f"(limit {self.max_inflight})",
                    ).to_response(req.id)
                )
            return
        task = asyncio.create_task(self._run_request(client, req))
        client.inflight.add(task)
        task.add_done_callback(client.inflight.discard)

    async def _run_request(self, client: Client, req: rpc.Request) -> None:
        try:
            result = await self.dispatch(client, req)
        except rpc.RpcError as exc:
            self.errors += 1
            if not req.is_notification:
                client.send(exc.to_response(req.id))
            return
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            self.errors += 1
            log.exception("internal error", method=req.method)
            if not req.is_notification:
                client.send(
                    rpc.RpcError(
                        rpc.INTERNAL_ERROR, f"internal error: {type(exc).__name__}: {exc}"
                    ).to_response(req.id)
                )
            return
        if not req.is_notification:
            client.send(rpc.result_message(req.id, result))

    def broadcast(self, kind: str, params: dict[str, Any]) -> int:
        """Send an ``event`` notification to every client subscribed to ``kind``."""
        message = rpc.notification_message("event", {"kind": kind, **params})
        n = 0
        for client in list(self.clients.values()):
            if kind in client.subscriptions and client.send(message):
                n += 1
        return n

    def status(self) -> dict[str, Any]:
        return {
            "socket": str(self.path) if self.path else None,
            "clients": len(self.clients),
            "subscribers": sum(1 for c in self.clients.values() if c.subscriptions),
            "accepted": self.accepted,
            "refused": self.refused,
            "slow_disconnects": self.slow_disconnects,
            "requests": self.requests,
            "errors": self.errors,
            "role_refusals": self.role_refusals,
            "idle_timeout_s": self.idle_timeout_s,
            "idle_disconnects": self.idle_disconnects,
            "stops_over_limit": self.overflow_stops,
        }
