"""The supervisor: everything of aicd that is not real time.

It owns one :class:`aicd.engine.api.EngineLink` and never touches the driver. Life cycle
(:meth:`Supervisor.run`)::

    lock <state_dir>/aicd.lock (one daemon per state dir)
    load the map from disk (set aside a bad file; see aicd.daemon.mapstore)
    EngineLink.start()          -> driver ACTIVE and a first good cycle, or exit 1
    post map.set (map on disk) | map.train (cold start) | nothing (refuse, by config)
    serve the socket            -> sd_notify READY=1
    pump every poll_interval_ms: heartbeat, events, samples, watchdog, map saves
    SIGTERM/SIGINT              -> STOPPING=1, refuse new work, EngineLink.stop()
                                   (zero output), save the map, close, exit 0

The pump (one asyncio task) is the only code that talks to the link after start-up:

* tells the heartbeat helper the loop is alive (:mod:`aicd.daemon.heartbeat`: a forked
  helper calls ``heartbeat()`` every ``heartbeat_interval_ms`` at SCHED_FIFO while the
  loop iterates; the engine zeroes and faults if beats stop, e.g. when this process is
  killed);
* ``poll_events()``: ``pulse``/``done``/``fault``/``error``/``map``/``state`` events
  complete pending commands, go to subscribers and to the recording;
* ``read_samples()``: drained always (so the engine's ring never fills), handed to the
  recorder only while recording;
* ``engine_heartbeat()``: sd_notify ``WATCHDOG=1`` only if it advanced since the last
  ping (:class:`aicd.daemon.notify.WatchdogGate`); not advancing for ``engine_stall_s``
  means the engine is dead: the supervisor fails pending requests and exits 1, so
  systemd restarts the unit (``ExecStopPost`` zeroes the actuator first);
* the map: a ``map`` event marks it dirty; it is saved at most every
  ``map_save_interval_s`` (write in a worker thread), and on shutdown.

Motion (``move``, ``run``, ``map.train``) is one at a time: a second motion request while
one runs gets ``busy`` (-32001); ``stop`` is always accepted. Every parameter is checked
before anything is posted, so a refused request changes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import json
import os
import signal
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import structlog

from aicd.config import LoadedConfig, load_config
from aicd.configfile import ConfigError
from aicd.control.registry import law_names
from aicd.daemon import rpc
from aicd.daemon.config import DaemonConfig
from aicd.daemon.devicelock import DeviceLock, device_keys
from aicd.daemon.heartbeat import Heartbeat
from aicd.daemon.mapstore import (
    LoadResult,
    MapFileError,
    MapStore,
    belongs_to,
    check_map,
    make_document,
    parse_document,
)
from aicd.daemon.motion import MotionQueue, Ticket
from aicd.daemon.notify import Notifier, WatchdogGate, watchdog_interval_s
from aicd.daemon.positionstore import PositionFileError, load_offset, save_offset
from aicd.daemon.recorder import NAME_PATTERN, Recorder, RecordError
from aicd.daemon.samplestream import SampleStream
from aicd.daemon.server import AccessPolicy, Client, RpcServer, socket_in_use
from aicd.engine.api import CLEAN_EXITS, Command, EngineLink, Event

log = structlog.get_logger("aicd.supervisor")

METHODS: tuple[str, ...] = law_names()
EVENT_KINDS: tuple[str, ...] = (
    "pulse", "done", "fault", "error", "map", "state", "ack", "status",
)  # fmt: skip
LinkFactory = Callable[[LoadedConfig], EngineLink]
#: engine commands answered by an ``ack`` event (a request waits for it: _acked)
ACKED_COMMANDS = ("map.set", "method.set", "reset", "enable", "disable", "position.set")

#: daemon keys a SIGHUP can change while running; the others need a restart
RELOADABLE_DAEMON_KEYS = frozenset(
    {
        "allowed_uids",
        "allowed_groups",
        "observer_uids",
        "observer_groups",
        "client_idle_timeout_s",
        "map_backup_interval_s",
        "map_save_interval_s",
        "map_backups",
        "on_bad_map",
        "train_on_cold_start",
        "record_queue_chunks",
        "max_clients",
        "client_queue_max",
        "max_inflight_per_client",
        "max_references",
        "reference_limit_counts",
        "max_tolerance_counts",
        "poll_interval_ms",
        "engine_start_timeout_s",
        "engine_stall_s",
        "jog_max_pulse_us",
        "log_format",
        "log_level",
    }
)
_CONFIRM_TIMEOUT_S = 2.0
_STOP_GRACE_S = 1.0
_STATUS_CACHE_S = 0.02
#: a dead or hung engine gets this long to exit before it is killed (then safe stop)
_DEAD_ENGINE_STOP_S = 0.2


@dataclass
class Op:
    """A command posted to the engine whose outcome a request may be waiting for."""

    cmd_id: int
    kind: str
    future: asyncio.Future[dict[str, Any]]
    expected: int = 1
    references: list[int] = field(default_factory=list)
    results: list[dict[str, Any]] = field(default_factory=list)
    started_s: float = field(default_factory=time.monotonic)
    client: int | None = None
    progress: int = 0  # pulses seen (a training's progress)


class Supervisor:
    def __init__(
        self,
        loaded: LoadedConfig,
        link_factory: LinkFactory,
        *,
        config_path: str | None = None,
        socket_path: str | None = None,
        state_dir: str | None = None,
        notifier: Notifier | None = None,
        on_log_config: Callable[[DaemonConfig], None] | None = None,
    ) -> None:
        self.loaded = loaded
        self.config_path = config_path
        self.overrides = {
            k: v for k, v in (("socket_path", socket_path), ("state_dir", state_dir)) if v
        }
        self.dcfg = loaded.config.daemon.model_copy(update=self.overrides)
        self.link_factory = link_factory
        self.link: EngineLink | None = None
        self.notifier = notifier if notifier is not None else Notifier()
        self.on_log_config = on_log_config
        self.state = "starting"
        self.exit_code = 0
        self.started_wall_s = time.time()
        self.engine_state: str | None = None
        #: the actuator is enabled (aicctl disable/enable; the engine's state is the truth)
        self.enabled = True
        self.position_offset = 0
        self.position_error: str | None = None
        #: why the engine was lost (died or hung), None while it is fine
        self.engine_lost: str | None = None
        self.safe_stop_report: str | None = None
        self.fault: dict[str, Any] | None = None
        self.last_done: dict[str, Any] | None = None
        self.last_pulse: dict[str, Any] | None = None
        self.pulses = 0
        self.ops: dict[int, Op] = {}
        self.sample_stream = SampleStream(loaded.config.engine.sample_rate_hz)
        self.queue = MotionQueue(
            self._start_ticket, self._check_ticket, self._send_to, self._post_stop
        )
        self._next_id = 1
        self._shutdown = asyncio.Event()
        self._shutdown_reason = ""
        self._lock_fd: int | None = None
        self.device_lock: DeviceLock | None = None
        self.store = MapStore(
            self.dcfg.state_dir,
            belongs_to(loaded),
            backups=self.dcfg.map_backups,
            backup_interval_s=self.dcfg.map_backup_interval_s,
        )
        self.map_info: dict[str, Any] = {"source": "none", "problems": [], "set_aside": []}
        self.map_refused: str | None = None
        self._loaded = LoadResult(status="missing")
        self.map_dirty = False
        self.engine_map: dict[str, Any] | None = None
        self._saving = False
        self._last_save_s = -float("inf")
        self.recorder = Recorder(self._record_dir(), self.dcfg.record_queue_chunks)
        self.server = RpcServer(
            self.dispatch,
            AccessPolicy.from_config(self.dcfg),
            max_line_bytes=self.dcfg.max_line_bytes,
            queue_max=self.dcfg.client_queue_max,
            max_clients=self.dcfg.max_clients,
            max_inflight=self.dcfg.max_inflight_per_client,
            idle_timeout_s=self.dcfg.client_idle_timeout_s,
        )
        wd = watchdog_interval_s()
        self.watchdog = WatchdogGate(wd) if wd is not None else None
        self._hb_last_value: int | None = None
        self._hb_last_change_s = time.monotonic()
        self.beat: Heartbeat | None = None
        self.affinity: list[int] | None = None
        self._eng_cache: tuple[float, dict[str, Any]] | None = None
        self._last_beat_check_s = 0.0
        self._last_status_text = ""
        self.reload_info: dict[str, Any] = {"count": 0, "ok": None, "message": None}
        self.pump_errors = 0
        self._tasks: set[asyncio.Future[None]] = set()
        self.handlers: dict[str, Callable[[Client, rpc.Params], Any]] = {
            "status": self._m_status,
            "move": self._m_move,
            "run": self._m_run,
            "stop": self._m_stop,
            "map.get": self._m_map_get,
            "map.export": self._m_map_export,
            "map.import": self._m_map_import,
            "map.reset": self._m_map_reset,
            "map.train": self._m_map_train,
            "method.set": self._m_method_set,
            "record.start": self._m_record_start,
            "record.stop": self._m_record_stop,
            "reset": self._m_reset,
            "jog": self._m_jog,
            "enable": self._m_enable,
            "disable": self._m_disable,
            "position.set": self._m_position_set,
            "subscribe": self._m_subscribe,
            "unsubscribe": self._m_unsubscribe,
        }

    # --- helpers ---------------------------------------------------------------------

    def _record_dir(self) -> Path:
        return Path(self.dcfg.record_dir or Path(self.dcfg.state_dir) / "recordings")

    def _link(self) -> EngineLink:
        if self.link is None:
            raise rpc.RpcError(rpc.NOT_READY, "the engine is not running")
        return self.link

    def _new_id(self) -> int:
        cid = self._next_id
        self._next_id += 1
        return cid

    @property
    def motion(self) -> Op | None:
        """The motion the engine is running now (see aicd.daemon.motion)."""
        t = self.queue.current
        return None if t is None else t.op

    def _post(
        self,
        command: Command,
        kind: str,
        expected: int = 1,
        *,
        cid: int | None = None,
        future: asyncio.Future[dict[str, Any]] | None = None,
        **extra: Any,
    ) -> Op:
        link = self._link()
        cid = self._new_id() if cid is None else cid
        loop = asyncio.get_running_loop()
        fut = future if future is not None else loop.create_future()
        op = Op(cid, kind, fut, expected=expected, **extra)
        try:
            link.post({**command, "id": cid})
        except OverflowError:
            raise rpc.RpcError(rpc.BUSY, "the engine's command queue is full; retry") from None
        self.ops[cid] = op
        op.future.add_done_callback(lambda f: self._op_finished(cid, f))
        log.info("posted", cmd=command.get("cmd"), id=cid)
        return op

    def _op_finished(self, cid: int, fut: asyncio.Future[dict[str, Any]]) -> None:
        self.ops.pop(cid, None)
        if not fut.cancelled() and fut.exception() is not None:
            log.info("command ended with an error", id=cid, error=str(fut.exception()))

    def _check_can_command(self) -> None:
        if self.state != "ready":
            raise rpc.RpcError(rpc.NOT_READY, f"the daemon is {self.state}, not ready")
        if self.fault is not None:
            raise rpc.RpcError(
                rpc.ENGINE_FAULT,
                f"engine fault: {self.fault.get('reason')}: {self.fault.get('detail', '')} "
                "(the output is zero; fix the cause, then send reset)",
                {"fault": self.fault},
            )

    def _check_idle(self) -> None:
        if self.queue.busy:
            raise rpc.RpcError(rpc.BUSY, self.queue.busy_text())

    def _check_enabled(self) -> None:
        if not self.enabled:
            raise rpc.RpcError(
                rpc.DISABLED, "the actuator is disabled (aicctl enable to enable it)"
            )

    def _check_ticket(self, t: Ticket) -> None:
        if t.client is None and self.state == "starting":  # the daemon's own cold start
            return
        self._check_can_move_now(t.kind)

    def _check_can_move_now(self, kind: str = "move") -> None:
        """What a motion needs when it is requested, and again at its queue turn."""
        self._check_can_command()
        self._check_enabled()
        if self.map_refused is not None and kind != "train":
            raise rpc.RpcError(
                rpc.NO_MAP,
                f"no usable map: {self.map_refused} (map.import or map.train first)",
            )

    def _send_to(self, client_id: int, message: dict[str, Any]) -> bool:
        client = self.server.clients.get(client_id)
        return client.send(message) if client is not None else False

    def _post_stop(self) -> None:
        with contextlib.suppress(Exception):
            self._link().post({"cmd": "stop", "id": self._new_id()})

    def _start_ticket(self, t: Ticket) -> Op:
        op = self._post(
            t.command, t.kind, expected=t.expected, cid=t.cmd_id, future=t.future,
            references=t.references, client=t.client,
        )  # fmt: skip
        return op

    def _ticket(
        self,
        kind: str,
        command: Command,
        client: Client | None,
        *,
        expected: int = 1,
        references: list[int] | None = None,
        notify: bool = True,
    ) -> Ticket:
        return Ticket(
            self._new_id(),
            kind,
            command,
            expected,
            list(references or []),
            None if client is None else client.id,
            asyncio.get_running_loop().create_future(),
            notify=notify and client is not None,
        )

    def _reference_range(self) -> tuple[int, int]:
        eng = self.loaded.config.engine
        lim = self.dcfg.reference_limit_counts
        return max(-lim, eng.soft_limit_min_counts), min(lim, eng.soft_limit_max_counts)

    def _set_status(self, text: str) -> None:
        if text != self._last_status_text:
            self._last_status_text = text
            self.notifier.status(text)

    # --- life cycle ------------------------------------------------------------------

    async def run(self, install_signals: bool = True) -> int:
        """Run until SIGTERM/SIGINT or a fatal engine failure; return the exit code."""
        loop = asyncio.get_running_loop()
        if install_signals:
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.add_signal_handler(sig, self.request_shutdown, signal.Signals(sig).name)
            loop.add_signal_handler(signal.SIGHUP, self._reload_soon)
        pump: asyncio.Task[None] | None = None
        try:
            self._lock_state_dir()
            self._claim_socket_and_device()
            self._load_map()
            self._set_status("starting engine")
            self.link = self.link_factory(self.loaded)
            await asyncio.to_thread(self.link.start, self.dcfg.engine_start_timeout_s)
            self.affinity = self._avoid_engine_cpu()
            self._bg(self._preload_driver())
            self.beat = Heartbeat(
                self.link,
                self.dcfg.heartbeat_interval_ms / 1000,
                self.dcfg.loop_stall_s,
                self.dcfg.heartbeat_priority,
            )
            self.beat.start()
            log.info("engine started", status=rpc.to_jsonable(self._engine_status()))
            pump = asyncio.create_task(self._pump())
            pump.add_done_callback(self._pump_ended)
            if self._shutdown.is_set():  # SIGTERM while the engine was starting
                return self.exit_code
            await self.server.start(
                self.dcfg.socket_path, self.dcfg.socket_mode, self.dcfg.socket_group
            )
            # posted before "ready": no request runs before them (a move queues behind
            # the cold-start training)
            self._restore_position_offset()
            self._apply_initial_map()
            self.state = "ready"
            self.notifier.ready(self._status_line())
            self._last_status_text = self._status_line()
            log.info("ready", socket=self.dcfg.socket_path, state_dir=self.dcfg.state_dir)
            await self._shutdown.wait()
        except (OSError, RuntimeError, MapFileError) as exc:
            log.error("start-up failed", error=str(exc))
            self.exit_code = 1
        except Exception as exc:  # a bug or an unexpected driver error: still shut down
            log.exception("start-up failed", error=f"{type(exc).__name__}: {exc}")
            self.exit_code = 1
        finally:
            await self._shutdown_sequence(pump)
        return self.exit_code

    def _pump_ended(self, task: asyncio.Task[None]) -> None:
        if task.cancelled() or self._shutdown.is_set():
            return
        log.error("the pump ended unexpectedly", error=repr(task.exception()))
        self.request_shutdown("pump ended", code=1)

    def _bg(self, coro: Coroutine[Any, Any, None]) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _reload_soon(self) -> None:
        self._bg(self.reload())

    def request_shutdown(self, reason: str = "request", code: int = 0) -> None:
        if not self._shutdown.is_set():
            log.info("shutdown requested", reason=reason)
            self._shutdown_reason = reason
            self.exit_code = self.exit_code or code
            self._shutdown.set()

    async def _shutdown_sequence(self, pump: asyncio.Task[None] | None) -> None:
        self.state = "stopping"
        self.notifier.stopping(f"stopping ({self._shutdown_reason or 'start-up failed'})")
        engine_stopped = False
        if self.link is not None and self.engine_lost is not None:
            if pump is not None:
                pump.cancel()  # nothing left to pump; it must not read a closed link
            await self._stop_engine()  # the actuator first: before any socket work
            engine_stopped = True
        await self.server.close()
        final_map: dict[str, Any] | None = None
        if self.link is not None:
            motion = self.motion
            if motion is not None and pump is not None and not pump.done():
                # zero now and let the engine finish the job (it flushes the map); the
                # pump is still running and collects the events
                with contextlib.suppress(Exception):
                    self.link.post({"cmd": "stop", "id": self._new_id()})
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(asyncio.shield(motion.future), _STOP_GRACE_S)
                await asyncio.sleep(2 * self.dcfg.poll_interval_ms / 1000)
            with contextlib.suppress(Exception):
                final_map = self.link.current_map()
        if pump is not None:
            pump.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await pump
        if self.link is not None and not engine_stopped:
            await self._stop_engine()
        if self.beat is not None:
            self.beat.stop()
        for op in list(self.ops.values()):
            if not op.future.done():
                op.future.set_exception(rpc.RpcError(rpc.STOPPED, "the daemon is shutting down"))
        if final_map is not None and self.map_refused is None:
            self.engine_map = final_map
            self.map_dirty = True
        dirty = self.map_dirty and self.engine_map is not None
        if dirty and not await asyncio.to_thread(self._save_map_now):
            log.error("the final map save failed: exit status 1", error=self.store.last_error)
            self.exit_code = 1
        if self.recorder.active:
            with contextlib.suppress(Exception):
                await asyncio.to_thread(self.recorder.stop, self._map_json())
        if self.device_lock is not None:
            self.device_lock.release()
        self._unlock_state_dir()
        self.notifier.close()
        log.info("exit", code=self.exit_code)

    def _avoid_engine_cpu(self) -> list[int] | None:
        """Move this process (and what it forks later) off the engine's CPU, so socket
        clients and JSON work never run where the 10 kHz loop runs. None = unchanged."""
        cpu = self.loaded.config.engine.realtime.cpu
        if not self.dcfg.avoid_engine_cpu or cpu is None:
            return None
        try:
            mine = os.sched_getaffinity(0)
            rest = mine - {cpu}
            if not rest or rest == mine:
                return None
            os.sched_setaffinity(0, rest)
        except OSError as exc:
            log.warning("cannot move off the engine's CPU", cpu=cpu, error=str(exc))
            return None
        log.info("supervisor kept off the engine's CPU", engine_cpu=cpu, cpus=sorted(rest))
        return sorted(rest)

    def _lock_state_dir(self) -> None:
        d = Path(self.dcfg.state_dir)
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd = os.open(d / "aicd.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o640)
        except OSError as exc:
            raise OSError(
                f"state dir {d}: {exc.strerror or exc} (choose another with --state-dir PATH)"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OSError(f"state dir {d} is in use by another aicd (aicd.lock is held)") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def _claim_socket_and_device(self) -> None:
        """Before the engine (and so the driver) starts: refuse a socket another daemon
        serves, and take the per-device locks (aicd.daemon.devicelock), so that two
        daemons never drive one card or node, and a second one never disturbs the first."""
        path = self.dcfg.socket_path
        if socket_in_use(path):
            raise OSError(
                f"another aicd is already listening on {path} (choose another with --socket)"
            )
        keys = device_keys(self.loaded)
        self.device_lock = DeviceLock(keys, self.dcfg.device_lock_dir)
        self.device_lock.acquire()  # DeviceLockError names the device and the holder's pid
        if keys:
            log.info("device locked", devices=keys, lock_dir=str(self.device_lock.dir))

    def _unlock_state_dir(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    # --- the map -----------------------------------------------------------------------

    def _load_map(self) -> None:
        res: LoadResult = self.store.load()
        self.map_info = {
            "source": "none",
            "path": res.path,
            "problems": res.problems,
            "set_aside": res.set_aside,
        }
        for problem in res.problems:
            log.error("map file unusable", problem=problem)
        for aside in res.set_aside:
            log.warning("bad map file set aside", path=aside)
        self._loaded = res

    def _apply_initial_map(self) -> None:
        res = self._loaded
        if res.status == "loaded" and res.map is not None:
            op = self._post({"cmd": "map.set", "map": res.map}, "map.set")
            op.future.add_done_callback(self._initial_map_answer)
            self.engine_map = res.map
            self.map_info["source"] = "disk"
            log.info("map loaded", path=res.path)
            return
        bad = res.status == "bad"
        if bad and self.dcfg.on_bad_map == "refuse":
            self.map_refused = "the map file was bad and was set aside (on_bad_map: refuse)"
            self.map_info["source"] = "refused"
            log.error("refusing motion until a map is imported or trained")
            return
        if self.loaded.config.controller.method != "aic":
            return
        if self.dcfg.train_on_cold_start:
            self._queue_training(None, "cold start")
            log.info("cold start: training", reason="bad map" if bad else "no map on disk")
        else:
            log.warning("no map: aicctl map train to train (train_on_cold_start is off)")

    def _initial_map_answer(self, fut: asyncio.Future[dict[str, Any]]) -> None:
        exc = None if fut.cancelled() else fut.exception()
        if exc is not None:
            problem = f"the engine refused the map from {self._loaded.path}: {exc}"
            log.error("map refused by the engine", problem=problem)
            self.map_info["problems"].append(problem)
            self.map_info["source"] = "none"

    def _map_json(self) -> str:
        m = self.engine_map
        if self.link is not None:
            with contextlib.suppress(Exception):
                m = self.link.current_map() or m
        return json.dumps(rpc.to_jsonable(m))

    def _save_map_now(self) -> bool:
        """Save the engine's map; False (and store.last_error) if the save failed."""
        m = self.engine_map
        if m is None:
            return True
        try:
            self.store.save(m)
            if self.engine_map is m:  # a newer map that came during the write stays dirty
                self.map_dirty = False
            log.info("map saved", path=str(self.store.path), saves=self.store.saves)
        except (OSError, MapFileError) as exc:
            self.store.last_error = str(exc)
            log.error("map save failed", error=str(exc))
            return False
        return True

    async def _save_map_async(self) -> None:
        try:
            await asyncio.to_thread(self._save_map_now)
        finally:
            self._saving = False

    # --- the pump ----------------------------------------------------------------------

    async def _pump(self) -> None:
        link = self._link()
        while True:
            now = time.monotonic()
            try:
                if self.beat is not None:
                    self.beat.loop_alive(now)
                    if now - self._last_beat_check_s >= 1.0:
                        self._last_beat_check_s = now
                        if self.beat.restart_if_dead():
                            log.error("heartbeat helper died; restarted it")
                for ev in link.poll_events():
                    self._on_event(ev)
                samples = link.read_samples()
                self.sample_stream.push(samples, self.server.clients.values(), now)
                if self.recorder.active and len(samples):
                    self.recorder.add_samples(samples)
                self._check_engine_alive(link.engine_heartbeat(), now, link.exit_status())
            except Exception as exc:
                self.pump_errors += 1
                if self.pump_errors <= 10 or self.pump_errors % 1000 == 0:
                    log.exception("pump error", error=str(exc), count=self.pump_errors)
            if (
                self.map_dirty
                and not self._saving
                and now - self._last_save_s >= self.dcfg.map_save_interval_s
            ):
                self._saving = True
                self._last_save_s = now
                self._bg(self._save_map_async())
            self._status_notifications(now)
            self.queue.note_stale()
            await asyncio.sleep(self.dcfg.poll_interval_ms / 1000)

    def _check_engine_alive(self, counter: int, now: float, exit_status: int | None) -> None:
        if exit_status is not None and self.state == "ready":
            log.error("engine process ended", exit_status=exit_status)
            self._engine_lost(f"the engine process ended (exit status {exit_status})")
            return
        if counter != self._hb_last_value:
            self._hb_last_value = counter
            self._hb_last_change_s = now
        elif now - self._hb_last_change_s > self.dcfg.engine_stall_s and self.state == "ready":
            log.error(
                "engine heartbeat stopped", counter=counter, stalled_s=now - self._hb_last_change_s
            )
            self._engine_lost("the engine stopped running (heartbeat stopped)")
            return
        if (
            self.watchdog is not None
            and self.state == "ready"
            and self.watchdog.offer(counter, now)
        ):
            self.notifier.watchdog()

    def _engine_lost(self, why: str) -> None:
        """The engine died or hung: whatever it left on the output, the shutdown sequence
        zeroes through the driver's own safe stop (aicd.safestop) before exiting 1."""
        self.engine_lost = why
        self._fail_all(rpc.ENGINE_FAULT, why)
        self.queue.fail_waiting(rpc.RpcError(rpc.ENGINE_FAULT, why))
        self.request_shutdown(why, code=1)

    async def _preload_driver(self) -> None:
        """Import the driver's module now, so that a safe stop after the engine's death
        spends no time importing it (seconds for numba-compiled plants)."""
        from drivers.registry import DriverLoadError, load

        try:
            await asyncio.to_thread(load, self.loaded.config.driver.name)
        except DriverLoadError as exc:
            log.warning("driver not importable here; a safe stop would fail", error=str(exc))

    async def _stop_engine(self) -> None:
        """Stop the engine and make sure the output is zero, saying only what is known."""
        link = self.link
        assert link is not None
        timeout = _DEAD_ENGINE_STOP_S if self.engine_lost else 5.0
        try:
            await asyncio.to_thread(link.stop, timeout)
        except Exception as exc:
            log.error("engine stop failed", error=str(exc))
            self.exit_code = self.exit_code or 1
        rc = link.exit_status()
        if self.engine_lost is None and (rc is None or rc in CLEAN_EXITS):
            log.info("engine stopped; it zeroed the output itself", exit_status=rc)
            return
        from aicd.safestop import safe_stop_driver

        name = self.loaded.config.driver.name
        log.error(
            "the engine ended without zeroing: safe stop through the driver",
            driver=name, exit_status=rc, why=self.engine_lost,
        )  # fmt: skip
        try:
            report = await asyncio.to_thread(safe_stop_driver, name, self.loaded.driver_params)
        except Exception as exc:
            log.error("safe stop FAILED", driver=name, error=f"{type(exc).__name__}: {exc}")
            self.exit_code = 1
            return
        self.safe_stop_report = report.message
        if report.zeroed:
            log.warning(report.message, driver=name, readback=report.readback)
        else:
            log.error(report.message, driver=name, readback=report.readback)
            self.exit_code = 1

    def _status_line(self) -> str:
        if self.fault is not None:
            return f"fault: {self.fault.get('reason')}"
        if self.motion is not None:
            m = self.motion
            queued = f" ({len(self.queue.waiting)} queued)" if self.queue.waiting else ""
            if m.kind == "run":
                return f"running trajectory #{m.cmd_id}: {len(m.results)}/{m.expected}{queued}"
            if m.kind == "move":
                return f"moving to {m.references[0] if m.references else '?'}{queued}"
            if m.kind == "jog":
                return f"jogging #{m.cmd_id}{queued}"
            return f"training the map: pulse {m.progress}/{m.expected}{queued}"
        if not self.enabled:
            return f"{self.state}, disabled"
        return f"{self.state}, method {self._method()}, map {self.map_info.get('source')}"

    def _status_notifications(self, now: float) -> None:
        if self.state == "ready":
            self._set_status(self._status_line())
        for client in list(self.server.clients.values()):
            if (
                "status" in client.subscriptions
                and client.status_interval_s > 0
                and now - client.last_status_s >= client.status_interval_s
            ):
                client.last_status_s = now
                client.send(
                    rpc.notification_message("event", {"kind": "status", **self.status_brief()})
                )

    # --- engine events -----------------------------------------------------------------

    def _on_event(self, ev: Event) -> None:
        kind = str(ev.get("ev"))
        if self.recorder.active:
            self.recorder.add_event(ev)
        op = self.ops.get(ev["cmd_id"]) if isinstance(ev.get("cmd_id"), int) else None
        if kind == "pulse":
            self.pulses += 1
            self.last_pulse = ev
            if op is not None:
                op.progress += 1
                self.queue.note_all()
        elif kind == "done":
            self.last_done = ev
            if op is not None:
                op.results.append(ev)
                last = bool(ev.get("last", False)) or len(op.results) >= op.expected
                if (op.kind == "train" or last) and not op.future.done():
                    op.future.set_result(self._op_result(op))
                self.queue.note_all()
        elif kind == "ack":
            if ev.get("cmd") in ("enable", "disable"):
                self.enabled = bool(ev.get("enabled"))
            if ev.get("cmd") == "position.set" and isinstance(ev.get("offset_counts"), int):
                self._position_offset_changed(int(ev["offset_counts"]))
            if op is not None and op.kind in ACKED_COMMANDS:
                self._eng_cache = None
                if op.kind == "reset":
                    self.fault = None
                if not op.future.done():
                    extra = {k: v for k, v in ev.items() if k not in ("ev", "cmd", "cmd_id", "t")}
                    op.future.set_result({"cmd_id": op.cmd_id, "ack": ev.get("cmd"), **extra})
        elif kind == "fault":
            self.fault = dict(ev)
            log.error("engine fault", reason=ev.get("reason"), detail=ev.get("detail"))
            self._fail_all(
                rpc.ENGINE_FAULT, f"engine fault: {ev.get('reason')}: {ev.get('detail', '')}"
            )
        elif kind == "error":
            log.warning("engine refused a command", id=ev.get("cmd_id"), message=ev.get("message"))
            if op is not None and not op.future.done():
                op.future.set_exception(
                    rpc.RpcError(rpc.ENGINE_REFUSED, f"engine refused: {ev.get('message')}")
                )
        elif kind == "map":
            m = ev.get("map")
            if isinstance(m, dict):
                self.engine_map = m
                if self.map_refused is None:
                    self.map_dirty = True
            elif m is None:  # the engine's map was cleared (map.reset): nothing to save
                self.engine_map = None
                self.map_dirty = False
        elif kind == "state":
            self.engine_state = str(ev.get("state"))
        self.server.broadcast(kind if kind in EVENT_KINDS else "other", dict(ev))

    def _op_result(self, op: Op) -> dict[str, Any]:
        if op.kind == "train":
            r = op.results[-1]
            return {
                "cmd_id": op.cmd_id,
                "met": bool(r.get("met")),
                "reason": r.get("reason"),
                "pulses": r.get("pulses"),
                "training": r.get("training"),
            }
        if op.kind in ("move", "jog"):
            return {"cmd_id": op.cmd_id, **{k: v for k, v in op.results[-1].items() if k != "ev"}}
        met = [bool(r.get("met")) for r in op.results]
        return {
            "cmd_id": op.cmd_id,
            "met": all(met) and len(met) == op.expected,
            "count": op.expected,
            "done": len(op.results),
            "met_count": sum(met),
            "results": [{k: v for k, v in r.items() if k != "ev"} for r in op.results],
        }

    def _fail_all(self, code: int, message: str) -> None:
        for op in list(self.ops.values()):
            if not op.future.done():
                op.future.set_exception(rpc.RpcError(code, message, {"fault": self.fault}))

    def _position_offset_changed(self, offset_counts: int) -> None:
        self.position_offset = offset_counts
        try:
            save_offset(self.dcfg.state_dir, offset_counts)
            self.position_error = None
        except OSError as exc:
            self.position_error = f"saving the position offset failed: {exc}"
            log.error("position offset not saved", error=str(exc))

    def _restore_position_offset(self) -> None:
        try:
            off = load_offset(self.dcfg.state_dir)
        except PositionFileError as exc:
            self.position_error = f"position offset not restored: {exc}"
            log.error("position offset not restored", error=str(exc))
            return
        if off:
            self._post({"cmd": "position.set", "offset": off}, "position.set")
            log.info("position offset restored", offset_counts=off)

    def _training_ended(self, fut: asyncio.Future[dict[str, Any]]) -> None:
        if self.map_info.get("source") != "training":
            return
        ok = not fut.cancelled() and fut.exception() is None and bool(fut.result().get("met"))
        self.map_info["source"] = "trained" if ok else "none"
        if ok:
            self.map_refused = None
            self.map_dirty = True
            return
        why = "cancelled" if fut.cancelled() else str(fut.exception() or fut.result().get("reason"))
        self.map_info["problems"].append(f"training failed: {why}")
        log.error("training failed", reason=why)

    # --- dispatch ------------------------------------------------------------------------

    async def dispatch(self, client: Client, req: rpc.Request) -> Any:
        handler = self.handlers.get(req.method)
        if handler is None:
            raise rpc.RpcError(
                rpc.METHOD_NOT_FOUND,
                f"method not found: {req.method!r} (known: {', '.join(sorted(self.handlers))})",
            )
        return await handler(client, req.params)

    def _engine_status(self, max_age_s: float = _STATUS_CACHE_S) -> dict[str, Any]:
        """The engine's status block, at most ``max_age_s`` old (it costs ~1 ms to build,
        and 32 clients asking in a loop must not turn that into the pump's main work)."""
        if self.link is None:
            return {}
        now = time.monotonic()
        if self._eng_cache is not None and now - self._eng_cache[0] <= max_age_s:
            return self._eng_cache[1]
        try:
            st = dict(self.link.status())
        except Exception as exc:
            st = {"error": f"{type(exc).__name__}: {exc}"}
        self._eng_cache = (now, st)
        return st

    def _method(self) -> str:
        eng = self._engine_status(max_age_s=1.0)
        return str(eng.get("method") or self.loaded.config.controller.method)

    def status_brief(self) -> dict[str, Any]:
        eng = self._engine_status()
        return {
            "state": self.state,
            "engine_state": self.engine_state or eng.get("state"),
            "method": self._method(),
            "position_counts": eng.get("position_counts", eng.get("position")),
            "fault": self.fault,
            "motion": None if self.queue.current is None else self._motion_brief(),
            "queue": self.queue.status(),
            "enabled": self.enabled,
            "position_offset_counts": self.position_offset,
            "pulses": self.pulses,
        }

    def _motion_brief(self) -> dict[str, Any]:
        t = self.queue.current
        assert t is not None and t.op is not None
        m = t.op
        done = m.progress if m.kind == "train" else len(m.results)
        return {
            "kind": m.kind,
            "cmd_id": m.cmd_id,
            "done": done,
            "count": m.expected,
            "what": "training pulse" if m.kind == "train" else "reference",
            "reference": self.queue.progress(t)["reference"],
        }

    def warnings(self, eng: dict[str, Any]) -> list[str]:
        """Every trouble the status knows of, one line each, for people (aicctl status)."""
        out: list[str] = []
        if self.engine_lost:
            out.append(f"engine lost: {self.engine_lost}")
        if not self.enabled:
            out.append("the actuator is disabled (aicctl enable)")
        src = self.map_info.get("source")
        if self.map_refused:
            out.append(f"motion refused: {self.map_refused}")
        elif src == "none" and self._method() == "aic":
            out.append("no map: aicctl map train to train")
        path = self.map_info.get("path")
        if src == "disk" and path and not str(path).endswith("/map.json"):
            out.append(f"the map was loaded from a backup: {path}")
        out.extend(str(x) for x in self.map_info.get("problems", [])[-3:])
        if self.store.last_error:
            out.append(f"map save failing: {self.store.last_error}")
        rec_err = self.recorder.status().get("error")
        if rec_err:
            out.append(f"recording error: {rec_err}")
        if self.position_error:
            out.append(self.position_error)
        if eng.get("rt_degraded") and not eng.get("virtual"):
            why = "; ".join(str(w) for w in (eng.get("rt") or {}).get("warnings", []))
            out.append(f"real time degraded ({eng.get('sched')}){': ' + why if why else ''}")
        restart = self.reload_info.get("restart_needed")
        if restart:
            out.append(f"restart needed for: {', '.join(restart)}")
        return out

    async def _m_status(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        p.finish()
        age = None if self.store.last_save_s is None else time.monotonic() - self.store.last_save_s
        return {
            **self.status_brief(),
            "pid": os.getpid(),
            "uptime_s": time.time() - self.started_wall_s,
            "engine": self._engine_status(),
            "last_done": self.last_done,
            "last_pulse": self.last_pulse,
            "map": {
                **self.map_info,
                "refused": self.map_refused,
                "dirty": self.map_dirty,
                "last_save_age_s": age,
                **self.store.status(),
            },
            "recording": self.recorder.status(),
            "server": self.server.status(),
            "watchdog": None
            if self.watchdog is None
            else {
                "interval_s": self.watchdog.interval_s,
                "pings": self.watchdog.pings,
                "withheld": self.watchdog.withheld,
            },
            "config": {"source": self.loaded.source, "reload": self.reload_info},
            "heartbeat": None if self.beat is None else self.beat.status(),
            "cpus": self.affinity,
            "pump_errors": self.pump_errors,
            "samples_stream": self.sample_stream.status(),
            "warnings": self.warnings(self._engine_status()),
        }

    async def _m_move(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        lo, hi = self._reference_range()
        ref = p.get_int("reference", minval=lo, maxval=hi, unit="counts")
        return await self._start_motion(client, p, "move", [ref])

    async def _m_run(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        lo, hi = self._reference_range()
        refs = p.get_int_list(
            "references", minval=lo, maxval=hi, min_len=1,
            max_len=self.dcfg.max_references, unit="counts",
        )  # fmt: skip
        return await self._start_motion(client, p, "run", refs)

    async def _start_motion(
        self, client: Client, p: rpc.Params, kind: str, refs: list[int]
    ) -> dict[str, Any]:
        """The shared tail of move, run and jog: tolerance, method, queue; check; queue."""
        tol = p.get_int(
            "tolerance", 0, minval=0, maxval=self.dcfg.max_tolerance_counts, unit="counts"
        )
        method = p.get_str("method", None, choices=METHODS, nullable=True)
        queue, detach = self._queue_params(p)
        p.finish()
        self._check_can_move_now()
        if (method or self._method()) == "aic" and self._link().current_map() is None:
            why = self.map_info.get("problems") or [f"map source: {self.map_info.get('source')}"]
            if self.map_info.get("source") != "training":
                raise rpc.RpcError(
                    rpc.NO_MAP,
                    f"{kind}: the AIC method has no map ({why[-1]}); "
                    "aicctl map train (or map.import) first",
                )
        command: Command = {"cmd": kind, "tolerance": tol, "method": method}
        if kind == "move":
            command["reference"] = refs[0]
        elif kind == "jog":
            command["counts"] = refs[0]
            command["max_pulse_us"] = self.dcfg.jog_max_pulse_us
        else:
            command["references"] = refs
        t = self._ticket(kind, command, client, expected=len(refs), references=refs)
        if kind == "jog":
            t.references = []  # relative: the absolute reference is the engine's
        return await self._await_ticket(t, queue, detach)

    def _queue_params(self, p: rpc.Params) -> tuple[bool, bool]:
        """``queue`` (default true), ``detach`` (default false; ``wait: false`` is the
        older spelling of ``detach: true``)."""
        queue = p.get_bool("queue", True)
        detach = p.get_bool("detach", False)
        if not p.get_bool("wait", True):
            detach = True
        return queue, detach

    async def _await_ticket(self, t: Ticket, queue: bool, detach: bool) -> dict[str, Any]:
        if detach:
            t.notify = False
        waits = self.queue.submit(t, queue)
        if detach:
            return {"cmd_id": t.cmd_id, "accepted": True, "queued": waits}
        try:
            return await asyncio.shield(t.future)
        except asyncio.CancelledError:
            # the client went away (or the daemon is closing its connections): a motion
            # nobody waits for any more is stopped, unless it was detached
            if not t.future.done():
                log.warning("client gone: stopping its motion", cmd_id=t.cmd_id, kind=t.kind)
                self.queue.abandon(t, self._stopped_result(t, "client gone"))
            raise

    async def _m_jog(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        lim = self.dcfg.reference_limit_counts
        counts = p.get_int("counts", minval=-lim, maxval=lim, unit="counts")
        if counts == 0:
            raise rpc.RpcError(
                rpc.INVALID_PARAMS,
                "jog: invalid 'counts': expected a nonzero integer of counts, got 0",
                {"param": "counts"},
            )
        return await self._start_motion(client, p, "jog", [counts])

    async def _m_stop(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        target: int | None = p.get_int("cmd_id", None, minval=1)
        p.finish()
        self._link()
        log.warning("stop requested", client=client.id, uid=client.uid, cmd_id=target)
        if target is not None:
            t = self.queue.find(target)
            if t is None:
                return {"cmd_id": None, "stopped": None, "dequeued": []}
            if self.queue.remove(t, self._stopped_result(t, "stopped")):
                return {"cmd_id": None, "stopped": None, "dequeued": [target]}
        dequeued: list[int] = (
            []
            if target is not None
            else self.queue.clear(lambda t: self._stopped_result(t, "stopped"))
        )
        cid = self._new_id()
        try:
            self._link().post({"cmd": "stop", "id": cid})
        except OverflowError:
            raise rpc.RpcError(rpc.BUSY, "the engine's command queue is full; retry") from None
        op = self.motion
        if op is not None:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(op.future), _STOP_GRACE_S)
            if not op.future.done():
                op.future.set_result({**self._op_result_stopped(op)})
        return {
            "cmd_id": cid,
            "stopped": op.cmd_id if op is not None else None,
            "dequeued": dequeued,
        }

    def _stopped_result(self, t: Ticket, reason: str) -> dict[str, Any]:
        if t.op is not None:
            res = self._op_result_stopped(t.op)
            res["reason"] = reason
            return res
        return {
            "cmd_id": t.cmd_id, "met": False, "reason": reason, "count": t.expected, "done": 0,
        }  # fmt: skip

    def _op_result_stopped(self, op: Op) -> dict[str, Any]:
        if op.kind in ("move", "jog"):
            return {
                "cmd_id": op.cmd_id,
                "met": False,
                "reference": op.references[0] if op.references else None,
                "reason": "stopped",
            }
        if op.kind == "run":
            res = self._op_result(op)
            res["met"], res["reason"] = False, "stopped"
            return res
        return {"cmd_id": op.cmd_id, "reason": "stopped"}

    async def _m_reset(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        """Clear an engine fault (the engine re-activates the driver, output still zero)."""
        p.finish()
        if self.state != "ready":
            raise rpc.RpcError(rpc.NOT_READY, f"the daemon is {self.state}, not ready")
        had_fault = self.fault is not None
        op = self._post({"cmd": "reset"}, "reset")
        confirmed = await self._acked(op)
        was_fault = op.future.result().get("was_fault", had_fault) if confirmed else had_fault
        if confirmed:
            self.fault = None
        if was_fault:
            log.warning("fault reset", client=client.id, uid=client.uid, confirmed=confirmed)
        return {
            "cmd_id": op.cmd_id,
            "confirmed": confirmed,
            "fault": self.fault,
            "was_fault": bool(was_fault),
        }

    async def _m_enable(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        p.finish()
        self._check_can_command()
        op = self._post({"cmd": "enable"}, "enable")
        confirmed = await self._acked(op)
        log.warning("actuator enabled", client=client.id, uid=client.uid, confirmed=confirmed)
        return {"cmd_id": op.cmd_id, "enabled": self.enabled, "confirmed": confirmed}

    async def _m_disable(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        """Output zero, driver INACTIVE, every motion (running or queued) ends; allowed in
        any state but start-up, fault included (a disable is never refused for safety)."""
        p.finish()
        if self.state not in ("ready", "stopping"):
            raise rpc.RpcError(rpc.NOT_READY, f"the daemon is {self.state}, not ready")
        dequeued = self.queue.clear(lambda t: self._stopped_result(t, "disabled"))
        op = self._post({"cmd": "disable"}, "disable")
        confirmed = await self._acked(op)
        log.warning("actuator disabled", client=client.id, uid=client.uid, confirmed=confirmed)
        return {
            "cmd_id": op.cmd_id, "enabled": self.enabled, "confirmed": confirmed,
            "dequeued": dequeued,
        }  # fmt: skip

    async def _m_position_set(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        lim = self.dcfg.reference_limit_counts
        pos = p.get_int("position", 0, minval=-lim, maxval=lim, unit="counts")
        p.finish()
        self._check_can_command()
        self._check_idle()
        op = self._post({"cmd": "position.set", "position": pos}, "position.set")
        if not await self._acked(op):
            return {"cmd_id": op.cmd_id, "confirmed": False}
        r = op.future.result()
        log.warning("position set", client=client.id, uid=client.uid, **r)
        return {
            "cmd_id": op.cmd_id,
            "confirmed": True,
            "position_counts": r.get("position_counts"),
            "offset_counts": r.get("offset_counts"),
        }

    async def _m_method_set(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        method = p.get_str("method", choices=METHODS)
        p.finish()
        self._check_can_command()
        self._check_idle()
        op = self._post({"cmd": "method.set", "method": method}, "method.set")
        confirmed = await self._acked(op)
        return {"cmd_id": op.cmd_id, "method": method, "confirmed": confirmed}

    async def _acked(self, op: Op) -> bool:
        """Wait for the engine's ``ack`` (True) or ``error`` (raised as RpcError); False if
        neither came within a few seconds (posted, not confirmed)."""
        try:
            await asyncio.wait_for(asyncio.shield(op.future), _CONFIRM_TIMEOUT_S)
        except TimeoutError:
            op.future.cancel()
            return False
        return True

    async def _m_map_get(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        p.finish()
        m = self._link().current_map()
        return {"map": m, "source": self.map_info.get("source"), "refused": self.map_refused}

    async def _m_map_export(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        p.finish()
        m = self._link().current_map()
        if m is None:
            raise rpc.RpcError(rpc.NO_MAP, "no map to export (the method is not AIC)")
        try:
            return make_document(m, self.store.belongs, saves=self.store.saves)
        except MapFileError as exc:
            raise rpc.RpcError(rpc.INTERNAL_ERROR, f"the engine's map is invalid: {exc}") from None

    async def _m_map_import(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        doc = p.get_object("document", None)
        bare = p.get_object("map", None)
        force = p.get_bool("force", False)
        p.finish()
        if (doc is None) == (bare is None):
            raise rpc.RpcError(
                rpc.INVALID_PARAMS,
                "map.import: expected exactly one of 'document' (an exported aicd map file) "
                "or 'map' (a bare map object)",
            )
        try:
            if doc is not None:
                m = parse_document(doc, None if force else self.store.fingerprint)
            else:
                m = check_map(bare)
        except MapFileError as exc:
            raise rpc.RpcError(
                rpc.INVALID_PARAMS, f"map.import: {exc}", {"param": "document" if doc else "map"}
            ) from None
        self._check_can_command()
        self._check_idle()
        op = self._post({"cmd": "map.set", "map": m}, "map.set")
        if not await self._acked(op):
            return {"cmd_id": op.cmd_id, "confirmed": False, "saved": None}
        self.engine_map = self._link().current_map() or m
        self.map_refused = None
        self.map_info["source"] = "imported"
        await asyncio.to_thread(self._save_map_now)
        return {"cmd_id": op.cmd_id, "confirmed": True, "saved": str(self.store.path)}

    async def _m_map_train(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        queue, detach = self._queue_params(p)
        p.finish()
        self._check_can_move_now("train")
        return await self._await_ticket(self._queue_training(client, "train"), queue, detach)

    async def _m_map_reset(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        _queue, detach = self._queue_params(p)
        p.finish()
        self._check_can_move_now("train")
        self._check_idle()  # the map is replaced now: never behind a running motion
        self._post({"cmd": "map.set", "map": None}, "map.set")
        aside = await asyncio.to_thread(self.store.set_aside, "reset")
        self.map_dirty = False
        log.warning("map reset: the learned map is forgotten", kept_as=aside)
        return await self._await_ticket(self._queue_training(client, "reset"), False, detach)

    def _queue_training(self, client: Client | None, why: str) -> Ticket:
        """A training ticket (the caller submits it; the cold start does it here)."""
        n = len(self.loaded.config.controller.aic.training_pulses_us)
        t = self._ticket("train", {"cmd": "map.train"}, client, expected=n)
        t.future.add_done_callback(self._training_ended)
        self.map_info["source"] = "training"
        log.info("training", why=why, client=None if client is None else client.id)
        if client is None:
            self.queue.submit(t, queue=True)
        return t

    async def _m_record_start(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        name = p.get_str("name", None, pattern=NAME_PATTERN, max_len=64, nullable=True)
        samples = p.get_bool("samples", True)
        events = p.get_bool("events", True)
        p.finish()
        config_json = json.dumps(rpc.to_jsonable(self.loaded.raw))
        try:
            return self.recorder.start(name, config_json, self._map_json(), samples, events)
        except RecordError as exc:
            raise rpc.RpcError(rpc.IO_ERROR, f"record.start: {exc}") from None

    async def _m_record_stop(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        p.finish()
        if not self.recorder.active:
            raise rpc.RpcError(rpc.IO_ERROR, "record.stop: no recording is running")
        return await asyncio.to_thread(self.recorder.stop, self._map_json())

    async def _m_subscribe(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        from aicd.daemon.samplestream import DEFAULT_SAMPLES_HZ

        kinds = p.get_str_list("events", list(EVENT_KINDS), choices=(*EVENT_KINDS, "samples"))
        interval = p.get_float("status_interval_s", 1.0, minval=0.0, maxval=3600.0, unit="s")
        rate = self.sample_stream.rate_hz
        hz = p.get_float("samples_hz", DEFAULT_SAMPLES_HZ, minval=1.0, maxval=rate, unit="bins/s")
        p.finish()
        client.subscriptions = frozenset(kinds)
        client.status_interval_s = interval
        self.sample_stream.configure(client, hz if "samples" in kinds else None)
        extra = {"samples_hz": hz, "bin_s": self.sample_stream.bin_n(hz) / rate}
        return {"events": sorted(kinds), "status_interval_s": interval, **extra}

    async def _m_unsubscribe(self, client: Client, p: rpc.Params) -> dict[str, Any]:
        p.finish()
        client.subscriptions = frozenset()
        return {"events": []}

    # --- reload --------------------------------------------------------------------------

    async def reload(self) -> None:
        """SIGHUP: re-read the config file; apply what is safe, report what needs a restart."""
        self.notifier.reloading()
        self.reload_info["count"] += 1
        path = self.config_path or self.loaded.source
        try:
            new = await asyncio.to_thread(load_config, path)
        except ConfigError as exc:
            self.reload_info.update(ok=False, message=str(exc), at=time.time())
            log.error("reload failed; the running config stays", problems=exc.problems)
            self.notifier.ready(self._status_line())
            return
        restart: list[str] = []
        for section in ("driver", "engine", "controller"):
            if getattr(new.config, section) != getattr(self.loaded.config, section):
                restart.append(section)
        newd = new.config.daemon.model_copy(update=self.overrides)
        update: dict[str, Any] = {}
        for key in DaemonConfig.model_fields:
            if getattr(newd, key) != getattr(self.dcfg, key):
                if key in RELOADABLE_DAEMON_KEYS:
                    update[key] = getattr(newd, key)
                else:
                    restart.append(f"daemon.{key}")
        self.dcfg = self.dcfg.model_copy(update=update)
        self._apply_daemon_config()
        self.reload_info.update(
            ok=True,
            applied=sorted(update),
            restart_needed=restart,
            at=time.time(),
            message="reloaded" + (f"; needs a restart for {', '.join(restart)}" if restart else ""),
        )
        log.info("reloaded", applied=sorted(update), restart_needed=restart)
        self.notifier.ready(self._status_line())

    def _apply_daemon_config(self) -> None:
        d = self.dcfg
        self.store.backups = d.map_backups
        self.recorder.queue_chunks = d.record_queue_chunks
        self.server.policy = AccessPolicy.from_config(d)
        self.server.idle_timeout_s = d.client_idle_timeout_s
        self.store.backup_interval_s = d.map_backup_interval_s
        self.server.queue_max = d.client_queue_max
        self.server.max_clients = d.max_clients
        self.server.max_inflight = d.max_inflight_per_client
        if self.on_log_config is not None:
            self.on_log_config(d)
