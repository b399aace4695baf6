"""A small blocking JSON-RPC 2.0 client for the aicd socket (what ``aicctl`` uses).

``AicdClient(path).call(method, params, on_event=...)`` sends one request line and reads
lines until the answer with the same id arrives; ``event`` notifications that come first
(after a ``subscribe`` on the same connection) are handed to ``on_event``.
"""

from __future__ import annotations

import itertools
import json
import socket
from collections.abc import Callable, Iterator
from typing import Any

DEFAULT_SOCKET = "/run/aicd/aicd.sock"


class ConnectionFailed(Exception):
    """The daemon could not be reached or went away (a one-line reason)."""


class RemoteError(Exception):
    """The daemon answered with a JSON-RPC error."""

    def __init__(self, code: int, message: str, data: Any = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.data = data


class AicdClient:
    def __init__(self, path: str = DEFAULT_SOCKET, timeout_s: float | None = 10.0) -> None:
        self.path = path
        self._ids = itertools.count(1)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(timeout_s)
        try:
            sock.connect(path)
        except FileNotFoundError:
            sock.close()
            raise ConnectionFailed(f"{path}: no such socket (is aicd running?)") from None
        except PermissionError:
            sock.close()
            raise ConnectionFailed(
                f"{path}: permission denied (are you in the socket's group?)"
            ) from None
        except OSError as exc:
            sock.close()
            raise ConnectionFailed(f"{path}: {exc.strerror or exc}") from None
        self.sock = sock
        self._file = sock.makefile("rb")

    def close(self) -> None:
        try:
            self._file.close()
        finally:
            self.sock.close()

    def __enter__(self) -> AicdClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, method: str, params: dict[str, Any] | None = None) -> int:
        rid = next(self._ids)
        msg: dict[str, Any] = {"jsonrpc": "2.0", "id": rid, "method": method}
        if params is not None:
            msg["params"] = params
        data = (json.dumps(msg, allow_nan=False) + "\n").encode()
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise ConnectionFailed(f"{self.path}: send failed: {exc.strerror or exc}") from None
        return rid

    def read_message(self, timeout_s: float | None = None) -> dict[str, Any]:
        if timeout_s is not None:
            self.sock.settimeout(timeout_s)
        try:
            line = self._file.readline()
        except TimeoutError:
            raise ConnectionFailed(f"{self.path}: no answer in time") from None
        except OSError as exc:
            raise ConnectionFailed(f"{self.path}: {exc.strerror or exc}") from None
        if not line:
            raise ConnectionFailed(f"{self.path}: the daemon closed the connection")
        try:
            msg = json.loads(line)
        except ValueError:
            raise ConnectionFailed(f"{self.path}: the daemon sent something not JSON") from None
        if not isinstance(msg, dict):
            raise ConnectionFailed(f"{self.path}: the daemon sent a non-object message")
        return msg

    def call(
        self,
        method: str,
        params: dict[str, Any] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
        timeout_s: float | None = None,
    ) -> Any:
        rid = self.send(method, params)
        if timeout_s is not None:
            self.sock.settimeout(timeout_s)
        while True:
            msg = self.read_message()
            if "id" not in msg:
                if on_event is not None and isinstance(msg.get("params"), dict):
                    on_event(msg["params"])
                continue
            if msg.get("id") not in (rid, None):
                continue
            if "error" in msg:
                err = msg["error"] if isinstance(msg["error"], dict) else {}
                raise RemoteError(
                    int(err.get("code", -32603)), str(err.get("message", "error")), err.get("data")
                )
            return msg.get("result")

    def events(self) -> Iterator[dict[str, Any]]:
        """Notifications forever (after ``subscribe``); ends with ConnectionFailed."""
        self.sock.settimeout(None)
        while True:
            msg = self.read_message()
            if "id" not in msg and isinstance(msg.get("params"), dict):
                yield msg["params"]
