"""The engine: one driver, the sample schedule, the inner loop of figure 17, safety.

Per-sample work is in :mod:`aicd.engine.kernels` (one implementation for both time
bases). This module is the part that runs once per *event*, in Python:

Inner loop of the source (chapter 4, figure 17), for each reference ``r``::

    read y_i (the last sample);  e_i = r - y_i
    if |e_i| <= tol: done (met)            if pulses >= n_max: done (not met, "n_max")
    p = law.next_pulse(ctx)                 ctx: e_i, positions, last pulse (LawContext)
                                            |p| capped at max_pulse_us (record "clamped")
    apply v = sgn(p)·Vsat for |p| µs        (kernel: starts pulse_lead_samples later, ends
                                             at t_start + |p| between samples; in real
                                             time the start may wait up to
                                             edge_phase_max_delay_samples more so that the
                                             end misses the host's interference: see
                                             edge_phase.py)
    wait until settle_samples identical samples (or settle_timeout_s: "timeout")
    y_f = last sample;  e_f = r - y_f;  emit the pulse record [r, y_i, e_i, p, δ, e_f, t_f]
    law.observe(ctx, p, e_f)   unless the pulse end came late (> late_pulse_bound_us) or
                               the settle timed out: the machine did not deliver that pulse
    repeat

PID (a law with ``kernel_state``) runs in the kernel at the sample rate for ``pid_max_s``
per reference. Training (``map.train``) applies the law's ``training_pulses()`` open
loop, one settle each, then ``law.train(pulses, displacements)``.

Settling time of a reference: from the sample at which the reference was applied to the
first sample of the final unbroken run inside the tolerance (kernel ``T_IN``).

Time bases: real time (``MonotonicClock``; :meth:`Engine.run_realtime`, Python loop
per sample) and virtual time (``VirtualClock``; :meth:`Engine.run_virtual`: the compiled
loop when the driver's ``compiled_plant()`` gives one, else the
same Python loop on the virtual clock). Every exit path zeroes the output (``finally``
+ SIGTERM handler).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from aicd.config import AicdConfig
from aicd.control.protocols import LawContext, StatefulLaw
from aicd.control.training_plan import TrainingPlan
from aicd.engine import kernels as K
from aicd.engine.channels import ByteRing, Channels
from aicd.engine.clock import MonotonicClock, VirtualClock
from aicd.engine.edge_phase import EdgePhaseMap
from aicd.engine.lawbook import AIC, Law, LawBook
from aicd.engine.rt import gc_quiet
from aicd.engine.vloop import make_virtual_runner
from drivers.base import CompiledPlant, Driver, DriverError

COUNT_LIMIT = 2**53


class EventSink(Protocol):
    def push(self, ev: dict[str, Any]) -> bool: ...


class CommandSource(Protocol):
    def pending(self) -> bool: ...

    def pop_all(self) -> list[dict[str, Any]]: ...


class JsonEventRing:
    """Events as JSON records on a :class:`ByteRing` (full ring: dropped, counted)."""

    def __init__(self, ring: ByteRing) -> None:
        self.ring = ring

    def push(self, ev: dict[str, Any]) -> bool:
        return self.ring.push(json.dumps(ev, separators=(",", ":")).encode())


class JsonCommandRing:
    def __init__(self, ring: ByteRing) -> None:
        self.ring = ring

    def pending(self) -> bool:
        return bool(self.ring.hdr[0] != self.ring.hdr[1])

    def pop_all(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for blob in self.ring.pop_all():
            try:
                doc = json.loads(blob)
            except ValueError:
                doc = {"cmd": "<unparsable>", "raw": blob[:80].decode(errors="replace")}
            out.append(doc if isinstance(doc, dict) else {"cmd": "<not an object>"})
        return out


class ListChannel:
    """In-process command source and event sink (virtual time: no JSON round trip)."""

    def __init__(self, limit: int = 1_000_000) -> None:
        self.q: deque[dict[str, Any]] = deque()
        self.limit = limit
        self.drops = 0

    def push(self, ev: dict[str, Any]) -> bool:
        if len(self.q) >= self.limit:
            self.drops += 1
            return False
        self.q.append(ev)
        return True

    def pending(self) -> bool:
        return bool(self.q)

    def pop_all(self) -> list[dict[str, Any]]:
        out = list(self.q)
        self.q.clear()
        return out


@dataclass
class _Job:
    kind: str  # "move" (one or more references), "train" or "pulses" (open loop)
    cmd_id: Any
    refs: list[int]
    tol: float = 0.0
    method: str | None = None
    index: int = -1
    r: int = 0
    pulses: int = 0
    y_i: int = 0
    e_i: float = 0.0
    p_us: float = 0.0
    clamped: bool = False
    start_delay_samples: int = 0
    place_edges: bool = True  # False: "pulses" with "edge_phase": false (A/B benches)
    ticked: bool = False
    train_p: list[float] = field(default_factory=list)
    train_d: list[float] = field(default_factory=list)
    train_list: list[float] = field(default_factory=list)
    plan: TrainingPlan | None = None
    relative: bool = False  # "jog": refs are offsets from the position at the job's start
    max_pulse_us: float = 0.0  # a cap below the engine's max_pulse_us; 0 = none
    ctx: LawContext | None = None  # what the current pulse was decided on


class Engine:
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
        self._queue: deque[_Job] = deque()
        self._job: _Job | None = None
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
        self._defer_events = False
        self._decide_pending = False
        self._arm_base = -1
        #: the previous pulse (any job): its planned start [engine ns, -1 = none] and µs
        self._last_pulse_arm_ns = -1
        self._last_p_us = 0.0
        #: the operator disabled the actuator (driver INACTIVE); survives a fault and reset
        self._disabled = False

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
        self._defer_events = False
        with contextlib.suppress(Exception):
            self.flush_map()
            self.flush_events()
        try:
            self.sf[K.F_OUT] = 0.0
            self.si[K.I_EDGE_T] = K.NEVER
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

    # ---- real time ---------------------------------------------------------------------
    def run_realtime(self) -> int:
        """The engine process's loop until shutdown or a signal; always zeroes on exit."""

        def on_signal(signum: int, _frame: Any) -> None:
            self._signal = signum
            self._stop_loop = True
            self.driver.safe_stop()

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        rc = 0
        self._defer_events = True
        try:
            with gc_quiet(self.ecfg.realtime.gc_freeze):
                if self.edge_phase is not None:
                    ms = self.ecfg.realtime.edge_phase_calibrate_ms
                    self.edge_phase.calibrate(self.clock.now_ns, round(ms * 1e6), time.sleep)
                    self._publish_info()
                # the schedule starts now: compilation, imports and gc are behind us
                self.si[K.I_T_NEXT] = self.clock.now_ns() + 2 * self.period_ns
                self._loop_python(K.NEVER, until_idle=False)
            if self._signal is not None:
                self.exit_reason = f"signal {signal.Signals(self._signal).name}"
            elif not self.exit_reason:
                self.exit_reason = "shutdown"
        except DriverError as exc:
            self.exit_reason = f"driver fault: {exc}"
            K.trip(self.si, self.sf, K.F_DRIVER, 0)
            self._emit({"ev": "fault", "reason": "driver", "detail": str(exc)})
            rc = 3
        except BaseException as exc:
            self.exit_reason = f"exception: {type(exc).__name__}: {exc}"
            K.trip(self.si, self.sf, K.F_EXCEPTION, 0)
            self._emit({"ev": "fault", "reason": "exception", "detail": self.exit_reason})
            raise
        finally:
            self._defer_events = False
            self.zero_and_close()
            for s, h in old.items():
                signal.signal(s, h)
        return rc

    # ---- virtual time ------------------------------------------------------------------
    def run_virtual(self, *, seconds: float | None = None, until_idle: bool = True) -> None:
        """Advance virtual time: until idle (no job, no command) and/or for ``seconds``."""
        if not self.virtual:
            raise RuntimeError("run_virtual needs a VirtualClock")
        t_stop = K.NEVER if seconds is None else int(self.si[K.I_T_NEXT]) + int(seconds * 1e9)
        if seconds is None and not until_idle:
            raise ValueError("run_virtual needs seconds, until_idle or both")
        try:
            if self.fast:
                self._loop_fast(t_stop, until_idle)
            else:
                self._loop_python(t_stop, until_idle)
            self.flush_map()
        except BaseException as exc:
            self.exit_reason = f"exception: {type(exc).__name__}: {exc}"
            K.trip(self.si, self.sf, K.F_EXCEPTION, 0)
            self.zero_and_close()
            raise

    def _loop_fast(self, t_stop: int, until_idle: bool) -> None:
        assert self._vrun is not None and self._plant is not None
        si, sf, ring = self.si, self.sf, self.ring
        _adv, _rd, pstate, pparams = self._plant
        clock = self.clock
        assert isinstance(clock, VirtualClock)
        while True:
            if self._cmds.pending():
                self._poll_commands()
            if self._stop_loop or (until_idle and self.idle()):
                break
            if int(si[K.I_T_NEXT]) >= t_stop:
                break
            ev = self._vrun(
                si, sf, ring, self._pid_s, self._pid_p, pstate, pparams, self._rbuf, t_stop, 1 << 40
            )
            t_plant = int(si[K.I_PLANT_T])
            if t_plant > clock.now_ns():
                clock.set_ns(t_plant)
            self._sync_driver()
            if ev == K.EV_TIME or ev == K.EV_SAMPLES:
                continue
            self._on_event(ev)
            if self._decide_pending:  # (only the real-time loop defers; never left waiting)
                self.run_pending_decision()

    def _sync_driver(self) -> None:
        """After the compiled loop moved the plant, tell the driver where it is."""
        if self._compiled is None:
            return
        self._compiled.sync(int(self.si[K.I_PLANT_T]), float(self.sf[K.F_PLANT_EFFORT]))

    # ---- the per-sample Python loop (real time, or virtual without a compiled plant) ---
    def _loop_python(self, t_stop: int, until_idle: bool) -> None:
        si, sf, ring = self.si, self.sf, self.ring
        clock = self.clock
        wait = clock.wait_until
        spin = clock.spin_until
        now = clock.now_ns
        read = self.driver.read
        write = self.driver.write_effort
        guard = self._guard_ns
        period = self.period_ns
        tick, mark_write, mark_edge, schedule_next = (
            K.tick,
            K.mark_write,
            K.mark_edge,
            K.schedule_next,
        )
        cmds = self._cmds
        deferred = self._deferred
        slack = 40_000  # ns left before the next deadline to push one deferred event
        parent = self.parent_pid
        getppid = os.getppid
        n = 0
        while True:
            if cmds.pending():
                self._poll_commands()
                if now() > si[K.I_T_NEXT]:
                    si[K.I_OVERRUN_FLAG] = 1
            n += 1
            if parent and n & 1023 == 0 and getppid() != parent:
                # the supervisor died (we were re-parented): zero and end
                self.exit_reason = "supervisor died"
                break
            if self._stop_loop:
                break
            t_s = int(si[K.I_T_NEXT])
            if t_s >= t_stop or (until_idle and self.idle()):
                break
            te = int(si[K.I_EDGE_T])
            if te <= t_s + guard:
                spin(te)
                tw = now()
                write(0.0)
                mark_edge(si, sf, tw)
            if te < t_s + period:
                spin(t_s)  # a pulse ends in this period: no sleep, no wake-up latency
            else:
                wait(t_s)
            t_r = now()
            rd = read()
            ev = tick(si, sf, ring, self._pid_s, self._pid_p, t_r, rd[0], rd[1], rd[2])
            if sf[K.F_OUT] != sf[K.F_OUT_W]:
                tw = now()
                write(float(sf[K.F_OUT]))
                mark_write(si, sf, tw)
            te = int(si[K.I_EDGE_T])
            if te < t_s + period:
                spin(te)
                tw = now()
                write(0.0)
                mark_edge(si, sf, tw)
            schedule_next(si, t_s, now())
            if ev:
                self._on_event(ev)
                if now() > si[K.I_T_NEXT]:
                    si[K.I_OVERRUN_FLAG] = 1  # our own event work ran past the deadline
            elif self._decide_pending:
                self.run_pending_decision()
                if now() > si[K.I_T_NEXT]:
                    si[K.I_OVERRUN_FLAG] = 1
            elif deferred and now() < si[K.I_T_NEXT] - slack:
                self._events.push(deferred.popleft())

    # ---- events from the kernel ----------------------------------------------------------
    def _on_event(self, ev: int) -> None:
        job = self._job
        if job is not None:
            job.ticked = True
        if ev == K.EV_FAULT:
            self._on_fault()
        elif ev == K.EV_SETTLED or ev == K.EV_SETTLE_TIMEOUT:
            self._on_settled(timeout=ev == K.EV_SETTLE_TIMEOUT)
        elif ev == K.EV_PID_DONE and job is not None:
            y = int(self.si[K.I_Y])
            self._finish(abs(job.r - y) <= job.tol, "pid_cap")

    def _on_fault(self) -> None:
        si = self.si
        code = int(si[K.I_FAULT])
        reason = K.FAULT_NAMES[code] if 0 <= code < len(K.FAULT_NAMES) else str(code)
        detail = {
            "encoder_jump": "load counts changed by {v} in one sample",
            "watchdog": "no supervisor heartbeat for {v} us",
            "soft_limit": "position {v} counts outside the soft limits",
            "runaway": "axis moved {v} counts with no command",
            "max_pulse": "output on for {v} us (hard cap)",
        }.get(reason, "{v}")
        self.driver.safe_stop()
        with contextlib.suppress(Exception):
            self.driver.deactivate()
        self._emit(
            {
                "ev": "fault",
                "reason": reason,
                "detail": detail.format(v=int(si[K.I_FAULT_VALUE])),
                "y": int(si[K.I_Y]),
            }
        )
        self._abort("fault")
        self._emit({"ev": "state", "state": "fault"})
        self._publish_info()

    def _on_settled(self, timeout: bool) -> None:
        job = self._job
        si = self.si
        if job is None:
            return
        y_f = int(si[K.I_Y])
        late = bool(si[K.I_PULSE_LATE])
        t_end = int(si[K.I_T_SAMPLE])
        still_since = t_end - (int(si[K.I_SETTLE_COUNT]) - 1) * self.period_ns
        start = int(si[K.I_PULSE_START])
        rec: dict[str, Any] = {
            "ev": "pulse",
            "cmd_id": job.cmd_id,
            "r": job.r,
            "y_i": job.y_i,
            "e_i": job.e_i,
            "p_us": job.p_us,
            "delta": y_f - job.y_i,
            "e_f": float(job.r - y_f) if job.kind == "move" else None,
            "y_f": y_f,
            "t_f_s": (still_since - start) * 1e-9,
            "t_s": t_end * 1e-9,
            "late": late,
            "edge_error_us": int(si[K.I_PULSE_ERR]) / 1000.0,
            "start_delay_us": job.start_delay_samples * self.period_ns / 1000.0,
            "settle_timeout": timeout,
            "clamped": job.clamped,
            "training": job.kind == "train",
            "open_loop": job.kind != "move",
            "method": job.method or self.method,
        }
        self._emit(rec)
        if self.edge_phase is not None and int(si[K.I_PULSE_NS]) > 0:
            self._learn_edge()
        job.pulses += 1
        if job.kind in ("train", "pulses"):
            p_applied = job.p_us
            if job.plan is not None and int(si[K.I_PULSE_CUT]):
                # cut short by the travel bound: what it measured is the length it had
                length_us = (int(si[K.I_EDGE_ACT]) - start) / 1000.0
                p_applied = math.copysign(length_us, job.p_us)
                job.plan.stop(
                    f"the {job.p_us:g} µs training pulse was cut after {length_us:.0f} µs "
                    "near the soft limit"
                )
            job.train_p.append(p_applied)
            job.train_d.append(float(y_f - job.y_i))
            if job.plan is not None:
                job.plan.record(p_applied, float(y_f - job.y_i))
            self._next_training()
            return
        if not late and not timeout:
            law = self.laws.impulse(job.method or self.method)
            try:
                assert job.ctx is not None
                law.observe(job.ctx, job.p_us, float(job.r - y_f))
            except Exception as exc:
                self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"observe: {exc}"})
            self._map_dirty = True
            self._publish_map()
        self._arm_base = int(self.si[K.I_T_SAMPLE])
        if self._defer_events:
            # real time: the next pulse is decided in the next sample's spare time, so that
            # observe and next_pulse never run in one sample (the pulse still starts at
            # the settle sample + pulse_lead_samples, as in virtual time)
            self._decide_pending = True
        else:
            self._decide()
            self._arm_base = -1

    def _learn_edge(self) -> None:
        """Tell the phase map how this pulse's end fared; learn the start latency."""
        assert self.edge_phase is not None
        si = self.si
        self.edge_phase.observe_edge(int(si[K.I_EDGE_NOM]), int(si[K.I_PULSE_ERR]))
        offset = int(si[K.I_PULSE_START]) - int(si[K.I_ARM_T])
        if 0 <= offset < self.period_ns:  # a start delayed by a stall says nothing
            self._start_offset_ns += (offset - self._start_offset_ns) // 8

    def run_pending_decision(self) -> None:
        self._decide_pending = False
        if self._job is not None and self._job.kind == "move":
            self._decide()
        self._arm_base = -1

    # ---- figure 17 -----------------------------------------------------------------------
    def _start_next_job(self) -> None:
        while self._job is None and self._queue:
            job = self._queue.popleft()
            self._job = job
            try:
                if job.kind == "train":
                    self._start_training(job)
                elif job.kind == "pulses":
                    self._emit({"ev": "state", "state": "pulsing"})
                    self._next_training()
                else:
                    self._emit({"ev": "state", "state": "moving"})
                    self._begin_reference()
            except Exception as exc:  # a law that fails to build or start: never a phantom job
                self._zero_now()
                self._restore_limits()
                self.si[K.I_MOVE_ACTIVE] = 0
                message = f"{type(exc).__name__}: {exc}"
                self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": message})
                self._finish_abort(job, f"error: {message}")
                self._job = None
        if self._job is None:
            self.flush_map()  # the last update of the command is published now
            self._emit({"ev": "state", "state": "idle"})
            self._publish_info()

    def _begin_reference(self) -> None:
        job = self._job
        assert job is not None
        si, sf = self.si, self.sf
        job.index += 1
        if job.relative and job.index == 0:
            job.refs = [int(si[K.I_Y]) + d for d in job.refs]
            checked = self._check_ref(job.refs[0])
            if isinstance(checked, str):
                raise ValueError(f"jog target: {checked}")
        job.r = job.refs[job.index]
        self._allow_recovery()
        job.pulses = 0
        job.ticked = False
        si[K.I_REF] = job.r
        sf[K.F_TOL] = job.tol
        # applied at the sample after the deciding one (after a settle: the settle's next
        # sample, whether the decision ran at once or, in real time, one sample later)
        base = self._arm_base
        si[K.I_T_REF] = base + self.period_ns if base >= 0 else si[K.I_T_NEXT]
        si[K.I_T_IN] = -1
        si[K.I_MOVE_ACTIVE] = 1
        method = job.method or self.method
        if self.laws.kind(method) == "sample":
            law = self.laws.sample(method)
            law.reset()
            self._pid_s = law.kernel_state()
            self._pid_p = law.kernel_params()
            si[K.I_PID_LAST_T] = 0
            si[K.I_MODE] = K.M_PID
        else:
            self._decide()

    def _decide(self) -> None:
        job = self._job
        assert job is not None
        si = self.si
        y = int(si[K.I_Y])
        e = job.r - y
        if abs(e) <= job.tol:
            self._finish(True, "met")
            return
        if job.pulses >= self.n_max:
            self._finish(False, "n_max")
            return
        law = self.laws.impulse(job.method or self.method)
        since_s = (
            (int(si[K.I_T_SAMPLE]) - self._last_pulse_arm_ns) / 1e9
            if self._last_pulse_arm_ns >= 0
            else math.inf
        )
        ctx = LawContext(
            e_i_counts=float(e),
            y_counts=y,
            r_counts=job.r,
            ym_counts=int(si[K.I_YM]),
            since_last_pulse_s=since_s,
            pulses_this_reference=job.pulses,
            last_p_us=self._last_p_us,
        )
        job.ctx = ctx
        try:
            p = float(law.next_pulse(ctx))
        except Exception as exc:
            self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"next_pulse: {exc}"})
            self._finish(False, f"controller error: {exc}")
            return
        if not math.isfinite(p):
            self._finish(False, f"controller returned a non-finite pulse {p!r}")
            return
        job.y_i = y
        job.e_i = float(e)
        self._arm(job, p)

    def _arm(self, job: _Job, p: float) -> None:
        cap = self.ecfg.max_pulse_us
        if job.max_pulse_us > 0:
            cap = min(cap, job.max_pulse_us)
        job.clamped = abs(p) > cap
        if job.clamped:
            p = math.copysign(cap, p)
        job.p_us = p
        si = self.si
        base = self._arm_base if self._arm_base >= 0 else int(si[K.I_T_SAMPLE])
        arm_t = base + self.ecfg.pulse_lead_samples * self.period_ns
        pulse_ns = round(abs(p) * 1000.0)
        job.start_delay_samples = 0
        if self.edge_phase is not None and job.place_edges:
            job.start_delay_samples = self.edge_phase.choose_delay(
                arm_t + self._start_offset_ns,
                pulse_ns,
                self.period_ns,
                self.ecfg.realtime.edge_phase_max_delay_samples,
            )
            arm_t += job.start_delay_samples * self.period_ns
        si[K.I_ARM_T] = arm_t
        si[K.I_TRAVEL_CUT] = self._travel_cut(p) if job.kind == "train" else 0
        si[K.I_PULSE_NS] = pulse_ns
        si[K.I_PULSE_LEVEL] = 1 if p > 0 else -1
        si[K.I_PULSES] += 1
        si[K.I_MODE] = K.M_ARMED
        self._last_pulse_arm_ns = arm_t
        self._last_p_us = p

    def _travel_cut(self, p_us: float) -> int:
        """How far [counts] a training pulse may carry the load under power: its room to
        the soft limit ahead, less the margin, shared with the coast after the cut."""
        e = self.ecfg
        y = int(self.si[K.I_Y])
        room = e.soft_limit_max_counts - y if p_us > 0 else y - e.soft_limit_min_counts
        return max(1, int((room - e.training_margin_counts) / (1.0 + e.training_coast_ratio)))

    def _finish(self, met: bool, reason: str) -> None:
        job = self._job
        assert job is not None
        si = self.si
        if job.kind == "move":
            t_in = int(si[K.I_T_IN])
            if not job.ticked and met:
                settling: float | None = 0.0
            elif met and t_in >= 0:
                settling = (t_in - int(si[K.I_T_REF])) * 1e-9
            else:
                settling = None
            self._emit(
                {
                    "ev": "done",
                    "cmd_id": job.cmd_id,
                    "met": bool(met),
                    "reference": job.r,
                    "tolerance": job.tol,
                    "y": int(si[K.I_Y]),
                    "pulses": job.pulses,
                    "settling_s": settling,
                    "reason": reason,
                    "method": job.method or self.method,
                    "index": job.index,
                    "last": job.index + 1 >= len(job.refs) or reason in ("fault", "stopped"),
                }
            )
            si[K.I_MOVE_ACTIVE] = 0
            if si[K.I_MODE] == K.M_PID:
                self._zero_now()
            self._restore_limits()
            if job.index + 1 < len(job.refs) and reason not in ("fault", "stopped"):
                self._begin_reference()
                return
        else:
            training: dict[str, Any] = {"pulses_us": job.train_p, "displacements": job.train_d}
            if job.plan is not None:
                training.update(job.plan.status())
            self._emit(
                {
                    "ev": "done",
                    "cmd_id": job.cmd_id,
                    "met": bool(met),
                    "reason": reason,
                    "pulses": job.pulses,
                    "training": training,
                }
            )
        self._job = None
        self._start_next_job()

    def _start_training(self, job: _Job) -> None:
        law = self.laws.trainable(job.method or self.method)
        if law is None:
            self._job = None
            name = self.laws.impulse(job.method or self.method).name
            self._emit({"ev": "error", "cmd_id": job.cmd_id, "message": f"{name} has no training"})
            self._start_next_job()
            return
        job.refs = []
        job.train_p = []
        job.train_d = []
        e = self.ecfg
        job.plan = TrainingPlan(
            [float(p) for p in law.training_pulses()],
            e.soft_limit_min_counts,
            e.soft_limit_max_counts,
            margin_counts=e.training_margin_counts,
            b_bound=e.training_b_bound,
            cut_guard=True,
        )
        self._emit({"ev": "state", "state": "training"})
        self._next_training()

    def _next_training(self) -> None:
        job = self._job
        assert job is not None
        y = int(self.si[K.I_Y])
        if job.plan is not None:
            nxt = job.plan.next_pulse(y)
        else:
            i = len(job.train_p)
            nxt = job.train_list[i] if i < len(job.train_list) else None
        if nxt is not None:
            job.y_i = y
            job.e_i = 0.0
            self._arm(job, nxt)
            return
        if job.kind == "pulses":
            self._finish(True, "applied")
            return
        law = self.laws.trainable(job.method or self.method)
        assert law is not None  # checked when the training started
        stopped = None if job.plan is None else job.plan.stopped
        try:
            law.train(job.train_p, job.train_d)
        except Exception as exc:
            why = f"training failed: {exc}" + (f" ({stopped})" if stopped else "")
            self._finish(False, why)
            return
        self._publish_map(force=True)
        self._finish(True, "trained" if stopped is None else f"trained; {stopped}")

    def _abort(self, reason: str) -> None:
        self._decide_pending = False
        self._arm_base = -1
        job = self._job
        if job is not None:
            self._finish_abort(job, reason)
        while self._queue:
            self._finish_abort(self._queue.popleft(), reason)
        self._job = None
        self.si[K.I_MOVE_ACTIVE] = 0
        self._restore_limits()

    def _finish_abort(self, job: _Job, reason: str) -> None:
        self._emit(
            {
                "ev": "done",
                "cmd_id": job.cmd_id,
                "met": False,
                "reference": job.r if job.index >= 0 else None,
                "y": int(self.si[K.I_Y]),
                "pulses": job.pulses,
                "settling_s": None,
                "reason": reason,
                "method": job.method or self.method,
                "index": job.index,
                "last": True,
            }
        )

    def _zero_now(self) -> None:
        """Output to zero at once (between samples); cancel a pulse in progress."""
        si, sf = self.si, self.sf
        sf[K.F_OUT] = 0.0
        si[K.I_EDGE_T] = K.NEVER
        mode = int(si[K.I_MODE])
        if mode in (K.M_ARMED, K.M_PULSE, K.M_SETTLE, K.M_PID):
            K.enter_idle(si, int(si[K.I_T_SAMPLE]), False)
        if sf[K.F_OUT_W] != 0.0:
            if self.fast:
                sf[K.F_PLANT_EFFORT] = 0.0
            else:
                try:
                    self.driver.write_effort(0.0)
                except DriverError:
                    self.driver.safe_stop()
            sf[K.F_OUT_W] = 0.0

    # ---- commands ------------------------------------------------------------------------
    def _poll_commands(self) -> None:
        for cmd in self._cmds.pop_all():
            try:
                self._command(cmd)
            except Exception as exc:  # the engine answers, never crashes on a command
                self._emit(
                    {
                        "ev": "error",
                        "cmd_id": cmd.get("id"),
                        "message": f"{type(exc).__name__}: {exc}",
                    }
                )

    def _error(self, cmd: dict[str, Any], message: str) -> None:
        self._emit({"ev": "error", "cmd_id": cmd.get("id"), "message": message})

    def _check_ref(self, v: Any) -> int | str:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return f"reference must be a finite integer of counts, got {v!r}"
        if int(v) != v:
            return f"reference must be a whole number of counts, got {v!r}"
        lo, hi = self.ecfg.soft_limit_min_counts, self.ecfg.soft_limit_max_counts
        if not lo <= int(v) <= hi:
            return f"reference {int(v)} outside the soft limits [{lo}, {hi}] counts"
        return int(v)

    # ---- soft limits: recovery moves --------------------------------------------------
    def _outside_limits(self) -> str | None:
        """Why the axis is outside the soft limits now, or None."""
        y = int(self.si[K.I_Y])
        lo, hi = self.ecfg.soft_limit_min_counts, self.ecfg.soft_limit_max_counts
        if lo <= y <= hi:
            return None
        return (
            f"position {y} counts is outside the soft limits [{lo}, {hi}]: only a move "
            "back inside them (a recovery move) is allowed"
        )

    def _allow_recovery(self) -> None:
        """Outside a soft limit, this reference (inside them: checked) may travel back in;
        it trips only if it goes ``recovery_slack_counts`` further out than it started."""
        si = self.si
        y = int(si[K.I_Y])
        slack = self.ecfg.recovery_slack_counts
        si[K.I_SOFT_MIN] = min(self.ecfg.soft_limit_min_counts, y - slack)
        si[K.I_SOFT_MAX] = max(self.ecfg.soft_limit_max_counts, y + slack)

    def _restore_limits(self) -> None:
        self.si[K.I_SOFT_MIN] = self.ecfg.soft_limit_min_counts
        self.si[K.I_SOFT_MAX] = self.ecfg.soft_limit_max_counts

    # ---- operator commands: enable/disable, position -----------------------------------
    def _refuse_motion(self, cmd: dict[str, Any], in_fault: bool) -> bool:
        """Answer a motion command the engine cannot take now; True if refused."""
        if in_fault:
            self._error(cmd, "engine in fault: send 'reset' first")
        elif self._disabled:
            self._error(cmd, "the actuator is disabled: send 'enable' first")
        else:
            return False
        return True

    def _check_law(self, method: str | None) -> str | None:
        """Build the law now (a law that cannot be built is refused before it is queued)."""
        try:
            self.law(method)
        except Exception as exc:
            return f"method {method or self.method}: {exc}"
        return None

    def _disable(self, cmd: dict[str, Any]) -> None:
        si = self.si
        if not self._disabled:
            self._zero_now()
            self._abort("disabled")
            self._disabled = True
            with contextlib.suppress(DriverError):
                self.driver.deactivate()
            if int(si[K.I_MODE]) != K.M_FAULT:
                si[K.I_MODE] = K.M_DISABLED
        self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "disable", "enabled": False})
        self._emit({"ev": "state", "state": self.mode_name()})
        self._publish_info()

    def _enable(self, cmd: dict[str, Any]) -> None:
        si = self.si
        if self._disabled:
            if int(si[K.I_MODE]) == K.M_FAULT:
                self._error(cmd, "engine in fault: send 'reset' first, then 'enable'")
                return
            self.driver.activate()
            self._disabled = False
            si[K.I_HB_T] = si[K.I_T_SAMPLE]
            K.enter_idle(si, int(si[K.I_T_SAMPLE]), False)
        self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "enable", "enabled": True})
        self._emit({"ev": "state", "state": self.mode_name()})
        self._publish_info()

    def _set_position(self, cmd: dict[str, Any]) -> None:
        """``position``: the load count becomes this now; ``offset``: set the offset itself
        (restoring a persisted one). Idle only; shifts every held position with it, so the
        encoder-jump and runaway checks see no jump."""
        si = self.si
        if self._job is not None or self._queue:
            self._error(cmd, "busy: position.set is refused while a motion runs")
            return
        if int(si[K.I_MODE]) == K.M_FAULT:
            self._error(cmd, "engine in fault: send 'reset' first")
            return
        pos, off = cmd.get("position"), cmd.get("offset")
        for name, v in (("position", pos), ("offset", off)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
                self._error(cmd, f"{name} must be an integer of counts, got {v!r}")
                return
        if (pos is None) == (off is None):
            self._error(cmd, "position.set takes exactly one of position or offset (counts)")
            return
        old = int(si[K.I_POS_OFFSET])
        raw = int(si[K.I_Y]) - old
        new = int(off) if isinstance(off, int) else int(pos or 0) - raw
        if abs(new) >= COUNT_LIMIT:
            self._error(cmd, f"offset {new} counts is out of range (|offset| < 2**53)")
            return
        delta = new - old
        for cell in (K.I_POS_OFFSET, K.I_Y, K.I_Y_PREV, K.I_HOLD_Y, K.I_SETTLE_Y):
            si[cell] += delta
        self._emit(
            {
                "ev": "ack",
                "cmd_id": cmd.get("id"),
                "cmd": "position.set",
                "offset_counts": new,
                "position_counts": int(si[K.I_Y]),
            }
        )
        self._publish_info()

    def _check_tolerance(self, cmd: dict[str, Any]) -> float | None:
        """The command's tolerance [counts], or None (refused: the error is sent)."""
        tol = cmd.get("tolerance", 0)
        if isinstance(tol, bool) or not isinstance(tol, int | float) or not tol >= 0:
            self._error(cmd, f"tolerance must be a number of counts >= 0, got {tol!r}")
            return None
        if not math.isfinite(tol):
            self._error(cmd, f"tolerance must be finite, got {tol!r}")
            return None
        return float(tol)

    def _command(self, cmd: dict[str, Any]) -> None:
        name = cmd.get("cmd")
        si = self.si
        in_fault = int(si[K.I_MODE]) == K.M_FAULT
        if name == "disable":
            self._disable(cmd)
            return
        if name == "enable":
            self._enable(cmd)
            return
        if name == "position.set":
            self._set_position(cmd)
            return
        if name == "pulses":
            if self._refuse_motion(cmd, in_fault):
                return
            if (why := self._outside_limits()) is not None:
                self._error(cmd, why)
                return
            ps = cmd.get("pulses_us")
            if (
                not isinstance(ps, list)
                or not ps
                or not all(
                    isinstance(p, int | float) and not isinstance(p, bool) and math.isfinite(p)
                    for p in ps
                )
            ):
                self._error(cmd, "pulses_us must be a non-empty list of finite numbers of µs")
                return
            if any(abs(p) > self.ecfg.max_pulse_us for p in ps):
                self._error(cmd, f"a pulse exceeds max_pulse_us = {self.ecfg.max_pulse_us}")
                return
            place = cmd.get("edge_phase", True)
            if not isinstance(place, bool):
                self._error(cmd, f"edge_phase must be true or false, got {place!r}")
                return
            job = _Job("pulses", cmd.get("id"), [], train_list=[float(p) for p in ps])
            job.place_edges = place
            self._queue.append(job)
            if self._job is None:
                self._start_next_job()
            return
        if name == "law.set_state":
            self._set_law_state(cmd)
            return
        if name in ("move", "run", "map.train", "law.train", "jog"):
            if self._refuse_motion(cmd, in_fault):
                return
            method = cmd.get("method")
            if name == "law.train" and method is None:
                self._error(cmd, "law.train needs a method (the law to train)")
                return
            if method is not None and not (isinstance(method, str) and self.laws.known(method)):
                self._error(cmd, self.laws.unknown_message(method))
                return
            if why := self._check_law(method or ("aic" if name == "map.train" else None)):
                self._error(cmd, why)
                return
            cap = cmd.get("max_pulse_us", 0.0)
            if isinstance(cap, bool) or not isinstance(cap, int | float) or not cap >= 0:
                self._error(cmd, f"max_pulse_us must be a number of µs >= 0, got {cap!r}")
                return
            if name in ("map.train", "law.train"):
                if (why := self._outside_limits()) is not None:
                    self._error(cmd, why)
                    return
                self._queue.append(_Job("train", cmd.get("id"), [], method=method or "aic"))
            elif (tol := self._check_tolerance(cmd)) is None:
                return
            elif name == "jog":
                counts = cmd.get("counts")
                if isinstance(counts, bool) or not isinstance(counts, int) or counts == 0:
                    self._error(cmd, f"counts must be a nonzero integer, got {counts!r}")
                    return
                job = _Job("move", cmd.get("id"), [counts], tol=tol, method=method)
                job.relative = True
                job.max_pulse_us = float(cap)
                self._queue.append(job)
            else:
                raw = [cmd.get("reference")] if name == "move" else cmd.get("references")
                if not isinstance(raw, list) or not raw:
                    self._error(cmd, "references must be a non-empty list of counts")
                    return
                refs: list[int] = []
                for v in raw:
                    checked = self._check_ref(v)
                    if isinstance(checked, str):
                        self._error(cmd, checked)
                        return
                    refs.append(checked)
                job = _Job("move", cmd.get("id"), refs, tol=tol, method=method)
                job.max_pulse_us = float(cap)
                self._queue.append(job)
            if self._job is None:
                self._start_next_job()
        elif name == "stop":
            self._zero_now()
            self._abort("stopped")
            self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "stop"})
            self._emit({"ev": "state", "state": self.mode_name()})
        elif name == "shutdown":
            self._zero_now()
            self._abort("shutdown")
            self.exit_reason = "shutdown"
            self._stop_loop = True
            self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "shutdown"})
        elif name == "reset":
            if not in_fault:
                self._emit(
                    {"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "reset", "was_fault": False}
                )
                return
            si[K.I_FAULT] = K.F_NONE
            si[K.I_HB_T] = si[K.I_T_SAMPLE]
            if self._disabled:
                si[K.I_MODE] = K.M_DISABLED
            else:
                self.driver.activate()
                K.enter_idle(si, int(si[K.I_T_SAMPLE]), False)
            self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "reset", "was_fault": True})
            self._emit({"ev": "state", "state": self.mode_name()})
            self._publish_info()
        elif name == "method.set":
            method = cmd.get("method")
            if not (isinstance(method, str) and self.laws.known(method)):
                self._error(cmd, self.laws.unknown_message(method))
                return
            if self._job is not None or self._queue:
                self._error(cmd, "busy: method.set is refused while a move runs")
                return
            self.law(method)
            self.method = method
            self._use_law(method)
            self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "method.set"})
            self._publish_map(force=True)
            self._publish_info()
        elif name == "map.set":
            if self._job is not None:
                self._error(cmd, "busy: map.set is refused while a move runs")
                return
            self.law(AIC)
            data = cmd.get("map")
            if data is not None and not isinstance(data, dict):
                self._error(cmd, "map must be an AICMap dict or null")
                return
            self.laws.set_aic_map(data, self.method)
            self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "map.set"})
            self._publish_map(force=True)
        else:
            self._error(
                cmd,
                f"unknown command {name!r}; expected move, run, jog, pulses, stop, "
                "method.set, map.set, map.train, law.set_state, law.train, reset, enable, "
                "disable, position.set or shutdown",
            )

    def _set_law_state(self, cmd: dict[str, Any]) -> None:
        """``law.set_state``: give a StatefulLaw a state it published (or None: cold)."""
        if self._job is not None:
            self._error(cmd, "busy: law.set_state is refused while a move runs")
            return
        method = cmd.get("method")
        if not (isinstance(method, str) and self.laws.known(method)):
            self._error(cmd, self.laws.unknown_message(method))
            return
        if why := self._check_law(method):
            self._error(cmd, why)
            return
        law = self.laws.get(method)
        if not isinstance(law, StatefulLaw):
            self._error(cmd, f"method {method} ({type(law).__name__}) keeps no state")
            return
        state, given = cmd.get("state"), cmd.get("fingerprint")
        if state is not None and not isinstance(state, dict):
            self._error(
                cmd, f"state must be an object (the law's state_dict) or null, got {state!r}"
            )
            return
        ours = law.state_fingerprint()
        if given != ours:
            self._error(
                cmd,
                f"state fingerprint {given!r} does not match method {method}'s {ours!r}: "
                "the state belongs to another law or shape",
            )
            return
        try:
            law.load_state(state)
        except ValueError as exc:
            self._error(cmd, f"state refused by {method}: {exc}")
            return
        self._emit({"ev": "ack", "cmd_id": cmd.get("id"), "cmd": "law.set_state"})
        self._publish_law_state(method)

    def _use_law(self, method: str) -> None:
        if self.laws.kind(method) == "sample":
            law = self.laws.sample(method)
            self._pid_s = law.kernel_state()
            self._pid_p = law.kernel_params()

    # ---- publication -------------------------------------------------------------------
    def _emit(self, ev: dict[str, Any]) -> None:
        ev.setdefault("t", int(self.si[K.I_T_SAMPLE]) * 1e-9)
        if self._defer_events and ev["ev"] != "fault":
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


