"""The test harness: a supervisor on a real Unix socket in a background thread, against
the in-process EngineLink test double (fake_engine.py) or any other EngineLink."""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from fake_engine import FakeEngineLink

from aicd.client import AicdClient
from aicd.config import AicdConfig, LoadedConfig
from aicd.daemon.notify import Notifier
from aicd.daemon.supervisor import Supervisor
from drivers.base import DriverParams

_PLUGIN_MODULE = """
from aicd.control.registry import LawPlugin

def _build(cfg):
    raise ValueError("a test law: the daemon never builds it, the engine does")

PLUGIN = LawPlugin(name={name!r}, summary={summary!r}, build=_build)
"""


@contextlib.contextmanager
def plugin_law(root: Path, name: str, summary: str) -> Iterator[str]:
    """A law ``name`` installed as an ``aicd.laws`` entry point of a real dist-info in
    ``root`` (on sys.path while the context lasts); only the engine could build it."""
    from aicd.control import registry

    module = "aicd_" + name.replace("-", "_")
    (root / module).mkdir(parents=True)
    (root / module / "__init__.py").write_text(_PLUGIN_MODULE.format(name=name, summary=summary))
    dist = root / f"{module}-0.1.dist-info"
    dist.mkdir()
    dist_name = module.replace("_", "-")
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist_name}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[aicd.laws]\n{name} = {module}:PLUGIN\n")
    sys.path.insert(0, str(root))
    registry._entry_points.cache_clear()  # the registry reads entry points once
    try:
        yield name
    finally:
        sys.path.remove(str(root))
        registry._entry_points.cache_clear()


def make_loaded(daemon: dict[str, Any], extra: dict[str, Any] | None = None) -> LoadedConfig:
    raw: dict[str, Any] = {
        "driver": {"name": "fake", "params": {"seed": 1}},
        "controller": {"method": "aic"},
        "daemon": daemon,
        **(extra or {}),
    }
    cfg = AicdConfig.model_validate(raw)
    return LoadedConfig(source="test.yaml", config=cfg, driver_params=DriverParams(), raw=raw)


class Harness:
    def __init__(self, root: Path, link: FakeEngineLink | None = None, **daemon: Any) -> None:
        self.root = root
        self.socket = str(root / "s")
        self.state_dir = root / "state"
        self.link = link if link is not None else FakeEngineLink()
        self.daemon = {
            "socket_path": self.socket,
            "socket_group": None,
            "state_dir": str(self.state_dir),
            "map_save_interval_s": 0.05,
            **daemon,
        }
        self.notify_addr: str | None = None
        self.sup: Supervisor | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self.thread: threading.Thread | None = None
        self.exit_code: int | None = None

    def start(
        self,
        wait_ready: bool = True,
        loaded: LoadedConfig | None = None,
        config_path: str | None = None,
        before_run: Callable[[Supervisor], None] | None = None,
    ) -> Supervisor:
        self.sup = Supervisor(
            loaded if loaded is not None else make_loaded(self.daemon),
            lambda _cfg: self.link,
            notifier=Notifier(self.notify_addr or ""),
            config_path=config_path,
        )
        if before_run is not None:
            before_run(self.sup)
        started = threading.Event()

        def main() -> None:
            async def go() -> int:
                self.loop = asyncio.get_running_loop()
                started.set()
                assert self.sup is not None
                return await self.sup.run(install_signals=False)

            self.exit_code = asyncio.run(go())

        self.thread = threading.Thread(target=main, daemon=True)
        self.thread.start()
        started.wait(5)
        if wait_ready:
            deadline = time.monotonic() + 10
            while self.sup.state != "ready":
                assert self.thread.is_alive(), f"daemon exited with {self.exit_code}"
                assert time.monotonic() < deadline, "daemon never became ready"
                time.sleep(0.01)
        return self.sup

    def client(self, timeout_s: float = 10.0) -> AicdClient:
        return AicdClient(self.socket, timeout_s=timeout_s)

    def call(self, method: str, params: dict[str, Any] | None = None) -> Any:
        with self.client() as c:
            return c.call(method, params)

    def stop(self) -> int | None:
        if self.thread is not None and self.thread.is_alive():
            assert self.loop is not None and self.sup is not None
            self.loop.call_soon_threadsafe(self.sup.request_shutdown, "test")
            self.thread.join(15)
            assert not self.thread.is_alive(), "daemon did not stop"
        return self.exit_code


def wait_for(pred: Any, timeout_s: float = 10.0) -> None:
    """Poll ``pred`` until it is true; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not pred():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


NOBODY = 65534


def exchange_as_nobody(path: str, data: bytes, lines: int = 1) -> bytes:
    """Fork a child that becomes uid/gid nobody, connects to ``path``, sends ``data`` and
    reads until ``lines`` lines came (or the daemon closed); return what it read."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(r)
            os.setgid(NOBODY)
            os.setgroups([])
            os.setuid(NOBODY)
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.settimeout(5)
            s.connect(path)
            got = b""
            with contextlib.suppress(OSError):  # a refusal may close the socket first
                s.sendall(data)
            with contextlib.suppress(OSError):
                while got.count(b"\n") < lines and (chunk := s.recv(65536)):
                    got += chunk
            os.write(w, got)
        finally:
            os._exit(0)
    os.close(w)
    out = b""
    while chunk := os.read(r, 65536):
        out += chunk
    os.close(r)
    os.waitpid(pid, 0)
    return out
