"""JSON-RPC 2.0 framing for the aicd socket: strict parsing, typed parameter getters,
uniform errors. No I/O here; :mod:`aicd.daemon.server` feeds it one line at a time.

Framing: one JSON value per line (``\\n``-terminated, UTF-8). A request is an object
``{"jsonrpc": "2.0", "method": str, "params": object?, "id": int|str|null?}``; without
``id`` it is a notification and gets no answer. Batches (arrays) are refused.

Strictness (each rejection raises :class:`RpcError` and changes nothing):

* not UTF-8, not JSON, trailing garbage, duplicate keys    -> -32700 parse error
* ``NaN``, ``Infinity``, ``-Infinity`` literals, numbers that overflow a double
  (``1e999``), integers longer than 100 digits              -> -32700 parse error
* not an object, wrong ``jsonrpc``, bad ``id`` or ``method`` -> -32600 invalid request
* ``params`` not an object, unknown, missing, wrongly typed or out-of-range
  parameters (the message names the parameter and what was expected) -> -32602

Parameter getters follow Klipper's webhooks (``get_int``, ``get_float``, ...): each names
the method and the parameter, states what was expected and what came, and
:meth:`Params.finish` refuses parameters nobody asked for, so a typo is an error, not a
silently ignored option.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

from aicd.daemon.params import Params as Params
from aicd.daemon.rpcerrors import BUSY as BUSY
from aicd.daemon.rpcerrors import DISABLED as DISABLED
from aicd.daemon.rpcerrors import ENGINE_FAULT as ENGINE_FAULT
from aicd.daemon.rpcerrors import ENGINE_REFUSED as ENGINE_REFUSED
from aicd.daemon.rpcerrors import INTERNAL_ERROR as INTERNAL_ERROR
from aicd.daemon.rpcerrors import INVALID_PARAMS as INVALID_PARAMS
from aicd.daemon.rpcerrors import INVALID_REQUEST as INVALID_REQUEST
from aicd.daemon.rpcerrors import IO_ERROR as IO_ERROR
from aicd.daemon.rpcerrors import LINE_TOO_LONG as LINE_TOO_LONG
from aicd.daemon.rpcerrors import METHOD_NOT_FOUND as METHOD_NOT_FOUND
from aicd.daemon.rpcerrors import NO_MAP as NO_MAP
from aicd.daemon.rpcerrors import NOT_READY as NOT_READY
from aicd.daemon.rpcerrors import PARSE_ERROR as PARSE_ERROR
from aicd.daemon.rpcerrors import STOPPED as STOPPED
from aicd.daemon.rpcerrors import TOO_MANY_REQUESTS as TOO_MANY_REQUESTS
from aicd.daemon.rpcerrors import RequestId as RequestId
from aicd.daemon.rpcerrors import RpcError as RpcError
from aicd.daemon.rpcerrors import short_repr, type_name

MAX_INT_DIGITS: Final = 100


# --- strict JSON ---------------------------------------------------------------------


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number literal {name} is not JSON (expected a finite number)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:40]} overflows a double (expected a finite number)")
    return value


def _bounded_int(text: str) -> int:
    # int() itself refuses more than 4300 digits with advice about Python's settings;
    # no aicd parameter or id needs more than 16 digits, so long ones are refused here.
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise ValueError(
            f"integer literal of {digits} digits is too long "
            f"(expected at most {MAX_INT_DIGITS} digits)"
        )
    return int(text)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r} (expected each key once)")
        out[key] = value
    return out


_DECODER = json.JSONDecoder(
    parse_constant=_reject_constant,
    parse_float=_finite_float,
    parse_int=_bounded_int,
    object_pairs_hook=_no_duplicates,
    strict=True,
)


def loads_strict(data: bytes | str) -> Any:
    """Parse one JSON value; raise RpcError(PARSE_ERROR) on anything not strict JSON."""
    try:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
    except UnicodeDecodeError as exc:
        raise RpcError(PARSE_ERROR, f"parse error: not UTF-8 ({exc.reason})") from None
    try:
        return _DECODER.decode(text.strip(" \t\r\n"))
    except json.JSONDecodeError as exc:
        raise RpcError(PARSE_ERROR, f"parse error: {exc.msg} at column {exc.colno}") from None
    except RecursionError:
        raise RpcError(PARSE_ERROR, "parse error: nested too deeply") from None
    except ValueError as exc:  # our hooks
        raise RpcError(PARSE_ERROR, f"parse error: {exc}") from None


def to_jsonable(value: Any) -> Any:
    """Plain JSON values: numpy scalars/arrays unwrapped, tuples listed, NaN/inf -> null."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy scalar or array
    if callable(tolist):
        return to_jsonable(tolist())
    return str(value)


