"""``aicd laws``: list the control laws registered in the entry-point group ``aicd.laws``.

Per law: its name, kind (impulse, trainable, sample, hybrid), where it comes from
(distribution + version, entry point), the config section its params are read from and
each param with its default. A law that fails to import is listed as FAILED (exit 1).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from aicd.control import registry


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="one JSON document")


def describe(name: str) -> dict[str, Any]:
    """Everything ``aicd laws`` says about ``name`` (raises if it cannot be imported)."""
    where = registry.origin(name)
    law = registry.plugin(name)
    params: dict[str, Any] = {}
    if law.params_model is not None:
        for key, field in law.params_model.model_fields.items():
            default = None if field.is_required() else field.get_default(call_default_factory=True)
            params[key] = {"default": default, "description": field.description or ""}
    return {
        "name": name,
        "kind": law.kind,
        "summary": law.summary,
        "distribution": where.distribution,
        "version": where.version,
        "entry_point": where.entry_point,
        "section": law.section,
        "params": params,
    }


def run(args: argparse.Namespace) -> int:
    status = 0
    laws: list[dict[str, Any]] = []
    for name in registry.law_names():
        try:
            laws.append(describe(name))
        except Exception as exc:  # one broken plug-in must not hide the others
            where = registry.origin(name)
            laws.append({"name": name, "error": str(exc), "entry_point": where.entry_point})
            status = 1
    if args.json:
        print(json.dumps({"laws": laws}, default=str))
        return status
    for law in laws:
        if "error" in law:
            print(f"{law['name']}: FAILED ({law['entry_point']}): {law['error']}")
            continue
        print(
            f"{law['name']} [{law['kind']}] {law['summary']}\n"
            f"  from {law['distribution']} {law['version']} ({law['entry_point']}); "
            f"params in {law['section'] or '(none)'}"
        )
        for key, p in law["params"].items():
            note = f"  # {p['description']}" if p["description"] else ""
            print(f"    {key}: {p['default']!r}{note}")
    return status
