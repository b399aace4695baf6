"""The law-state document: one law's learned state with what it belongs to, checksummed.

Format ``aicd-law-state`` version 2 (what aicd writes, one file per law, see
aicd.daemon.mapstore)::

    {"schema": "aicd-law-state", "version": 2,
     "saved_at": "2026-12-17T10:00:00.000000+00:00", "saves": 17,
     "fingerprint": "<sha256 hex of belongs_to>",
     "belongs_to": {"driver.name": "sim", "driver.params": {...},
                    "controller.aic.d_grid": [...]},
     "record": {"method": "aic", "fingerprint": "aic/state-v1/d_grid=-1e+05,...",
                "schema": 1, "state": {...}},
     "checksum": "<sha256 hex of the canonical JSON of record>"}

* ``belongs_to`` is the plant (driver name and validated params) and the AIC grid; its
  fingerprint must match the running config's.
* ``record`` is keyed by ``method``; ``fingerprint`` is the law's own
  (``StatefulLaw.state_fingerprint``: law, state schema version, shape parameters) and
  must equal the configured law's: a state that belongs to another law or shape is never
  loaded; ``schema`` is the law's state schema version; ``state`` is what the law keeps.
  AIC's record (schema 1) holds what ``AICMap.to_dict`` gives.

Format ``aicd-map`` version 1 (before the law-state store; AIC only) is still read:
``{"schema": "aicd-map", "version": 1, ..., "fingerprint", "belongs_to", "checksum"
(of map), "map": {...}}``. It is AIC's record with the same ``belongs_to``.

Checks, each a :class:`MapFileError` naming what is wrong: JSON object, schema and
version, a valid state (AIC: a valid, finite AICMap), checksum, the fingerprint of
``belongs_to``, the running config's fingerprint (:class:`ForeignStateError`), the
configured law's fingerprint (:class:`LawMismatchError`, naming both).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from aicd.config import LoadedConfig

SCHEMA: Final = "aicd-law-state"
VERSION: Final = 2
LEGACY_SCHEMA: Final = "aicd-map"
LEGACY_VERSION: Final = 1
#: AIC's record schema: the state is AICMap.to_dict()
AIC_STATE_SCHEMA: Final = 1


class MapFileError(ValueError):
    """A state file or an imported document is unusable; the message says why."""


class ForeignStateError(MapFileError):
    """The document belongs to another configuration (plant or grid)."""


class LawMismatchError(MapFileError):
    """The record's law fingerprint is not the configured law's."""


@dataclass(frozen=True)
class LawKey:
    """Which law's state a store holds: its method, fingerprint and state schema."""

    method: str
    fingerprint: str
    schema: int


def canonical(value: Any) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def sha256_hex(value: Any) -> str:
    return hashlib.sha256(canonical(value)).hexdigest()


def belongs_to(loaded: LoadedConfig) -> dict[str, Any]:
    """What a state is only valid for: the plant (driver name and validated params,
    defaults included) and the AIC displacement grid of the validated config."""
    cfg = loaded.config
    return {
        "driver.name": cfg.driver.name,
        "driver.params": loaded.driver_params.model_dump(mode="json"),
        "controller.aic.d_grid": [float(x) for x in cfg.controller.aic.d_grid],
    }


def aic_key(belongs: Mapping[str, Any]) -> LawKey:
    """AIC's key for a config: its fingerprint as ``StatefulLaw.state_fingerprint``
    words it (``aic/state-v1/d_grid=<each value as %g, comma-separated>``)."""
    grid = ",".join(f"{float(v):g}" for v in belongs.get("controller.aic.d_grid", []))
    return LawKey("aic", f"aic/state-v{AIC_STATE_SCHEMA}/d_grid={grid}", AIC_STATE_SCHEMA)


def check_map(value: Any) -> dict[str, Any]:
    """A valid AICMap dict (``aicd.control.aicmap.AICMap.from_dict`` accepts it, every
    number finite); returned unchanged. Raises MapFileError naming the problem."""
    from aicd.control.aicmap import AICMap

    if not isinstance(value, dict) or not value:
        raise MapFileError("map: expected a non-empty object (an AIC map)")
    _check_finite(value, "map")
    try:
        AICMap.from_dict(value)
    except (TypeError, ValueError) as exc:
        raise MapFileError(
            f"map: not a valid AIC map ({exc}); expected what AICMap.to_dict() gives"
        ) from None
    return value