def dumps_line(message: Mapping[str, Any]) -> bytes:
    """One message as a compact UTF-8 line ending in ``\\n`` (never NaN: see to_jsonable)."""
    return (json.dumps(to_jsonable(message), separators=(",", ":"), allow_nan=False) + "\n").encode(
        "utf-8"
    )


def result_message(request_id: RequestId, result: Any) -> dict[str, Any]:
    return {"jsonrpc": "2.0", "id": request_id, "result": result}


def notification_message(method: str, params: Mapping[str, Any]) -> dict[str, Any]:
    return {"jsonrpc": "2.0", "method": method, "params": dict(params)}


# --- requests ------------------------------------------------------------------------

_METHOD_RE = re.compile(r"^[a-z][a-z0-9_.]{0,63}$")


@dataclass(frozen=True)
class Request:
    method: str
    params: Params
    id: RequestId
    is_notification: bool


def parse_request(line: bytes | str) -> Request:
    """Parse one line into a :class:`Request`; raise :class:`RpcError` (with the id when
    the id could be read) if it is not a valid JSON-RPC 2.0 request."""
    msg = loads_strict(line)
    if isinstance(msg, list):
        raise RpcError(
            INVALID_REQUEST, "invalid request: batches are not supported (send one per line)"
        )
    if not isinstance(msg, dict):
        raise RpcError(
            INVALID_REQUEST, f"invalid request: expected a JSON object, got {type_name(msg)}"
        )
    has_id = "id" in msg
    rid = msg.get("id")
    if has_id and (isinstance(rid, bool) or not isinstance(rid, int | str | None)):
        raise RpcError(
            INVALID_REQUEST,
            f"invalid request: 'id' must be an integer, a string or null, got {type_name(rid)}",
        )
    if isinstance(rid, str) and len(rid) > 128:
        raise RpcError(INVALID_REQUEST, "invalid request: 'id' longer than 128 characters")
    if isinstance(rid, int) and abs(rid) > 2**53:
        raise RpcError(INVALID_REQUEST, "invalid request: 'id' outside +-2**53")
    ok_id: RequestId = rid if has_id else None
    if msg.get("jsonrpc") != "2.0":
        raise RpcError(
            INVALID_REQUEST,
            f"invalid request: 'jsonrpc' must be \"2.0\", got {short_repr(msg.get('jsonrpc'))}",
            request_id=ok_id,
        )
    extra = sorted(set(msg) - {"jsonrpc", "method", "params", "id"})
    if extra:
        raise RpcError(
            INVALID_REQUEST,
            f"invalid request: unknown member(s) {', '.join(map(repr, extra))} "
            "(expected jsonrpc, method, params, id)",
            request_id=ok_id,
        )
    method = msg.get("method")
    if not isinstance(method, str):
        raise RpcError(
            INVALID_REQUEST,
            f"invalid request: 'method' must be a string, got {type_name(method)}",
            request_id=ok_id,
        )
    if not _METHOD_RE.match(method):
        raise RpcError(
            METHOD_NOT_FOUND, f"method not found: {short_repr(method)}", request_id=ok_id
        )
    params = msg.get("params", {})
    if not isinstance(params, dict):
        raise RpcError(
            INVALID_PARAMS,
            f"{method}: params must be an object of named parameters, got {type_name(params)}",
            request_id=ok_id,
        )
    return Request(method, Params(method, params), ok_id, not has_id)
