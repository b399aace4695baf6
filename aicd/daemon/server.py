"""The asyncio Unix-socket server: connections, peer checks, framing, fair output.

Per connection:

* **Access.** ``SO_PEERCRED`` gives the peer's pid/uid/gid. Allowed: root, the daemon's
  own uid, ``allowed_uids``, and members (primary gid, supplementary groups from
  ``/proc/<pid>/status``, or the group database) of ``socket_group`` and
  ``allowed_groups``. Anyone else gets one error line (-32000) and is disconnected.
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
import grp
import itertools
import os
import socket
import stat
import struct
from collections.abc import Awaitable, Callable, Iterable
from pathlib import Path
from typing import Any

import structlog

from aicd.daemon import rpc

log = structlog.get_logger("aicd.server")

Dispatch = Callable[["Client", rpc.Request], Awaitable[Any]]
PERMISSION_DENIED = -32000


def peer_credentials(sock: socket.socket) -> tuple[int, int, int]:
    """(pid, uid, gid) of the peer of a connected AF_UNIX socket (SO_PEERCRED)."""
    creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    pid, uid, gid = struct.unpack("3i", creds)
    return pid, uid, gid


def supplementary_gids(pid: int) -> set[int]:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Groups:"):
                    return {int(g) for g in line.split()[1:]}
    except (OSError, ValueError):
        pass
    return set()


def resolve_gid(group: str | int) -> int | None:
    if isinstance(group, int):
        return group
    try:
        return grp.getgrnam(group).gr_gid
    except KeyError:
        return None


class AccessPolicy:
    def __init__(self, uids: Iterable[int], groups: Iterable[str | int]) -> None:
        self.uids = {0, os.getuid(), *uids}
        self.gids: set[int] = set()
        self.members: set[str] = set()
        self.unknown_groups: list[str] = []
        for g in groups:
            gid = resolve_gid(g)
            if gid is None:
                self.unknown_groups.append(str(g))
                continue
            self.gids.add(gid)
            with contextlib.suppress(KeyError):
                self.members.update(grp.getgrgid(gid).gr_mem)

    def allows(self, pid: int, uid: int, gid: int) -> bool:
        if uid in self.uids or gid in self.gids:
            return True
        if self.gids & supplementary_gids(pid):
            return True
        try:
            import pwd

            return pwd.getpwuid(uid).pw_name in self.members
        except KeyError:
            return False


class Client:
    """One connection. ``send`` never blocks; a full queue disconnects the client."""

    _ids = itertools.count(1)

    def __init__(
        self,
        server: RpcServer,
        reader: asyncio.StreamReader,
        writer: asyncio.StreamWriter,
        creds: tuple[int, int, int],
    ) -> None:
        self.id = next(self._ids)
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


class RpcServer:
    def __init__(
        self,
        dispatch: Dispatch,
        policy: AccessPolicy,
        max_line_bytes: int = 1 << 20,
        queue_max: int = 1000,
        max_clients: int = 64,
        max_inflight: int = 16,
        on_connect: Callable[[Client], None] | None = None,
        on_disconnect: Callable[[Client], None] | None = None,
    ) -> None:
        self.dispatch = dispatch
        self.policy = policy
        self.max_line_bytes = max_line_bytes
        self.queue_max = queue_max
        self.max_clients = max_clients
        self.max_inflight = max_inflight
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

    # --- lifecycle ---------------------------------------------------------------------

    async def start(self, path: str | Path, mode: int = 0o660, group: str | None = None) -> None:
        p = Path(path)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(
                f"cannot create socket directory {p.parent}: {exc.strerror or exc} "
                "(choose another with --socket PATH)"
            ) from None
        _remove_stale_socket(p)
        old_umask = os.umask(0o177)  # the socket is born 0600, widened below on purpose
        try:
            self._server = await asyncio.start_unix_server(
                self._on_connection, path=str(p), limit=self.max_line_bytes
            )
        finally:
            os.umask(old_umask)
        self.path = p
        if group is not None:
            gid = resolve_gid(group)
            if gid is None:
                log.warning(
                    "socket group does not exist; the socket keeps the daemon's group",
                    group=group,
                    socket=str(p),
                )
            else:
                os.chown(p, -1, gid)
        os.chmod(p, mode)

    async def close(self) -> None:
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
        client = Client(self, reader, writer, creds)
        if not self.policy.allows(*creds):
            self.refused += 1
            log.warning("connection refused", pid=creds[0], uid=creds[1], gid=creds[2])
            msg = rpc.RpcError(
                PERMISSION_DENIED,
                f"permission denied: uid {creds[1]} gid {creds[2]} may not use aicd "
                "(ask an admin to add you to the socket group)",
            ).to_response()
            await _write_and_close(writer, rpc.dumps_line(msg))
            return
        if len(self.clients) >= self.max_clients:
            self.refused += 1
            msg = rpc.RpcError(
                rpc.TOO_MANY_REQUESTS, f"too many clients (limit {self.max_clients})"
            ).to_response()
            await _write_and_close(writer, rpc.dumps_line(msg))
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
            if not client.closed:
                client.close_after_flush(client.close_reason or "client closed")
            try:
                await asyncio.wait_for(wtask, 2.0)
            except TimeoutError:
                client.abort("could not flush on close")
            except asyncio.CancelledError:
                if not client.closed:  # we were cancelled, not the writer
                    raise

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
        try:
            req = rpc.parse_request(line)
        except rpc.RpcError as exc:
            self.errors += 1
            client.send(exc.to_response())
            return
        if len(client.inflight) >= self.max_inflight:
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
        }


def _remove_stale_socket(path: Path) -> None:
    """Remove a socket left by a dead daemon; refuse if a live daemon answers on it."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise OSError(f"{path} exists and is not a socket; refusing to replace it")
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    probe.settimeout(0.5)
    try:
        probe.connect(str(path))
    except (ConnectionRefusedError, FileNotFoundError):
        path.unlink(missing_ok=True)
        return
    except OSError:
        path.unlink(missing_ok=True)
        return
    finally:
        probe.close()
    raise OSError(f"{path}: another aicd is already listening there")


async def _write_and_close(writer: asyncio.StreamWriter, data: bytes) -> None:
    try:
        writer.write(data)
        await asyncio.wait_for(writer.drain(), 1.0)
    except (TimeoutError, ConnectionError, OSError):
        pass
    finally:
        writer.close()
