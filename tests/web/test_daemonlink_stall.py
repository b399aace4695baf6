"""The view's link to the daemon notices a daemon that stops answering (the socket stays
open: a hung or SIGSTOPped daemon, or a dead supervisor whose socket a child still holds)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

from aicd.web.daemonlink import DaemonLink


async def _silent_after_hello(path: str, answered: list[str]) -> asyncio.Server:
    """A daemon that answers the link's three connect calls, then nothing more."""

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        while line := await reader.readline():
            req = json.loads(line)
            answered.append(req["method"])
            if len(answered) > 3:
                continue  # hung: reads, never answers, keeps the socket open
            result: Any = {"mode": "idle"} if req["method"] != "map.get" else None
            writer.write((json.dumps({"id": req["id"], "result": result}) + "\n").encode())
            await writer.drain()

    return await asyncio.start_unix_server(serve, path)


def test_a_daemon_that_stops_answering_is_shown_disconnected(tmp_path: Path) -> None:
    published: list[dict[str, Any]] = []

    async def scenario() -> None:
        answered: list[str] = []
        sock = str(tmp_path / "d.sock")
        server = await _silent_after_hello(sock, answered)
        link = DaemonLink(sock, published.append, status_poll_s=0.05, status_timeout_s=0.2)
        task = asyncio.create_task(link.run())
        try:
            async with asyncio.timeout(30):
                while not any(m.get("type") == "daemon" and m.get("connected") for m in published):
                    await asyncio.sleep(0.01)
                assert link.connected
                while link.connected:
                    await asyncio.sleep(0.01)
        finally:
            task.cancel()
            server.close()
        assert answered[:3] == ["subscribe", "status", "map.get"]
        assert "stopped answering" in (link.last_error or "")
        lost = [m for m in published if m.get("type") == "daemon" and not m.get("connected")]
        assert lost, published

    asyncio.run(scenario())
