"""A law's persistent state as plain values, checked field by field (see
:class:`aicd.control.protocols.StatefulLaw`).

Every state is a dict ``{"law": name, "version": N, <fields>}``. :func:`read_state`
checks the envelope and each field against its rule and returns the fields, or raises
ValueError naming the first field that does not fit; the law assigns nothing before
that check passed, so a bad state changes nothing. :func:`fingerprint` says what a state
belongs to: ``"<law>/state-v<N>"`` plus the shape parameters, e.g.
``"aic/state-v1/d_grid=-1e+05,...,1e+05"``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

Rule = Callable[[str, Any], Any]


def finite(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"state field {name!r}: expected a finite number, got {v!r}")
    return float(v)


def positive(name: str, v: Any) -> float:
    x = finite(name, v)
    if x <= 0.0:
        raise ValueError(f"state field {name!r}: expected a number > 0, got {v!r}")
    return x


def non_negative(name: str, v: Any) -> float:
    x = finite(name, v)
    if x < 0.0:
        raise ValueError(f"state field {name!r}: expected a number >= 0, got {v!r}")
    return x


def count(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"state field {name!r}: expected an integer >= 0, got {v!r}")
    return int(v)


def optional(rule: Rule) -> Rule:
    def check(name: str, v: Any) -> Any:
        return None if v is None else rule(name, v)

    return check


def one_of(*choices: str) -> Rule:
    def check(name: str, v: Any) -> str:
        if v not in choices:
            raise ValueError(f"state field {name!r}: expected one of {choices}, got {v!r}")
        return str(v)

    return check


def make_state(law: str, version: int, **fields: Any) -> dict[str, Any]:
    return {"law": law, "version": version, **fields}


def read_state(state: Any, law: str, version: int, rules: Mapping[str, Rule]) -> dict[str, Any]:
    """The checked fields of ``state`` (see module doc); raises ValueError naming one."""
    if not isinstance(state, dict):
        raise ValueError(f"{law} state: expected a mapping, got {type(state).__name__}")
    if state.get("law") != law:
        raise ValueError(f"state field 'law': expected {law!r}, got {state.get('law')!r}")
    if state.get("version") != version:
        raise ValueError(
            f"state field 'version': expected {version} (the {law} state schema), "
            f"got {state.get('version')!r}"
        )
    fields = {k: v for k, v in state.items() if k not in ("law", "version")}
    unknown = sorted(set(fields) - set(rules))
    if unknown:
        raise ValueError(f"state field {unknown[0]!r}: unknown; expected {sorted(rules)}")
    missing = sorted(set(rules) - set(fields))
    if missing:
        raise ValueError(f"state field {missing[0]!r}: missing")
    return {k: rules[k](k, fields[k]) for k in rules}


def fingerprint(law: str, version: int, **shape: Any) -> str:
    parts = [f"{law}/state-v{version}"]
    for key, value in shape.items():
        text = ",".join(f"{v:g}" for v in value) if isinstance(value, tuple | list) else value
        parts.append(f"{key}={text}")
    return "/".join(parts)
