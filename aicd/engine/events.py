"""The engine's command sources and event sinks: JSON records on shared-memory rings
(the engine process) or in-process queues (virtual time: no JSON round trip)."""

from __future__ import annotations

import json
from collections import deque
from typing import Any

from aicd.engine.channels import ByteRing
from aicd.engine.state import CommandSource, EventSink

__all__ = ["CommandSource", "EventSink", "JsonCommandRing", "JsonEventRing", "ListChannel"]


class JsonEventRing:
    """Events as JSON records on a :class:`ByteRing` (full ring: dropped, counted)."""

    def __init__(self, ring: ByteRing) -> None:
        self.ring = ring

    def push(self, ev: dict[str, Any]) -> bool:
        return self.ring.push(json.dumps(ev, separators=(",", ":")).encode())


class JsonCommandRing:
    def __init__(self, ring: ByteRing) -> None:
        self.ring = ring

    def pending(self) -> bool:
        return bool(self.ring.hdr[0] != self.ring.hdr[1])

    def pop_all(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for blob in self.ring.pop_all():
            try:
                doc = json.loads(blob)
            except ValueError:
                doc = {"cmd": "<unparsable>", "raw": blob[:80].decode(errors="replace")}
            out.append(doc if isinstance(doc, dict) else {"cmd": "<not an object>"})
        return out


class ListChannel:
    """In-process command source and event sink (virtual time: no JSON round trip)."""

    def __init__(self, limit: int = 1_000_000) -> None:
        self.q: deque[dict[str, Any]] = deque()
        self.limit = limit
        self.drops = 0

    def push(self, ev: dict[str, Any]) -> bool:
        if len(self.q) >= self.limit:
            self.drops += 1
            return False
        self.q.append(ev)
        return True

    def pending(self) -> bool:
        return bool(self.q)

    def pop_all(self) -> list[dict[str, Any]]:
        out = list(self.q)
        self.q.clear()
        return out
