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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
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
_MISSING: Final = object()
_MAX_REPR = 80
MAX_INT_DIGITS: Final = 100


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


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= _MAX_REPR else text[: _MAX_REPR - 3] + "..."


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "object"
    return type(value).__name__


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
            INVALID_REQUEST, f"invalid request: expected a JSON object, got {_type_name(msg)}"
        )
    has_id = "id" in msg
    rid = msg.get("id")
    if has_id and (isinstance(rid, bool) or not isinstance(rid, int | str | None)):
        raise RpcError(
            INVALID_REQUEST,
            f"invalid request: 'id' must be an integer, a string or null, got {_type_name(rid)}",
        )
    if isinstance(rid, str) and len(rid) > 128:
        raise RpcError(INVALID_REQUEST, "invalid request: 'id' longer than 128 characters")
    if isinstance(rid, int) and abs(rid) > 2**53:
        raise RpcError(INVALID_REQUEST, "invalid request: 'id' outside +-2**53")
    ok_id: RequestId = rid if has_id else None
    if msg.get("jsonrpc") != "2.0":
        raise RpcError(
            INVALID_REQUEST,
            f"invalid request: 'jsonrpc' must be \"2.0\", got {_short(msg.get('jsonrpc'))}",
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
            f"invalid request: 'method' must be a string, got {_type_name(method)}",
            request_id=ok_id,
        )
    if not _METHOD_RE.match(method):
        raise RpcError(METHOD_NOT_FOUND, f"method not found: {_short(method)}", request_id=ok_id)
    params = msg.get("params", {})
    if not isinstance(params, dict):
        raise RpcError(
            INVALID_PARAMS,
            f"{method}: params must be an object of named parameters, got {_type_name(params)}",
            request_id=ok_id,
        )
    return Request(method, Params(method, params), ok_id, not has_id)


