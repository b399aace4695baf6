"""The supervisor: everything of aicd that is not real time.

It owns one :class:`aicd.engine.api.EngineLink` and never touches the driver. Life cycle
(:meth:`Supervisor.run`)::

    lock <state_dir>/aicd.lock (one daemon per state dir)       aicd.daemon.lifecycle
    refuse a served socket, take the device locks                aicd.daemon.lifecycle
    load the law states from disk (set aside a bad file)         aicd.daemon.lawstate(s)
    EngineLink.start()          -> driver ACTIVE and a first good cycle, or exit 1
    start the heartbeat helper and the pump                      aicd.daemon.pump
    serve the socket; restore the position offset; post the state from disk, or queue
    the cold-start training, or refuse motion (by config)        -> sd_notify READY=1
    SIGHUP                      -> re-read the config            aicd.daemon.reload
    SIGTERM/SIGINT              -> STOPPING=1, refuse new work, EngineLink.stop()
                                   (zero output), save the state, close, exit 0
    engine died or hung         -> fail everything, safe stop, exit 1 (systemd restarts)

The jobs, each in its module: commands in flight (aicd.daemon.ops), event routing
(aicd.daemon.events), the pump (aicd.daemon.pump), the RPC handlers, one dispatch
table by group (aicd.daemon.handlers), status (aicd.daemon.statusview).

Motion (``move``, ``run``, ``jog``, ``map.train``) goes through the motion queue
(aicd.daemon.motion): one in the engine at a time; ``stop`` is always accepted. Every
parameter is checked before anything is posted, so a refused request changes nothing.
"""

from __future__ import annotations

import asyncio
import signal
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import structlog

from aicd.config import LoadedConfig
from aicd.daemon import commands, rpc
from aicd.daemon.config import DaemonConfig
from aicd.daemon.devicelock import DeviceLock
from aicd.daemon.handlers import handler_table
from aicd.daemon.handlers.lawmap import queue_training, trainable_law_names
from aicd.daemon.heartbeat import Heartbeat
from aicd.daemon.lawstate import LawState, LawStateChannel
from aicd.daemon.lawstates import LawStates
from aicd.daemon.lifecycle import (
    StateDirLock,
    avoid_engine_cpu,
    claim_socket_and_device,
    preload_driver,
    shutdown_sequence,
)
from aicd.daemon.mapstore import MapFileError, MapStore, belongs_to
from aicd.daemon.motion import MotionQueue, Ticket
from aicd.daemon.notify import Notifier, WatchdogGate, watchdog_interval_s
from aicd.daemon.ops import Op, OpTable
from aicd.daemon.positionstore import PositionOffset
from aicd.daemon.pump import Pump
from aicd.daemon.recorder import Recorder
from aicd.daemon.reload import RELOADABLE_DAEMON_KEYS, reload
from aicd.daemon.samplestream import SampleStream
from aicd.daemon.server import AccessPolicy, Client, RpcServer
from aicd.daemon.statusview import StatusView
from aicd.engine.api import Command, EngineLink

__all__ = ["RELOADABLE_DAEMON_KEYS", "LinkFactory", "Op", "Supervisor"]

log = structlog.get_logger("aicd.supervisor")