def warm_up() -> None:
    """Compile (or load from the numba cache) every kernel the loop calls, off-schedule."""
    si, sf = K.new_state(100_000)
    ring = np.zeros((4, K.SAMPLE_WIDTH))
    d = np.zeros(16)
    si[K.I_MODE] = K.M_IDLE
    K.tick(si, sf, ring, d, d, 0, 0, 0, 0.0)
    K.mark_write(si, sf, 0)
    K.mark_edge(si, sf, 0)
    K.schedule_next(si, 0, 0)
    K.trip(si, sf, K.F_NONE, 0)


def status_from(si: Any, sf: Any, info: dict[str, Any] | None, sample_drops: int) -> dict[str, Any]:
    """The engine status built from its shared state (readable from any process)."""
    samples = int(si[K.I_SAMPLES])
    lat = K.lateness_hist(si)
    edge = K.edge_hist(si)
    mode = int(si[K.I_MODE])
    fault = int(si[K.I_FAULT])
    info = info or {}
    rt = info.get("rt", {}) or {}
    return {
        "state": K.MODE_NAMES[mode] if 0 <= mode < len(K.MODE_NAMES) else str(mode),
        "method": info.get("method"),
        "driver": info.get("driver"),
        "virtual": info.get("virtual"),
        "position_counts": int(si[K.I_Y]),
        "position_offset_counts": int(si[K.I_POS_OFFSET]),
        "enabled": bool(info.get("enabled", True)),
        "motor_counts": int(si[K.I_YM]),
        "current_a": float(sf[K.F_CUR]),
        "effort": float(sf[K.F_OUT_W]),
        "reference_counts": int(si[K.I_REF]) if si[K.I_MOVE_ACTIVE] else None,
        "t_s": int(si[K.I_T_SAMPLE]) * 1e-9,
        "samples": samples,
        "engine_heartbeat": int(si[K.I_ENGINE_HB]),
        "missed": int(si[K.I_MISSED]),
        "overruns": int(si[K.I_OVERRUNS]),
        "overrun_late_samples": int(si[K.I_OVERRUN_LATE_SAMPLES]),
        "late_samples": int(si[K.I_LATE_SAMPLES]),
        "late_fraction": (int(si[K.I_LATE_SAMPLES]) / samples) if samples else 0.0,
        "lateness_us": {
            "p50": K.percentile_from_hist(lat, 0.5),
            "p99": K.percentile_from_hist(lat, 0.99),
            "max": int(si[K.I_MAX_LATE]) / 1000.0,
        },
        "pulses": int(si[K.I_PULSES]),
        "late_pulses": int(si[K.I_LATE_PULSES]),
        "pulse_edge_error_us": {
            "p99": K.percentile_from_hist(edge, 0.99),
            "max": int(si[K.I_EDGE_MAX_ERR]) / 1000.0,
        },
        "fault": K.FAULT_NAMES[fault] if fault else None,
        "sample_drops": sample_drops,
        "sched": rt.get("sched", "SCHED_OTHER"),
        "rt_degraded": bool(rt.get("degraded", True)),
        "rt": rt,
        "edge_phase": info.get("edge_phase"),
        "exit_reason": info.get("exit_reason", ""),
        # every kernel cell, for debugging (times in engine ns, positions in counts)
        "kernel": {name.lower(): int(si[i]) for i, name in enumerate(K.SI_NAMES)},
        "kernel_f": {
            "out": float(sf[K.F_OUT]),
            "out_written": float(sf[K.F_OUT_W]),
            "current_a": float(sf[K.F_CUR]),
            "tolerance": float(sf[K.F_TOL]),
            "error": float(sf[K.F_ERR]),
            "pid_effort": float(sf[K.F_PID_EFFORT]),
        },
    }