class Params:
    """Typed access to a request's named parameters (Klipper-webhooks style)."""

    def __init__(self, method: str, raw: Mapping[str, Any]) -> None:
        self.method = method
        self.raw = dict(raw)
        self._used: set[str] = set()

    def _fail(self, name: str, expected: str, got: Any = _MISSING) -> RpcError:
        if got is _MISSING:
            msg = f"{self.method}: param {name!r} is required (expected {expected})"
            data: dict[str, Any] = {"param": name, "expected": expected}
        else:
            msg = f"{self.method}: param {name!r}: expected {expected}, got {_short(got)}"
            data = {"param": name, "expected": expected, "got": _short(got)}
        return RpcError(INVALID_PARAMS, msg, data)

    def _get(self, name: str, default: Any, expected: str) -> Any:
        self._used.add(name)
        if name not in self.raw:
            if default is _MISSING:
                raise self._fail(name, expected)
            return default
        return self.raw[name]

    def has(self, name: str) -> bool:
        return name in self.raw

    def get_int(
        self,
        name: str,
        default: Any = _MISSING,
        minval: int | None = None,
        maxval: int | None = None,
        unit: str = "",
    ) -> int:
        expected = _int_expectation(minval, maxval, unit)
        value = self._get(name, default, expected)
        if value is default and name not in self.raw:
            return value  # type: ignore[no-any-return]
        if not _is_int(value) or not _in_range(value, minval, maxval):
            raise self._fail(name, expected, value)
        return int(value)

    def get_float(
        self,
        name: str,
        default: Any = _MISSING,
        minval: float | None = None,
        maxval: float | None = None,
        unit: str = "",
    ) -> float:
        expected = _range_text("a finite number", minval, maxval, unit)
        value = self._get(name, default, expected)
        if value is default and name not in self.raw:
            return value  # type: ignore[no-any-return]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self._fail(name, expected, value)
        fval = float(value)
        if not math.isfinite(fval) or not _in_range(fval, minval, maxval):
            raise self._fail(name, expected, value)
        return fval

    def get_bool(self, name: str, default: Any = _MISSING) -> bool:
        value = self._get(name, default, "true or false")
        if value is default and name not in self.raw:
            return value  # type: ignore[no-any-return]
        if not isinstance(value, bool):
            raise self._fail(name, "true or false", value)
        return value

    def get_str(
        self,
        name: str,
        default: Any = _MISSING,
        choices: Sequence[str] | None = None,
        pattern: str | None = None,
        max_len: int = 256,
        nullable: bool = False,
    ) -> Any:
        if choices is not None:
            expected = "one of " + ", ".join(repr(c) for c in choices)
        elif pattern is not None:
            expected = f"a string matching {pattern} (at most {max_len} characters)"
        else:
            expected = f"a string of at most {max_len} characters"
        if nullable:
            expected += " or null"
        value = self._get(name, default, expected)
        if value is default and name not in self.raw:
            return value
        if value is None and nullable:
            return None
        if not isinstance(value, str) or len(value) > max_len:
            raise self._fail(name, expected, value)
        if choices is not None and value not in choices:
            raise self._fail(name, expected, value)
        if pattern is not None and not re.fullmatch(pattern, value):
            raise self._fail(name, expected, value)
        return value

    def get_int_list(
        self,
        name: str,
        default: Any = _MISSING,
        minval: int | None = None,
        maxval: int | None = None,
        min_len: int = 0,
        max_len: int = 1_000_000,
        unit: str = "",
    ) -> list[int]:
        item = _int_expectation(minval, maxval, unit)
        expected = f"an array of {min_len}..{max_len} items, each {item}"
        value = self._get(name, default, expected)
        if value is default and name not in self.raw:
            return value  # type: ignore[no-any-return]
        if not isinstance(value, list) or not min_len <= len(value) <= max_len:
            got = f"an array of {len(value)} items" if isinstance(value, list) else value
            raise self._fail(name, expected, got)
        for i, v in enumerate(value):
            if not _is_int(v) or not _in_range(v, minval, maxval):
                raise self._fail(f"{name}[{i}]", item, v)
        return [int(v) for v in value]

    def get_str_list(
        self, name: str, default: Any = _MISSING, choices: Sequence[str] = ()
    ) -> list[str]:
        expected = "an array of strings, each one of " + ", ".join(repr(c) for c in choices)
        value = self._get(name, default, expected)
        if value is default and name not in self.raw:
            return value  # type: ignore[no-any-return]
        if not isinstance(value, list):
            raise self._fail(name, expected, value)
        for i, v in enumerate(value):
            if not isinstance(v, str) or (choices and v not in choices):
                raise self._fail(f"{name}[{i}]", "one of " + ", ".join(map(repr, choices)), v)
        return list(value)

    def get_object(self, name: str, default: Any = _MISSING) -> dict[str, Any]:
        value = self._get(name, default, "an object")
        if value is default and name not in self.raw:
            return value  # type: ignore[no-any-return]
        if not isinstance(value, dict):
            raise self._fail(name, "an object", value)
        return value

    def finish(self) -> None:
        """Refuse parameters no getter asked for (a typo must not be silently ignored)."""
        unknown = sorted(set(self.raw) - self._used)
        if unknown:
            known = ", ".join(sorted(self._used)) or "none"
            raise RpcError(
                INVALID_PARAMS,
                f"{self.method}: unknown param(s) {', '.join(map(repr, unknown))} "
                f"(expected: {known})",
                {"unknown": unknown, "expected": sorted(self._used)},
            )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _in_range(value: float, minval: float | None, maxval: float | None) -> bool:
    return (minval is None or value >= minval) and (maxval is None or value <= maxval)


def _range_text(kind: str, minval: float | None, maxval: float | None, unit: str) -> str:
    text = kind
    if minval is not None and maxval is not None:
        text += f" in [{minval}, {maxval}]"
    elif minval is not None:
        text += f" >= {minval}"
    elif maxval is not None:
        text += f" <= {maxval}"
    return f"{text} ({unit})" if unit else text


def _int_expectation(minval: int | None, maxval: int | None, unit: str) -> str:
    return _range_text("an integer", minval, maxval, unit)