LinkFactory = Callable[[LoadedConfig], EngineLink]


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
        self.position = PositionOffset(self.dcfg.state_dir)
        #: why the engine was lost (died or hung), None while it is fine
        self.engine_lost: str | None = None
        self.safe_stop_report: str | None = None
        self.fault: dict[str, Any] | None = None
        self.last_done: dict[str, Any] | None = None
        self.last_pulse: dict[str, Any] | None = None
        self.pulses = 0
        self.ops = OpTable(self.engine)
        self.sample_stream = SampleStream(loaded.config.engine.sample_rate_hz)
        self.queue = MotionQueue(
            self._start_ticket, self._check_ticket, self._send_to, self._post_stop
        )
        self._shutdown = asyncio.Event()
        self.shutdown_reason = ""
        self.state_dir_lock = StateDirLock(self.dcfg.state_dir)
        self.device_lock: DeviceLock | None = None
        self.store = MapStore(
            self.dcfg.state_dir,
            belongs_to(loaded),
            backups=self.dcfg.map_backups,
            backup_interval_s=self.dcfg.map_backup_interval_s,
        )
        #: AIC's map (map.json, the map.* requests); every other law's state: law_states
        self.law_state = LawState(self.store, LawStateChannel(self.store.key))
        self.law_states = LawStates(
            self.dcfg.state_dir, self.store.belongs,
            self.dcfg.map_backups, self.dcfg.map_backup_interval_s,
        )  # fmt: skip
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
        self.beat: Heartbeat | None = None
        self.affinity: list[int] | None = None
        self._last_status_text = ""
        self.reload_info: dict[str, Any] = {"count": 0, "ok": None, "message": None}
        self.view = StatusView(self)
        self.pump = Pump(self)
        self._tasks: set[asyncio.Future[None]] = set()
        self.handlers = handler_table()

    # --- helpers the jobs share ------------------------------------------------------

    def _record_dir(self) -> Path:
        return Path(self.dcfg.record_dir or Path(self.dcfg.state_dir) / "recordings")

    def engine(self) -> EngineLink:
        """The engine link; RpcError(NOT_READY) while there is none."""
        if self.link is None:
            raise rpc.RpcError(rpc.NOT_READY, "the engine is not running")
        return self.link

    @property
    def motion(self) -> Op | None:
        """The motion the engine is running now (see aicd.daemon.motion)."""
        t = self.queue.current
        return None if t is None else t.op

    def check_can_command(self) -> None:
        if self.state != "ready":
            raise rpc.RpcError(rpc.NOT_READY, f"the daemon is {self.state}, not ready")
        if self.fault is not None:
            raise rpc.RpcError(
                rpc.ENGINE_FAULT,
                f"engine fault: {self.fault.get('reason')}: {self.fault.get('detail', '')} "
                "(the output is zero; fix the cause, then send reset)",
                {"fault": self.fault},
            )

    def check_idle(self) -> None:
        if self.queue.busy:
            raise rpc.RpcError(rpc.BUSY, self.queue.busy_text())

    def check_enabled(self) -> None:
        if not self.enabled:
            raise rpc.RpcError(
                rpc.DISABLED, "the actuator is disabled (aicctl enable to enable it)"
            )

    def check_can_move_now(self, kind: str = "move", method: str | None = None) -> None:
        """What a motion of ``method`` (None: the engine's) needs when it is requested,
        and again at its queue turn. A refused AIC map (on_bad_map: refuse) refuses only
        the motions that run on that map: another law has its own state, or none."""
        self.check_can_command()
        self.check_enabled()
        refused = self.law_state.refused
        if refused is not None and kind != "train" and self.uses_aic_map(method):
            raise rpc.RpcError(
                rpc.NO_MAP, f"no usable map: {refused} (map.import or map.train first)"
            )

    def uses_aic_map(self, method: str | None) -> bool:
        """Whether ``method`` (None: the engine's) runs on AIC's map: AIC, and the fixed
        law when its b is derived from the map (controller.fixed.b null: lawbook)."""
        name = method or self.view.method()
        fixed_from_map = self.loaded.config.controller.fixed.b is None
        return name == "aic" or (name == "fixed" and fixed_from_map)

    def _check_ticket(self, t: Ticket) -> None:
        if t.client is None and self.state == "starting":  # the daemon's own cold start
            return
        self.check_can_move_now(t.kind, t.command.get("method"))

    def _send_to(self, client_id: int, message: dict[str, Any]) -> bool:
        client = self.server.clients.get(client_id)
        return client.send(message) if client is not None else False

    def _post_stop(self) -> None:
        try:
            self.engine().post(commands.stop(self.ops.new_id()))
        except Exception as exc:  # the queue's own clean-up: it must go on regardless
            log.warning("stop not posted", error=str(exc))

    def _start_ticket(self, t: Ticket) -> Op:
        return self.ops.post(
            t.command, t.kind, expected=t.expected, cid=t.cmd_id, future=t.future,
            references=t.references, client=t.client,
        )  # fmt: skip

    def ticket(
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
            self.ops.new_id(),
            kind,
            command,
            expected,
            list(references or []),
            None if client is None else client.id,
            asyncio.get_running_loop().create_future(),
            notify=notify and client is not None,
        )

    def reference_range(self) -> tuple[int, int]:
        eng = self.loaded.config.engine
        lim = self.dcfg.reference_limit_counts
        return max(-lim, eng.soft_limit_min_counts), min(lim, eng.soft_limit_max_counts)

    def set_status(self, text: str) -> None:
        if text != self._last_status_text:
            self._last_status_text = text
            self.notifier.status(text)

    def background(self, coro: Coroutine[Any, Any, None]) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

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
            self.state_dir_lock.acquire()
            self.device_lock = claim_socket_and_device(self.dcfg, self.loaded)
            self.law_state.load()
            self.law_states.load()
            self.set_status("starting engine")
            self.link = self.link_factory(self.loaded)
            await asyncio.to_thread(self.link.start, self.dcfg.engine_start_timeout_s)
            self.affinity = avoid_engine_cpu(self.loaded, self.dcfg)
            self.background(preload_driver(self.loaded.config.driver.name))
            self.beat = Heartbeat(
                self.link,
                self.dcfg.heartbeat_interval_ms / 1000,
                self.dcfg.loop_stall_s,
                self.dcfg.heartbeat_priority,
            )
            self.beat.start()
            log.info("engine started", status=rpc.to_jsonable(self.view.engine_status()))
            pump = asyncio.create_task(self.pump.run())
            pump.add_done_callback(self._pump_ended)
            if self._shutdown.is_set():  # SIGTERM while the engine was starting
                return self.exit_code
            await self.server.start(
                self.dcfg.socket_path, self.dcfg.socket_mode, self.dcfg.socket_group
            )
            # posted before "ready": no request runs before them (a move queues behind
            # the cold-start training)
            self._restore_position_offset()
            # before any motion (the engine is idle)
            self.law_states.restore(self.ops.post, self._cold_start_after_refusal)
            self.law_state.apply_initial(
                self.ops.post,
                self._cold_start_training,
                trainable=self.loaded.config.controller.method == "aic",
                on_bad_map=self.dcfg.on_bad_map,
                train_on_cold_start=self.dcfg.train_on_cold_start,
            )
            self._cold_start_other_law()
            self.state = "ready"
            self.notifier.ready(self.view.line())
            self._last_status_text = self.view.line()
            log.info("ready", socket=self.dcfg.socket_path, state_dir=self.dcfg.state_dir)
            await self._shutdown.wait()
        except (OSError, RuntimeError, MapFileError) as exc:
            log.error("start-up failed", error=str(exc))
            self.exit_code = 1
        except Exception as exc:  # a bug or an unexpected driver error: still shut down
            log.exception("start-up failed", error=f"{type(exc).__name__}: {exc}")
            self.exit_code = 1
        finally:
            await shutdown_sequence(self, pump)
        return self.exit_code

    def _restore_position_offset(self) -> None:
        off = self.position.saved()
        if off:
            self.ops.post(commands.position_offset(off), "position.set")
            log.info("position offset restored", offset_counts=off)

    def _cold_start_training(self) -> None:
        queue_training(self, None, "cold start")

    def _cold_start_other_law(self) -> None:
        """The configured method, if it is a trainable law other than AIC with no state on
        disk, trains as AIC does at a cold start (train_on_cold_start)."""
        method = self.loaded.config.controller.method
        if self.law_states.get(method) is None:  # else restored from disk
            self._train_cold(method, "cold start")

    def _cold_start_after_refusal(self, method: str) -> None:
        """The engine refused the configured method's state from disk: it runs cold, so
        it gets the cold-start training it would have had with no file."""
        if method == self.loaded.config.controller.method and not self._shutdown.is_set():
            self._train_cold(method, "cold start (state refused)")

    def _train_cold(self, method: str, why: str) -> None:
        if method == "aic" or method not in trainable_law_names():
            return
        if self.dcfg.train_on_cold_start:
            queue_training(self, None, why, method)
        else:
            log.warning("no state: aicctl law train to train", method=method)

    def _pump_ended(self, task: asyncio.Task[None]) -> None:
        if task.cancelled() or self._shutdown.is_set():
            return
        log.error("the pump ended unexpectedly", error=repr(task.exception()))
        self.request_shutdown("pump ended", code=1)

    def _reload_soon(self) -> None:
        self.background(self.reload())

    async def reload(self) -> None:
        """SIGHUP: re-read the config file (aicd.daemon.reload)."""
        await reload(self)

    def request_shutdown(self, reason: str = "request", code: int = 0) -> None:
        if not self._shutdown.is_set():
            log.info("shutdown requested", reason=reason)
            self.shutdown_reason = reason
            self.exit_code = self.exit_code or code
            self._shutdown.set()

    def engine_lost_because(self, why: str) -> None:
        """The engine died or hung: whatever it left on the output, the shutdown sequence
        zeroes through the driver's own safe stop (aicd.safestop) before exiting 1."""
        self.engine_lost = why
        self.ops.fail_all(rpc.ENGINE_FAULT, why, {"fault": self.fault})
        self.queue.fail_waiting(rpc.RpcError(rpc.ENGINE_FAULT, why))
        self.request_shutdown(why, code=1)

    # --- dispatch ----------------------------------------------------------------------

    async def dispatch(self, client: Client, req: rpc.Request) -> Any:
        handler = self.handlers.get(req.method)
        if handler is None:
            raise rpc.RpcError(
                rpc.METHOD_NOT_FOUND,
                f"method not found: {req.method!r} (known: {', '.join(sorted(self.handlers))})",
            )
        return await handler(self, client, req.params)
