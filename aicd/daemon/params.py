"""Typed access to a request's named parameters (Klipper-webhooks style).

Each getter (``get_int``, ``get_float``, ``get_bool``, ``get_str``, ``get_int_list``,
``get_str_list``, ``get_object``) names the method and the parameter, states what was
expected (type, range with its unit, choices) and what came, and raises
:class:`aicd.daemon.rpcerrors.RpcError` (-32602) without changing anything.
:meth:`Params.finish` refuses parameters no getter asked for, so a typo is an error,
not a silently ignored option. Booleans are never integers here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any, Final

from aicd.daemon.rpcerrors import INVALID_PARAMS, RpcError, short_repr

_MISSING: Final = object()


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
            msg = f"{self.method}: param {name!r}: expected {expected}, got {short_repr(got)}"
            data = {"param": name, "expected": expected, "got": short_repr(got)}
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
