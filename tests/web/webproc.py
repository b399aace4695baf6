"""``aicd web`` as a real process for the tests: start it, learn its URL, call its API."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]
TOKEN = "test-token-0123456789abcdef"


def write_token(root: Path, mode: int = 0o640) -> Path:
    path = root / "web.token"
    path.write_text(TOKEN + "\n")
    path.chmod(mode)
    return path


class WebProcess:
    def __init__(self, socket: str, root: Path, *extra: str) -> None:
        self.log_path = root / f"web-{time.monotonic_ns()}.log"
        self.proc = subprocess.Popen(
            [*AICD, "web", "--socket", socket, "--listen", "127.0.0.1:0", *extra],
            stdout=subprocess.PIPE,
            stderr=open(self.log_path, "wb"),  # noqa: SIM115
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        assert self.proc.stdout is not None
        self.lines: list[str] = []
        self.url = ""
        deadline = time.monotonic() + 60
        while not self.url:
            line = self.proc.stdout.readline().decode()
            assert line or self.proc.poll() is None, f"aicd web exited: {self.log()}"
            assert time.monotonic() < deadline, f"aicd web printed no URL: {self.log()}"
            self.lines.append(line)
            m = re.search(r"aicd web: (http://\S+)", line)
            if m:
                self.url = m.group(1)
        # keep draining stdout (JSON log lines) so the process never blocks on a full pipe
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            self.lines.append(raw.decode())

    def log(self) -> str:
        return "".join(self.lines) + self.log_path.read_text()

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
            if code == 200:
                return body  # type: ignore[no-any-return]
            assert time.monotonic() < deadline, f"web never reached the daemon: {body}"
            time.sleep(0.1)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode
