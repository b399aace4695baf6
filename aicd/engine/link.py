"""The two :class:`~aicd.engine.api.EngineLink` implementations.

* :class:`ProcessEngineLink` (real time; what the daemon uses): creates the shared
  memory, spawns the engine process (``python -m aicd.engine.link``: a fresh interpreter,
  nothing inherited from the supervisor's heap), waits until the driver is ACTIVE and
  a first good cycle ran, then talks to it through the rings.
* :class:`LocalEngineLink` (virtual time; tests, the study, ``aicd demo``): the same
  :class:`~aicd.engine.engine.Engine` in this process on a :class:`VirtualClock`;
  time moves only inside :meth:`LocalEngineLink.run` (as fast as the compiled loop
  goes). Commands and events are Python dicts on in-process queues.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from aicd.config import AicdConfig, LoadedConfig
from aicd.engine import kernels as K
from aicd.engine.channels import Channels, SharedChannels, sizes_from_config
from aicd.engine.clock import VirtualClock
from aicd.engine.engine import Engine, ListChannel, status_from
from drivers.base import Driver, DriverParams


def build_driver(cfg: AicdConfig, params: DriverParams | dict[str, Any], clock: Any) -> Driver:
    from drivers.registry import load

    cls = load(cfg.driver.name)
    return cls(params, clock)


class _SharedState:
    """What both links read straight from the engine's state: samples and heartbeats."""

    @property
    def channels(self) -> Channels:
        raise NotImplementedError

    def read_samples(self, max_samples: int = 100_000) -> np.ndarray:
        return self.channels.samples.read(max_samples)

    def heartbeat(self) -> None:
        self.channels.si[K.I_HB_SUP] += 1

    def engine_heartbeat(self) -> int:
        return int(self.channels.si[K.I_ENGINE_HB])

    def _status(self) -> dict[str, Any]:
        ch = self.channels
        return status_from(ch.si, ch.sf, ch.info.read(), ch.samples.drops)


class LocalEngineLink(_SharedState):
    """In-process engine on a virtual clock (see module docstring)."""

    def __init__(
        self,
        config: LoadedConfig | AicdConfig,
        *,
        driver: Driver | None = None,
        laws: dict[str, Any] | None = None,
        factory: Callable[[str], Any] | None = None,
        fast: bool = True,
        watchdog: bool = False,
        samples: bool = True,
    ) -> None:
        if isinstance(config, LoadedConfig):
            cfg = config.config
            params: Any = config.driver_params
        else:
            cfg = config
            params = dict(cfg.driver.params)
        self.config = cfg
        self.clock = VirtualClock()
        self.driver = driver if driver is not None else build_driver(cfg, params, self.clock)
        if driver is not None:
            driver.clock = self.clock
        sizes = sizes_from_config(cfg.engine)
        self._channels = Channels.local(sizes)
        if not samples:
            self._channels.si[K.I_RING_CAP] = 0
        self._cmds = ListChannel()
        self._events = ListChannel()
        self.engine = Engine(
            cfg,
            self.driver,
            self.clock,
            self._channels,
            commands=self._cmds,
            events=self._events,
            laws=laws,
            factory=factory,
            fast=fast,
            watchdog=watchdog,
            rt_report={"sched": "virtual", "degraded": False, "virtual": True},
        )
        self._stopped = False
        self._moves = 0

    @property
    def channels(self) -> Channels:
        return self._channels

    # -- EngineLink ------------------------------------------------------------------
    def start(self, timeout_s: float = 10.0) -> None:
        self.engine.start()

    def post(self, command: dict[str, Any]) -> None:
        if not isinstance(command, dict):
            raise TypeError(f"command must be a dict, got {type(command).__name__}")
        if len(self._cmds.q) >= self._cmds.limit:
            raise OverflowError("command queue full")
        self._cmds.q.append(dict(command))

    def poll_events(self, max_events: int = 1000) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        q = self._events.q
        while q and len(out) < max_events:
            out.append(q.popleft())
        return out

    def current_map(self) -> dict[str, Any] | None:
        return self.engine.current_map()

    def status(self) -> dict[str, Any]:
        return self._status()

    def stop(self, timeout_s: float = 5.0) -> None:
        if self._stopped:
            return
        self._stopped = True
        self.engine.zero_and_close()

    def exit_status(self) -> int | None:
        return None  # in-process: it ends with its caller

    # -- virtual time ------------------------------------------------------------------
    def run(self, seconds: float | None = None, *, until_idle: bool = True) -> None:
        """Advance virtual time until idle (default) and/or for ``seconds``."""
        self.engine.run_virtual(seconds=seconds, until_idle=until_idle)

    def move(
        self, reference: int, tolerance: float = 0, method: str | None = None
    ) -> dict[str, Any]:
        """Post a move, run until idle, return its ``done`` event (other events stay queued)."""
        self._moves += 1
        cid = f"move-{self._moves}"
        self.post(
            {
                "cmd": "move",
                "id": cid,
                "reference": reference,
                "tolerance": tolerance,
                "method": method,
            }
        )
        self.run()
        for ev in reversed(self._events.q):
            if ev.get("ev") == "done" and ev.get("cmd_id") == cid:
                return dict(ev)
            if ev.get("ev") == "error" and ev.get("cmd_id") == cid:
                raise ValueError(ev["message"])
        raise RuntimeError("move ended without a done event")

    @property
    def now_s(self) -> float:
        return self.clock.now_ns() * 1e-9


def engine_main(argv: list[str] | None = None) -> int:
    """The engine process: ``python -m aicd.engine.link SHM SIZES REALTIME PARENT_PID``.

    The config (the raw, already validated document) comes as JSON on stdin.
    """
    import sys

    from aicd.config import load_config_text
    from aicd.engine.clock import MonotonicClock
    from aicd.engine.engine import JsonCommandRing, JsonEventRing
    from aicd.engine.rt import setup_realtime

    args = sys.argv[1:] if argv is None else argv
    shm_name, sizes_json, realtime_flag = args[0], args[1], args[2]
    sizes = {str(k): int(v) for k, v in json.loads(sizes_json).items()}
    raw_config = json.loads(sys.stdin.read())
    sc = SharedChannels.attach(shm_name, sizes)
    ch = sc.channels
    assert ch is not None
    events = JsonEventRing(ch.events)
    try:
        loaded = load_config_text(json.dumps(raw_config), "<engine>")
        cfg = loaded.config
        report = setup_realtime(cfg.engine.realtime, realtime=realtime_flag == "1")
        if len(args) > 3 and os.getppid() != int(args[3]):
            raise RuntimeError("the supervisor died before the engine came up")
        for w in report["warnings"]:
            print(f"aicd engine: warning: {w}", file=sys.stderr, flush=True)
        clock = MonotonicClock(cfg.engine.realtime.spin_us)
        driver = build_driver(cfg, loaded.driver_params, clock)
        engine = Engine(
            cfg,
            driver,
            clock,
            ch,
            commands=JsonCommandRing(ch.commands),
            events=events,
            rt_report=report,
        )
        if len(args) > 3:
            engine.parent_pid = int(args[3])
    except BaseException as exc:
        events.push({"ev": "fault", "reason": "start", "detail": f"{type(exc).__name__}: {exc}"})
        ch.si[K.I_MODE] = K.M_FAULT
        print(f"aicd engine: start failed: {exc}", file=sys.stderr, flush=True)
        return 2
    try:
        engine.start()
    except BaseException as exc:
        engine.zero_and_close()
        events.push({"ev": "fault", "reason": "start", "detail": f"{type(exc).__name__}: {exc}"})
        ch.si[K.I_MODE] = K.M_FAULT
        print(f"aicd engine: start failed: {exc}", file=sys.stderr, flush=True)
        return 2
    return engine.run_realtime()


class ProcessEngineLink(_SharedState):
    """The engine in its own real-time process (see module docstring)."""

    def __init__(self, config: LoadedConfig, *, realtime: bool = True) -> None:
        self.loaded = config
        self.config = config.config
        self.realtime = realtime
        self.sizes = sizes_from_config(self.config.engine)
        self._sc: SharedChannels | None = None
        self._proc: Any = None
        self._pending_events: list[dict[str, Any]] = []
        self._stopped = False

    @property
    def channels(self) -> Channels:
        assert self._sc is not None and self._sc.channels is not None, "start() first"
        return self._sc.channels

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else int(self._proc.pid)

    def start(self, timeout_s: float = 10.0) -> None:
        self._sc = SharedChannels.create(self.sizes)
        raw = json.dumps(_jsonable(self.loaded.raw))
        cmd = [
            sys.executable,
            "-m",
            "aicd.engine.link",
            self._sc.name,
            json.dumps(self.sizes),
            "1" if self.realtime else "0",
            str(os.getpid()),
        ]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, close_fds=True)
        assert self._proc.stdin is not None
        self._proc.stdin.write(raw.encode())
        self._proc.stdin.close()
        si = self.channels.si
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.heartbeat()
            if int(si[K.I_ENGINE_HB]) > 0 and int(si[K.I_MODE]) == K.M_IDLE:
                return
            if int(si[K.I_MODE]) == K.M_FAULT or not self._alive():
                break
            time.sleep(0.005)
        reason = "timed out"
        for ev in self.poll_events():
            if ev.get("ev") == "fault":
                reason = str(ev.get("detail"))
        self.stop(1.0)
        raise RuntimeError(f"engine failed to start: {reason}")

    def _alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def post(self, command: dict[str, Any]) -> None:
        blob = json.dumps(command, separators=(",", ":")).encode()
        if not self.channels.commands.push(blob):
            raise OverflowError("engine command ring is full")

    def poll_events(self, max_events: int = 1000) -> list[dict[str, Any]]:
        out = self._pending_events[:max_events]
        del self._pending_events[:max_events]
        if len(out) < max_events and self._sc is not None:  # after stop(): what it drained
            for blob in self.channels.events.pop_all(max_events - len(out)):
                out.append(json.loads(blob))
        return out

    def current_map(self) -> dict[str, Any] | None:
        doc = self.channels.map.read()
        return doc if isinstance(doc, dict) else None

    def status(self) -> dict[str, Any]:
        st = self._status()
        st["event_drops"] = self.channels.events.drops
        st["engine_pid"] = self.pid
        st["engine_alive"] = self._alive()
        return st

    def stop(self, timeout_s: float = 5.0) -> None:
        if self._stopped:
            return
        self._stopped = True
        proc = self._proc
        if proc is not None and proc.poll() is None:
            try:
                self.post({"cmd": "shutdown", "id": "link.stop"})
            except OverflowError:
                proc.terminate()
            for action in (None, proc.terminate, proc.kill):
                if action is not None:
                    action()
                try:
                    proc.wait(timeout_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if self._sc is not None:
            with contextlib.suppress(Exception):
                self._pending_events.extend(json.loads(b) for b in self.channels.events.pop_all())
            self._sc.close()
            self._sc = None

    @property
    def exitcode(self) -> int | None:
        return None if self._proc is None else self._proc.poll()

    def exit_status(self) -> int | None:
        return self.exitcode


def _jsonable(raw: Any) -> Any:
    return json.loads(json.dumps(raw, default=str))


if __name__ == "__main__":
    raise SystemExit(engine_main())
