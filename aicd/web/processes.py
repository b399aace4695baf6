"""Real ``aicd run`` and ``aicd web`` processes, for the browser tests and the web benchmark.

:class:`DaemonProcess` starts the daemon on a config (the simulated ECP 220 in real time by
default) with its own socket and state dir, and waits until it is ready with a map (a
cold start trains first; a restart on the same state dir loads the map from disk).
:class:`WebProcess` starts ``aicd web --listen 127.0.0.1:0`` and reads the URL it prints.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from aicd.client import AicdClient, ConnectionFailed
from aicd.config import DEFAULT_CONFIG

AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]


def _stop(proc: subprocess.Popen[Any] | None, timeout_s: float = 30.0) -> int | None:
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class DaemonProcess:
    def __init__(self, root: Path, watchdog_ms: float = 500.0, config: Path = DEFAULT_CONFIG):
        self.root = root
        self.socket = str(root / "aicd.sock")
        self.state_dir = root / "state"
        self.config = root / "aicd-web-test.yaml"
        raw = yaml.safe_load(config.read_text())
        raw.setdefault("engine", {})["watchdog_ms"] = watchdog_ms
        # a shared, loaded machine can take longer than the 15 s default to start the engine
        raw.setdefault("daemon", {})["engine_start_timeout_s"] = 60.0
        self.config.write_text(yaml.safe_dump(raw))
        self.log = root / "aicd.log"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, timeout_s: float = 120.0) -> None:
        self.proc = subprocess.Popen(
            [*AICD, "run", "--config", str(self.config), "--socket", self.socket,
             "--state-dir", str(self.state_dir)],
            stdout=open(self.log, "ab"),  # noqa: SIM115
            stderr=subprocess.STDOUT,
        )  # fmt: skip
        try:
            self._wait_ready(timeout_s)
        except BaseException:
            _stop(self.proc)  # a daemon that did not come up is not left running
            raise

    def _wait_ready(self, timeout_s: float) -> None:
        assert self.proc is not None
        deadline = time.monotonic() + timeout_s
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"aicd exited: {self.log.read_text()[-3000:]}")
            if time.monotonic() > deadline:
                raise RuntimeError("aicd never became ready")
            try:
                st = self.call("status")
                if st["state"] == "ready" and st["motion"] is None:
                    if st["map"]["source"] not in ("disk", "trained"):
                        raise RuntimeError(f"no map after start-up: {st['map']}")
                    return
            except ConnectionFailed:
                pass
            time.sleep(0.2)

    def call(self, method: str, params: dict[str, Any] | None = None) -> Any:
        with AicdClient(self.socket, timeout_s=60) as c:
            return c.call(method, params)

    def stop(self) -> int | None:
        return _stop(self.proc)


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
            if not line and self.proc.poll() is not None:
                raise RuntimeError(f"aicd web exited: {self.log()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"aicd web printed no URL: {self.log()}")
            self.lines.append(line)
            m = re.search(r"aicd web: (http://\S+)", line)
            if m:
                self.url = m.group(1)
        # keep draining stdout (the log) so that the process never blocks on a full pipe
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            self.lines.append(raw.decode())

    def log(self) -> str:
        return "".join(self.lines) + self.log_path.read_text()

    def get_json(self, path: str) -> tuple[int, Any]:
        import urllib.error
        import urllib.request

        try:
            with urllib.request.urlopen(self.url.rstrip("/") + path, timeout=30) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read())

    def stop(self) -> int | None:
        return _stop(self.proc, 15.0)
