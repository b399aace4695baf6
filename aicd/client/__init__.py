"""A small blocking JSON-RPC 2.0 client for the aicd socket (what ``aicctl`` uses).

``AicdClient(path, timeout_s).call(method, params, on_event=...)`` sends one request line
and reads lines until the answer with the same id arrives; notifications that come first
(``event`` messages: subscribed events, and the progress of a waiting motion request) are
handed to ``on_event``. Every read is bounded:

* ``call``: the answer must come within ``timeout_s`` of the last message heard
  (``NoAnswer`` otherwise). Connecting is bounded by ``timeout_s`` too; with
  ``wait_daemon_s`` it is retried that long while no daemon listens yet.
* ``wait``: for requests that legitimately take long (a motion, ``watch``). Any message
  resets the clock; after ``idle_s`` of silence a ``status`` request goes out on the same
  connection as a liveness probe (the daemon answers requests on one connection
  concurrently), and only if nothing at all comes back within another ``idle_s`` does
  it fail with ``NoAnswer``. A daemon that is alive but busy with a long motion is
  waited for; a hung or stopped one is not.

``timeout_s``/``idle_s`` of None means no bound (aicctl's ``--timeout 0``).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

DEFAULT_SOCKET = "/run/aicd/aicd.sock"
CONNECT_RETRY_S = 0.1
MAX_LINE_BYTES = 64 * 1024 * 1024  # far above any answer; guards memory against a bad peer

EventHandler = Callable[[dict[str, Any]], None]


class ConnectionFailed(Exception):
    """The daemon could not be reached or went away (a one-line reason)."""


class NoAnswer(ConnectionFailed):
    """Nothing came from the daemon within the timeout."""


class _NotThereYet(Exception):
    """No daemon listens on the socket (yet): missing, or refusing."""


class RemoteError(Exception):
    """The daemon answered with a JSON-RPC error."""

    def __init__(self, code: int, message: str, data: Any = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.data = data


class AicdClient:
    def __init__(
        self,
        path: str = DEFAULT_SOCKET,
        timeout_s: float | None = 10.0,
        wait_daemon_s: float = 0.0,
    ) -> None:
        """Connect; ``wait_daemon_s`` > 0 retries (every 0.1 s) that long while the socket
        is missing or refuses, as it does until a starting daemon is ready (0 = once)."""
        self.path = path
        self.timeout_s = timeout_s
        self._ids = itertools.count(1)
        self._buf = bytearray()
        deadline = time.monotonic() + wait_daemon_s
        while True:
            try:
                self.sock = self._connect()
                return
            except _NotThereYet as exc:
                if time.monotonic() >= deadline:
                    raise ConnectionFailed(str(exc)) from None
                time.sleep(CONNECT_RETRY_S)

    def _connect(self) -> socket.socket:
        path = self.path
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(self.timeout_s)
        try:
            sock.connect(path)
        except FileNotFoundError:
            sock.close()
            raise _NotThereYet(f"{path}: no such socket (is aicd running?)") from None
        except ConnectionRefusedError:
            sock.close()
            raise _NotThereYet(f"{path}: connection refused (is aicd running?)") from None
        except PermissionError:
            sock.close()
            raise ConnectionFailed(
                f"{path}: permission denied (are you in the socket's group?)"
            ) from None
        except TimeoutError:
            sock.close()
            raise NoAnswer(f"{path}: connect timed out after {self.timeout_s:g} s") from None
        except OSError as exc:
            sock.close()
            raise ConnectionFailed(f"{path}: {exc.strerror or exc}") from None
        return sock

    def close(self) -> None:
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
        self.sock.settimeout(self.timeout_s)
        try:
            self.sock.sendall(data)
        except TimeoutError:
            raise NoAnswer(
                f"{self.path}: send timed out after {self.timeout_s:g} s (daemon not reading)"
            ) from None
        except OSError as exc:
            self._raise_parting_error()
            raise ConnectionFailed(f"{self.path}: send failed: {exc.strerror or exc}") from None
        return rid

    def _raise_parting_error(self) -> None:
        """A daemon that refuses a connection (too many clients, permission) answers one
        error line and closes; if that line is here, it says more than a broken pipe."""
        self.sock.settimeout(0.0)
        with contextlib.suppress(OSError):
            while chunk := self.sock.recv(65536):
                self._buf += chunk
        end = self._buf.find(b"\n")
        if end >= 0:
            with contextlib.suppress(ValueError):
                msg = json.loads(bytes(self._buf[:end]))
                if isinstance(msg, dict) and "error" in msg:
                    _result(msg)

    def read_message(self, timeout_s: float | None = -1.0) -> dict[str, Any]:
        """The next message; ``timeout_s`` bounds the silence (default: the client's)."""
        limit = self.timeout_s if timeout_s == -1.0 else timeout_s
        while (end := self._buf.find(b"\n")) < 0:
            if len(self._buf) > MAX_LINE_BYTES:
                raise ConnectionFailed(f"{self.path}: the daemon sent a line over 64 MiB")
            self.sock.settimeout(limit)
            try:
                chunk = self.sock.recv(65536)
            except TimeoutError:
                raise NoAnswer(f"{self.path}: no answer in {limit:g} s") from None
            except OSError as exc:
                raise ConnectionFailed(f"{self.path}: {exc.strerror or exc}") from None
            if not chunk:
                raise ConnectionFailed(f"{self.path}: the daemon closed the connection")
            self._buf += chunk
        line = bytes(self._buf[:end])
        del self._buf[: end + 1]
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
        on_event: EventHandler | None = None,
        timeout_s: float | None = -1.0,
    ) -> Any:
        """One request, its answer within ``timeout_s`` (default: the client's) of silence."""
        rid = self.send(method, params)
        limit = self.timeout_s if timeout_s == -1.0 else timeout_s
        while True:
            msg = self.read_message(limit)
            if _is_notification(msg):
                _deliver(msg, on_event)
            elif msg.get("id") in (rid, None):
                return _result(msg)

    def wait(
        self,
        method: str,
        params: dict[str, Any] | None,
        on_event: EventHandler | None,
        idle_s: float | None,
    ) -> Any:
        """A request that may take long: waited for while the daemon shows it is alive."""
        rid = self.send(method, params)
        return self.await_answer(rid, on_event, idle_s)

    def events(self, idle_s: float | None = None) -> Iterator[dict[str, Any]]:
        """Notifications forever (after ``subscribe``); ends with ConnectionFailed."""
        got: list[dict[str, Any]] = []
        while True:
            self.await_answer(None, got.append, idle_s, stop_on_event=True)
            yield from got
            got.clear()

    def await_answer(
        self,
        rid: int | None,
        on_event: EventHandler | None,
        idle_s: float | None,
        stop_on_event: bool = False,
    ) -> Any:
        """Read until the answer to ``rid`` (see the module header on ``wait``)."""
        probe: int | None = None  # the outstanding liveness probe's id
        heard = False  # anything arrived since the probe went out
        while True:
            try:
                msg = self.read_message(idle_s)
            except NoAnswer:
                assert idle_s is not None
                if probe is not None and not heard:
                    raise NoAnswer(
                        f"{self.path}: nothing from the daemon for {2 * idle_s:g} s "
                        "(a status probe went unanswered too)"
                    ) from None
                if probe is None:
                    probe = self.send("status")
                heard = False
                continue
            heard = True
            if _is_notification(msg):
                _deliver(msg, on_event)
                if stop_on_event:
                    return None
            elif probe is not None and msg.get("id") == probe:
                probe = None
            elif rid is not None and msg.get("id") in (rid, None):
                return _result(msg)
            elif rid is None and msg.get("id") is None:
                _result(msg)  # an error with a null id (e.g. the daemon closing): raise it


def _is_notification(msg: dict[str, Any]) -> bool:
    return "id" not in msg


def _deliver(msg: dict[str, Any], on_event: EventHandler | None) -> None:
    if on_event is not None and isinstance(msg.get("params"), dict):
        on_event(msg["params"])


def _result(msg: dict[str, Any]) -> Any:
    if "error" in msg:
        err = msg["error"] if isinstance(msg["error"], dict) else {}
        code = err.get("code")
        raise RemoteError(
            code if isinstance(code, int) and not isinstance(code, bool) else -32603,
            str(err.get("message", "error")),
            err.get("data"),
        )
    return msg.get("result")
