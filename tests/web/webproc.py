"""``aicd web`` as a real process for the tests (aicd.web.processes) plus a request helper."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

from aicd.web import processes

AICD = processes.AICD
TOKEN = "test-token-0123456789abcdef"


def write_token(root: Path, mode: int = 0o640) -> Path:
    path = root / "web.token"
    path.write_text(TOKEN + "\n")
    path.chmod(mode)
    return path


class WebProcess(processes.WebProcess):
    def request(
        self,
        method: str,
        path: str,
        body: Any = None,
        token: str | None = None,
        raw: bytes | None = None,
    ) -> tuple[int, Any]:
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        req = urllib.request.Request(self.url.rstrip("/") + path, data=data, method=method)
        req.add_header("Content-Type", "application/json")
        if token is not None:
            req.add_header("Authorization", f"Bearer {token}")
        try:
            with urllib.request.urlopen(req, timeout=30) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read())

    def wait_connected(self, timeout_s: float = 30) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            code, body = self.request("GET", "/api/status")
            if code == 200 and body["web"]["daemon"]["connected"]:
                return body  # type: ignore[no-any-return]
            assert time.monotonic() < deadline, f"web never reached the daemon: {body}"
            time.sleep(0.1)
