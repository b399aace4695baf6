"""Real-time process set-up for the engine, degrading cleanly where the OS refuses.

Steps (each reported in the returned dict; a refused step is a warning, never fatal;
the report says ``degraded: true`` with ``degraded_reasons`` when pinning (1), locking
memory (2) or SCHED_FIFO (3) was asked for and refused, or no RT set-up was asked for):

1. ``sched_setaffinity`` to the configured CPU (``cpu: null`` = no pinning).
2. ``mlockall(MCL_CURRENT | MCL_FUTURE)`` (no page faults in the loop).
3. ``sched_setscheduler(SCHED_FIFO, priority)``.
4. hold ``/dev/cpu_dma_latency`` open with 0 written (no deep C-states while open).
5. (no ``PR_SET_PDEATHSIG``: it fires when the *thread* that started the engine ends,
   and a supervisor may start it from a worker thread. Instead the loop polls
   ``getppid()`` every 1024 samples and ends, output zero, when the supervisor is gone;
   the heartbeat watchdog zeroes sooner.)
6. ``prctl(PR_SET_TIMERSLACK, 1 ns)``: without it a SCHED_OTHER sleep may overshoot by
   the default 50 µs slack (SCHED_FIFO tasks have none); matters when degraded.

The loop itself then runs with ``gc.freeze(); gc.disable()`` (see :func:`gc_quiet`).
``sched`` in the report is ``"SCHED_FIFO:80"`` or ``"SCHED_OTHER"`` (degraded).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from aicd.engine.config import RealtimeConfig

MCL_CURRENT = 1
MCL_FUTURE = 2
PR_SET_TIMERSLACK = 29

_dma_fd: int | None = None


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


def setup_realtime(cfg: RealtimeConfig, *, realtime: bool = True) -> dict[str, Any]:
    """Apply the RT set-up to this process; return what was achieved and the warnings."""
    report: dict[str, Any] = {
        "requested": realtime,
        "cpu": None,
        "mlockall": False,
        "sched": "SCHED_OTHER",
        "priority": 0,
        "dma_latency_zero": False,
        "degraded": False,
        "degraded_reasons": [],
        "warnings": [],
    }
    warnings: list[str] = report["warnings"]
    reasons: list[str] = report["degraded_reasons"]
    libc = _libc()
    with contextlib.suppress(AttributeError, OSError):
        libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)  # needs no privilege
    if not realtime:
        report["degraded"] = True
        warnings.append("real-time set-up not requested (virtual time or --no-realtime)")
        reasons.append(warnings[-1])
        return report
    if cfg.cpu is not None:
        try:
            os.sched_setaffinity(0, {cfg.cpu})
            report["cpu"] = cfg.cpu
        except OSError as exc:
            warnings.append(f"pinning to CPU {cfg.cpu} refused: {exc}")
            reasons.append(warnings[-1])
    if cfg.lock_memory:
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report["mlockall"] = True
        else:
            err = ctypes.get_errno()
            warnings.append(
                f"mlockall refused: {os.strerror(err)} (raise LimitMEMLOCK / RLIMIT_MEMLOCK)"
            )
            reasons.append(warnings[-1])
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.sched_fifo_priority))
        report["sched"] = f"SCHED_FIFO:{cfg.sched_fifo_priority}"
        report["priority"] = cfg.sched_fifo_priority
    except OSError as exc:
        warnings.append(
            f"SCHED_FIFO priority {cfg.sched_fifo_priority} refused: {exc} "
            "(needs CAP_SYS_NICE or LimitRTPRIO); running SCHED_OTHER"
        )
        reasons.append(warnings[-1])
    if cfg.dma_latency_zero:
        report["dma_latency_zero"] = hold_dma_latency_zero(warnings)
    report["degraded"] = bool(reasons)
    return report


def hold_dma_latency_zero(warnings: list[str]) -> bool:
    """Open ``/dev/cpu_dma_latency``, write 0 and keep it open for the process lifetime."""
    global _dma_fd
    if _dma_fd is not None:
        return True
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
        os.write(fd, struct.pack("i", 0))
        _dma_fd = fd
        return True
    except OSError as exc:
        warnings.append(f"/dev/cpu_dma_latency not held at 0: {exc}")
        return False


@contextmanager
def gc_quiet(enabled: bool = True) -> Iterator[None]:
    """``gc.freeze(); gc.disable()`` for the loop; restore on exit."""
    if not enabled:
        yield
        return
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was:
            gc.enable()
