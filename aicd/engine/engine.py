"""The engine: one driver, the sample schedule, the inner loop of figure 17, safety.

Per-sample work is in the compiled kernels (:mod:`aicd.engine.kernels`, one
implementation for both time bases; their register file: :mod:`aicd.engine.registers`).
The Python that runs once per *event* is split by job:

* this module -- the :class:`Engine`'s fields, life cycle (start, zero_and_close), its
  laws (:mod:`aicd.engine.lawbook`) and what it publishes (events, map, law state, info);
* :mod:`aicd.engine.loops` -- real time (``MonotonicClock``: :meth:`Engine.run_realtime`,
  Python loop per sample) and virtual time (``VirtualClock``: :meth:`Engine.run_virtual`:
  the compiled loop of :mod:`aicd.engine.vloop` when the driver's ``compiled_plant()``
  gives one, else the same Python loop on the virtual clock);
* :mod:`aicd.engine.motion` -- figure 17: the jobs (:mod:`aicd.engine.jobs`) at each
  kernel event; a reference's decisions (:mod:`aicd.engine.references`), arming and
  the open-loop jobs (:mod:`aicd.engine.openloop`), the hold (:mod:`aicd.engine.hold`);
* :mod:`aicd.engine.commands` -- one handler per command (:mod:`aicd.engine.api`).

Every exit path zeroes the output (``finally`` + SIGTERM handler).
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from aicd.config import AicdConfig
from aicd.engine import kernels as K
from aicd.engine.channels import Channels
from aicd.engine.clock import MonotonicClock, VirtualClock
from aicd.engine.commands import COUNT_LIMIT, Commands
from aicd.engine.edge_phase import EdgePhaseMap
from aicd.engine.events import (
    CommandSource,
    EventSink,
    JsonCommandRing,
    JsonEventRing,
    ListChannel,
)
from aicd.engine.jobs import Job
from aicd.engine.lawbook import Law, LawBook
from aicd.engine.loops import Loops
from aicd.engine.motion import Motion
from aicd.engine.state import Pacing
from aicd.engine.status import status_from, warm_up
from aicd.engine.vloop import make_virtual_runner
from drivers.base import CompiledPlant, Driver

__all__ = [
    "COUNT_LIMIT",
    "CommandSource",
    "Engine",
    "EventSink",
    "JsonCommandRing",
    "JsonEventRing",
    "ListChannel",
    "Pacing",
    "status_from",
    "warm_up",
]


class Engine(Commands, Motion, Loops):
    """One driver, one schedule, one law at a time. See the module docstring."""

    def __init__(
        self,
        config: AicdConfig,
        driver: Driver,
        clock: MonotonicClock | VirtualClock,
        channels: Channels,
        *,
        commands: CommandSource,
        events: EventSink,
        factory: Callable[[str], Any] | None = None,
        laws: dict[str, Any] | None = None,
        fast: bool = True,
        watchdog: bool = True,
        rt_report: dict[str, Any] | None = None,
    ) -> None:
        self.config = config
        self.ecfg = config.engine
        self.driver = driver
        self.clock = clock
        self.ch = channels
        self.si = channels.si
        self.sf = channels.sf
        self.ring = channels.ring
        self._cmds = commands
        self._events = events
        #: the laws by method name (built through the law registry when first used)
        self.laws = LawBook(config.controller, laws, factory)
        self.method: str = config.controller.method
        self.n_max = int(config.controller.n_max)
        self.period_ns = 1_000_000_000 // self.ecfg.sample_rate_hz
        self.virtual = isinstance(clock, VirtualClock)
        self.watchdog = watchdog
        self.rt_report = dict(rt_report or {})
        self._guard_ns = 0 if self.virtual else int(self.ecfg.realtime.edge_guard_us * 1000)
        rcfg = self.ecfg.realtime
        #: real time only: where on the clock a pulse end is safe (see edge_phase.py)
        self.edge_phase: EdgePhaseMap | None = None
        if not self.virtual and rcfg.edge_phase_max_delay_samples > 0:
            self.edge_phase = EdgePhaseMap(rcfg.edge_phase_period_ns, rcfg.edge_phase_bin_ns)
        self._start_offset_ns = 5_000  # sample deadline -> pulse-start write, learned
        self._queue: deque[Job] = deque()
        self._job: Job | None = None
        self._stop_loop = False
        self._signal: int | None = None
        self.exit_reason = ""
        self._map_published_ns = -(1 << 62)
        self._map_dirty = False
        #: per StatefulLaw: the wall time its law_state was last published [ns]
        self._state_published_ns: dict[str, int] = {}
        self._dummy = np.zeros(16, dtype=np.float64)
        self._pid_s = self._dummy
        self._pid_p = self._dummy
        self._rbuf = np.zeros(3, dtype=np.float64)
        self._vrun: Callable[..., int] | None = None
        self._plant: tuple[Any, Any, Any, Any] | None = None
        self._amps: tuple[float, float] | None = None
        self.fast = False
        # a compiled plant hands the plant's time back to the driver (sync) when the
        # compiled loop returns
        self._compiled: CompiledPlant | None = (
            driver.compiled_plant() if fast and self.virtual else None
        )
        if self._compiled is not None:
            cp = self._compiled
            self._plant = (cp.advance, cp.read, cp.state, cp.params)
            self._amps = cp.current_scale
            self._vrun = make_virtual_runner(cp.advance, cp.read, self._amps)
            self.fast = True
        self.started = False
        #: the supervisor's pid: the real-time loop ends (output zero) when it changes
        self.parent_pid = 0
        #: in real time, events wait here and are pushed one per sample with time to spare,
        #: so that encoding them never makes a deadline late (order is kept)
        self._deferred: deque[dict[str, Any]] = deque()
        #: when the per-event Python runs (run_realtime: SPARE_TIME while it runs)
        self.pacing = Pacing.AT_ONCE
        self._pending_decision_ns: int | None = None
        self._timed_from_ns: int | None = None
        #: the previous pulse (any job): its planned start [engine ns, -1 = none] and µs
        self._last_pulse_arm_ns = -1
        self._last_p_us = 0.0
        #: the operator disabled the actuator (driver INACTIVE); survives a fault and reset
        self._disabled = False
        self._hold_method: str | None = None

    # ---- life cycle ------------------------------------------------------------------
    def start(self) -> None:
        """Configure and activate the driver, take a first reading, enter IDLE."""
        si, sf = self.si, self.sf
        cap = int(si[K.I_RING_CAP])
        K.init_state(si, sf, self.period_ns)
        si[K.I_RING_CAP] = cap
        e = self.ecfg
        si[K.I_WATCHDOG_NS] = int(e.watchdog_ms * 1e6) if self.watchdog else 0
        si[K.I_RUNAWAY] = e.runaway_counts
        si[K.I_SOFT_MIN] = e.soft_limit_min_counts
        si[K.I_SOFT_MAX] = e.soft_limit_max_counts
        si[K.I_MAX_JUMP] = e.max_jump_counts
        si[K.I_SETTLE_N] = e.settle_samples
        si[K.I_SETTLE_TIMEOUT_NS] = round(e.settle_timeout_s * 1e9)
        si[K.I_MAX_PULSE_NS] = round(e.max_pulse_us * 1000)
        si[K.I_LATE_BOUND_NS] = round(e.late_pulse_bound_us * 1000)
        si[K.I_PID_MAX_NS] = round(e.pid_max_s * 1e9)
        si[K.I_GUARD_NS] = self._guard_ns
        sf[K.F_HOLD_MAX] = e.hold_max
        self._publish_info()
        warm_up()
        self.driver.configure()
        self.driver.activate()
        rd = self.driver.read()
        now = int(self.clock.now_ns())
        si[K.I_Y] = int(rd[0])
        si[K.I_YM] = int(rd[1])
        sf[K.F_CUR] = float(rd[2])
        if self._plant is not None:
            _adv, read, pstate, pparams = self._plant
            read(pstate, pparams, self._rbuf)
            si[K.I_RAW_L] = int(self._rbuf[0])
            si[K.I_RAW_M] = int(self._rbuf[1])
            si[K.I_PLANT_T] = now
            sf[K.F_PLANT_EFFORT] = 0.0
        si[K.I_T_NEXT] = now if self.virtual else now + 2 * self.period_ns
        K.enter_idle(si, now, False)
        self.started = True
        self._use_law(self.method)
        self._emit({"ev": "state", "state": "idle"})
        self._publish_map(force=True)
        self._publish_info()

    def zero_and_close(self) -> None:
        """Zero the actuator, deactivate and close the driver. Never raises."""
        self.pacing = Pacing.AT_ONCE
        with contextlib.suppress(Exception):
            self.flush_map()
            self.flush_events()
        try:
            self.sf[K.F_OUT] = 0.0
            self.si[K.I_EDGE_T] = K.NEVER
            self.si[K.I_BRAKE_STAGE] = K.BS_NONE
            self.sf[K.F_EDGE_OUT] = 0.0
            self.sf[K.F_HOLD_EFFORT] = 0.0
            self.sf[K.F_HOLD_ASKED] = 0.0
            self._hold_method = None
        except Exception:
            pass
        self.driver.safe_stop()
        with contextlib.suppress(Exception):
            self.sf[K.F_OUT_W] = 0.0
            self.sf[K.F_PLANT_EFFORT] = 0.0
        self._sync_driver()
        with contextlib.suppress(Exception):
            self.driver.close()
        try:
            if int(self.si[K.I_MODE]) != K.M_FAULT:
                self.si[K.I_MODE] = K.M_STOPPED
            self._emit({"ev": "state", "state": "stopped", "reason": self.exit_reason})
            self._publish_info()
        except Exception:
            pass

    # ---- public helpers ----------------------------------------------------------------
    def law(self, method: str | None = None) -> Law:
        """The law for ``method`` (default: the engine's method), built when first used."""
        return self.laws.get(method or self.method)

    def set_law(self, method: str, law: Any) -> None:
        """Use ``law`` (an already built controller) for ``method`` (e.g. PID with ZN
        gains, or an AIC variant under its own name); TypeError if it is not a law."""
        self.laws.put(method, law)
        if method == self.method and self.started:
            self._use_law(method)

    def idle(self) -> bool:
        return self._job is None and not self._queue and not self._cmds.pending()

    def mode_name(self) -> str:
        return K.MODE_NAMES[int(self.si[K.I_MODE])]

    def _use_law(self, method: str) -> None:
        if self.laws.kind(method) == "sample":
            law = self.laws.sample(method)
            self._pid_s = law.kernel_state()
            self._pid_p = law.kernel_params()

    # ---- publication -------------------------------------------------------------------
    def _emit(self, ev: dict[str, Any]) -> None:
        ev.setdefault("t", int(self.si[K.I_T_SAMPLE]) * 1e-9)
        if self.pacing is Pacing.SPARE_TIME and ev["ev"] != "fault":
            # real time: encoded and pushed later, one per quiet sample (see _loop_python)
            self._deferred.append(ev)
        else:
            self.flush_events()
            self._events.push(ev)

    def flush_events(self) -> None:
        while self._deferred:
            self._events.push(self._deferred.popleft())

    def current_map(self) -> dict[str, Any] | None:
        m = self.laws.aic_map()
        return None if m is None else dict(m.to_dict())

    def _publish_map(self, force: bool = False) -> None:
        # throttled in wall time (the supervisor's pace), in real and in virtual time;
        # run_virtual and shutdown flush the last update
        t = time.monotonic_ns()
        interval = int(self.ecfg.map_publish_interval_s * 1e9)
        if not force and t - self._map_published_ns < interval:
            return
        m = self.current_map()
        self._map_published_ns = t
        self._map_dirty = False
        with contextlib.suppress(ValueError):
            self.ch.map.write(m)
        self._emit({"ev": "map", "map": m})
        for method in self.laws.stateful_names():
            self._publish_law_state(method)

    def _publish_law_state(self, method: str) -> None:
        law = self.laws.stateful(method)
        if law is None:
            return
        self._emit(
            {
                "ev": "law_state",
                "method": method,
                "fingerprint": law.state_fingerprint(),
                "state": law.state_dict(),
            }
        )

    def flush_map(self) -> None:
        if self._map_dirty:
            self._publish_map(force=True)

    def _publish_info(self) -> None:
        info = {
            "method": self.method,
            "driver": self.driver.name,
            "virtual": self.virtual,
            "fast": self.fast,
            "rt": self.rt_report,
            "edge_phase": None if self.edge_phase is None else self.edge_phase.status(),
            "exit_reason": self.exit_reason,
            "enabled": not self._disabled,
            "updated_wall": time.time(),
        }
        with contextlib.suppress(ValueError):
            self.ch.info.write(info)
