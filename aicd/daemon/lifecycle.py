"""Start-up claims and the shut-down sequence of the supervisor.

Start-up, before the engine (and so the driver) starts:

* :class:`StateDirLock`: ``flock`` of ``<state_dir>/aicd.lock`` (one daemon per state
  dir), holding the daemon's pid;
* :func:`claim_socket_and_device`: refuse a socket another daemon serves, take the
  per-device locks (aicd.daemon.devicelock): two daemons never drive one card or node;
* :func:`avoid_engine_cpu`: after the engine started, move this process off the engine's
  CPU so socket clients and JSON work never run where the 10 kHz loop runs.

Shut-down (:func:`shutdown_sequence`), in this order::

    engine lost?  stop the engine first (safe stop through the driver), then sockets
    close the server (no new work)
    a motion runs? post stop, wait for its end (_STOP_GRACE_S), let the pump collect events
    read the engine's law state once more; stop the pump
    stop the engine (it zeroes the output; if it ended without, safe stop) -> exit 1 if not zero
    stop the heartbeat helper; fail every op still waiting (STOPPED)
    save each law's state if dirty (exit 1 if that fails); close the recording
    release the device and state-dir locks; sd_notify closes
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import structlog

from aicd.daemon import commands, rpc
from aicd.daemon.devicelock import DeviceLock, device_keys
from aicd.daemon.server import socket_in_use
from aicd.engine.api import CLEAN_EXITS

if TYPE_CHECKING:
    from aicd.config import LoadedConfig
    from aicd.daemon.config import DaemonConfig
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")

_STOP_GRACE_S = 1.0
#: a dead or hung engine gets this long to exit before it is killed (then safe stop)
_DEAD_ENGINE_STOP_S = 0.2


class StateDirLock:
    def __init__(self, state_dir: str | Path) -> None:
        self.dir = Path(state_dir)
        self._fd: int | None = None

    def acquire(self) -> None:
        d = self.dir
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
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def claim_socket_and_device(dcfg: DaemonConfig, loaded: LoadedConfig) -> DeviceLock:
    path = dcfg.socket_path
    if socket_in_use(path):
        raise OSError(f"another aicd is already listening on {path} (choose another with --socket)")
    keys = device_keys(loaded)
    lock = DeviceLock(keys, dcfg.device_lock_dir)
    lock.acquire()  # DeviceLockError names the device and the holder's pid
    if keys:
        log.info("device locked", devices=keys, lock_dir=str(lock.dir))
    return lock


def avoid_engine_cpu(loaded: LoadedConfig, dcfg: DaemonConfig) -> list[int] | None:
    """The CPUs this process (and what it forks later) now runs on; None = unchanged."""
    cpu = loaded.config.engine.realtime.cpu
    if not dcfg.avoid_engine_cpu or cpu is None:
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


async def preload_driver(name: str) -> None:
    """Import the driver's module now, so that a safe stop after the engine's death
    spends no time importing it (seconds for numba-compiled plants)."""
    from drivers.registry import DriverLoadError, load

    try:
        await asyncio.to_thread(load, name)
    except DriverLoadError as exc:
        log.warning("driver not importable here; a safe stop would fail", error=str(exc))


async def stop_engine(sup: Supervisor) -> None:
    """Stop the engine and make sure the output is zero, saying only what is known."""
    link = sup.link
    assert link is not None
    timeout = _DEAD_ENGINE_STOP_S if sup.engine_lost else 5.0
    try:
        await asyncio.to_thread(link.stop, timeout)
    except Exception as exc:
        log.error("engine stop failed", error=str(exc))
        sup.exit_code = sup.exit_code or 1
    rc = link.exit_status()
    if sup.engine_lost is None and (rc is None or rc in CLEAN_EXITS):
        log.info("engine stopped; it zeroed the output itself", exit_status=rc)
        return
    from aicd.safestop import safe_stop_driver

    name = sup.loaded.config.driver.name
    log.error(
        "the engine ended without zeroing: safe stop through the driver",
        driver=name, exit_status=rc, why=sup.engine_lost,
    )  # fmt: skip
    try:
        report = await asyncio.to_thread(safe_stop_driver, name, sup.loaded.driver_params)
    except Exception as exc:
        log.error("safe stop FAILED", driver=name, error=f"{type(exc).__name__}: {exc}")
        sup.exit_code = 1
        return
    sup.safe_stop_report = report.message
    if report.zeroed:
        log.warning(report.message, driver=name, readback=report.readback)
    else:
        log.error(report.message, driver=name, readback=report.readback)
        sup.exit_code = 1


async def shutdown_sequence(sup: Supervisor, pump: asyncio.Task[None] | None) -> None:
    sup.state = "stopping"
    sup.notifier.stopping(f"stopping ({sup.shutdown_reason or 'start-up failed'})")
    engine_stopped = False
    if sup.link is not None and sup.engine_lost is not None:
        if pump is not None:
            pump.cancel()  # nothing left to pump; it must not read a closed link
        await stop_engine(sup)  # the actuator first: before any socket work
        engine_stopped = True
    await sup.server.close()
    final_state: dict[str, Any] | None = None
    if sup.link is not None:
        motion = sup.motion
        if motion is not None and pump is not None and not pump.done():
            # zero now and let the engine finish the job (it flushes the state); the
            # pump is still running and collects the events
            with contextlib.suppress(Exception):
                sup.link.post(commands.stop(sup.ops.new_id()))
            with contextlib.suppress(Exception):
                await asyncio.wait_for(asyncio.shield(motion.future), _STOP_GRACE_S)
            await asyncio.sleep(2 * sup.dcfg.poll_interval_ms / 1000)
        with contextlib.suppress(Exception):
            final_state = sup.law_state.current(sup.link)
    if pump is not None:
        pump.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await pump
    if sup.link is not None and not engine_stopped:
        await stop_engine(sup)
    if sup.beat is not None:
        sup.beat.stop()
    for op in list(sup.ops.pending.values()):
        if not op.future.done():
            op.future.set_exception(rpc.RpcError(rpc.STOPPED, "the daemon is shutting down"))
    law = sup.law_state
    if law.final(final_state) and not await asyncio.to_thread(law.save_now):
        log.error("the final map save failed: exit status 1", error=law.store.last_error)
        sup.exit_code = 1
    failed = await asyncio.to_thread(sup.law_states.save_all_dirty)
    if failed:
        log.error("the final law state save failed: exit status 1", methods=failed)
        sup.exit_code = 1
    if sup.recorder.active:
        with contextlib.suppress(Exception):
            await asyncio.to_thread(sup.recorder.stop, law.current_json(sup.link))
    if sup.device_lock is not None:
        sup.device_lock.release()
    sup.state_dir_lock.release()
    sup.notifier.close()
    log.info("exit", code=sup.exit_code)
