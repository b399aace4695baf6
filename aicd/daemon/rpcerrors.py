"""JSON-RPC 2.0 error codes and the error answer of the aicd socket (see aicd.daemon.rpc).

Standard codes -32700..-32603; aicd's own in -32000..-32099, each named for what the
client should do about it (BUSY: retry or queue; NOT_READY: wait; NO_MAP: train or
import first; ...). :func:`short_repr` and :func:`type_name` word what came in a
refusal's message.
"""

from __future__ import annotations

from typing import Any, Final

PARSE_ERROR: Final = -32700
INVALID_REQUEST: Final = -32600
METHOD_NOT_FOUND: Final = -32601
INVALID_PARAMS: Final = -32602
INTERNAL_ERROR: Final = -32603
# server-defined (-32000 .. -32099)
BUSY: Final = -32001
ENGINE_FAULT: Final = -32002
NOT_READY: Final = -32003
ENGINE_REFUSED: Final = -32004
TOO_MANY_REQUESTS: Final = -32005
LINE_TOO_LONG: Final = -32006
NO_MAP: Final = -32007
STOPPED: Final = -32008
IO_ERROR: Final = -32009
DISABLED: Final = -32010

RequestId = int | str | None
MAX_REPR = 80


class RpcError(Exception):
    """A JSON-RPC error answer: ``code``, one-line ``message``, optional ``data``."""

    def __init__(
        self, code: int, message: str, data: Any = None, request_id: RequestId = None
    ) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.data = data
        self.request_id = request_id

    def to_response(self, request_id: RequestId = None) -> dict[str, Any]:
        err: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.data is not None:
            err["data"] = self.data
        rid = request_id if request_id is not None else self.request_id
        return {"jsonrpc": "2.0", "id": rid, "error": err}


def short_repr(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= MAX_REPR else text[: MAX_REPR - 3] + "..."


#: JSON's names for Python's types; bool before int (a bool is an int in Python)
_JSON_TYPE_NAMES: Final = (
    (bool, "boolean"), (int, "integer"), (float, "number"), (str, "string"),
    (list, "array"), (dict, "object"),
)  # fmt: skip


def type_name(value: Any) -> str:
    """JSON's name for the type of ``value`` (``null``, ``boolean``, ``integer``, ...)."""
    if value is None:
        return "null"
    for kind, name in _JSON_TYPE_NAMES:
        if isinstance(value, kind):
            return name
    return type(value).__name__