def check_state(method: str, state: Any) -> dict[str, Any]:
    """A state fit to store for ``method`` (AIC: check_map; others: a finite object)."""
    if method == "aic":
        return check_map(state)
    if not isinstance(state, dict):
        raise MapFileError(f"state: expected an object (the {method} law's state)")
    _check_finite(state, "state")
    return state


def _check_finite(value: Any, where: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise MapFileError(f"{where}: non-finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")


def make_document(
    state: Mapping[str, Any],
    belongs: Mapping[str, Any],
    saves: int = 0,
    key: LawKey | None = None,
) -> dict[str, Any]:
    """A version-2 document of ``state`` (the law of ``key``, AIC's by default)."""
    k = key if key is not None else aic_key(belongs)
    record = {
        "method": k.method,
        "fingerprint": k.fingerprint,
        "schema": k.schema,
        "state": check_state(k.method, dict(state)),
    }
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "saved_at": datetime.now(UTC).isoformat(),
        "saves": saves,
        "fingerprint": sha256_hex(dict(belongs)),
        "belongs_to": dict(belongs),
        "record": record,
        "checksum": sha256_hex(record),
    }


def is_legacy(doc: Any) -> bool:
    return isinstance(doc, dict) and doc.get("schema") == LEGACY_SCHEMA


def parse_document(doc: Any, fingerprint: str | None, key: LawKey | None = None) -> dict[str, Any]:
    """Validate a document (version 2, or AIC's version 1); return its state.

    ``fingerprint`` is the running config's (None skips that match and the law's);
    ``key`` the configured law's (None: AIC's for the document's own belongs_to)."""
    if not isinstance(doc, dict):
        raise MapFileError("expected a JSON object (an aicd law-state document)")
    _check_envelope(doc)
    belongs = doc.get("belongs_to")
    if not isinstance(belongs, dict) or doc.get("fingerprint") != sha256_hex(belongs):
        raise MapFileError("fingerprint does not match its belongs_to section (corrupt)")
    want = key if key is not None else aic_key(belongs)
    if is_legacy(doc):
        state = check_map(doc.get("map"))
        if doc.get("checksum") != sha256_hex(state):
            raise MapFileError("checksum does not match the map (the file is corrupt)")
        record: dict[str, Any] = {
            "method": "aic", "fingerprint": aic_key(belongs).fingerprint, "state": state,
        }  # fmt: skip
    else:
        record = _check_record(doc.get("record"), want.method)
        if doc.get("checksum") != sha256_hex(record):
            raise MapFileError("checksum does not match the record (the file is corrupt)")
        state = record["state"]
    if fingerprint is not None and doc["fingerprint"] != fingerprint:
        raise ForeignStateError(
            "the map belongs to another configuration (fingerprint "
            f"{str(doc['fingerprint'])[:12]}, running config {fingerprint[:12]}; "
            f"it was made for {json.dumps(belongs, sort_keys=True)[:200]})"
        )
    if fingerprint is not None and record["fingerprint"] != want.fingerprint:
        raise LawMismatchError(
            f"the stored {record['method']} state has law fingerprint "
            f"{record['fingerprint']!r}, the configured law's is {want.fingerprint!r}"
        )
    return state


def _check_envelope(doc: dict[str, Any]) -> None:
    if doc.get("schema") not in (SCHEMA, LEGACY_SCHEMA):
        raise MapFileError(
            f"schema is {doc.get('schema')!r}, expected {SCHEMA!r} (or {LEGACY_SCHEMA!r})"
        )
    want = VERSION if doc.get("schema") == SCHEMA else LEGACY_VERSION
    if doc.get("version") != want:
        raise MapFileError(
            f"version is {doc.get('version')!r}, expected {want} (schema {doc['schema']})"
        )


def _check_record(record: Any, method: str) -> dict[str, Any]:
    if not isinstance(record, dict):
        raise MapFileError("record: expected an object {method, fingerprint, schema, state}")
    extra = sorted(set(record) - {"method", "fingerprint", "schema", "state"})
    if extra:
        raise MapFileError(f"record: unknown key(s) {extra}")
    if record.get("method") != method:
        raise MapFileError(f"record: method is {record.get('method')!r}, expected {method!r}")
    if not isinstance(record.get("fingerprint"), str):
        raise MapFileError("record: fingerprint must be a string")
    schema = record.get("schema")
    if isinstance(schema, bool) or not isinstance(schema, int):
        raise MapFileError(f"record: schema must be an integer, got {schema!r}")
    check_state(method, record.get("state"))
    return record
