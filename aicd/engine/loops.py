"""The engine's loops: the real-time loop and the virtual-time loops.

The per-sample Python loop (real time, or virtual time without a compiled plant), one
sample::

    commands pending: handle them (a deadline passed meanwhile: OVERRUN_FLAG)
    t_s = si[I_T_NEXT]; stop at t_stop, when idle (until_idle), on shutdown, or when
    the supervisor died (real time: re-parented)
    each edge due by t_s + guard: spin to it, write EDGE_OUT (the hold: 0 without one;
    a plan's brake start: the brake's level), mark_edge
    wait (spin if a pulse ends this period) until t_s; read; ev = tick(...)
    the output changed: write it; mark_write
    each edge due before t_s + T: spin to it, write EDGE_OUT, mark_edge
    schedule_next; then one of: the event's Python (motion.py); a decision that waited
    for spare time (Pacing.SPARE_TIME); one deferred event pushed if 40 us remain

The compiled virtual-time loop (:mod:`aicd.engine.vloop`) runs the same kernels with
the plant until an event; this Python loop hands it commands and events between runs.
Every exit path zeroes the output (``finally`` + SIGTERM handler).
"""

from __future__ import annotations

import os
import signal
import time
from typing import Any

from aicd.engine import kernels as K
from aicd.engine.clock import VirtualClock
from aicd.engine.rt import gc_quiet
from aicd.engine.state import EngineState, Pacing
from drivers.base import DriverError


class Loops(EngineState):
    """The engine's time bases (see the module docstring)."""

    # ---- real time ---------------------------------------------------------------------
    def run_realtime(self) -> int:
        """The engine process's loop until shutdown or a signal; always zeroes on exit."""

        def on_signal(signum: int, _frame: Any) -> None:
            self._signal = signum
            self._stop_loop = True
            self.driver.safe_stop()

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        rc = 0
        self.pacing = Pacing.SPARE_TIME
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
            self.pacing = Pacing.AT_ONCE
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
            if self._pending_decision_ns is not None:  # (only SPARE_TIME defers one)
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
            near = te < t_s + period
            while te <= t_s + guard:  # (a plan's edges may follow each other closely)
                spin(te)
                tw = now()
                write(float(sf[K.F_EDGE_OUT]))
                mark_edge(si, sf, tw)
                te = int(si[K.I_EDGE_T])
            if near or te < t_s + period:
                spin(t_s)  # an edge falls in this period: no sleep, no wake-up latency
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
            while te < t_s + period:
                spin(te)
                tw = now()
                write(float(sf[K.F_EDGE_OUT]))
                mark_edge(si, sf, tw)
                te = int(si[K.I_EDGE_T])
            schedule_next(si, t_s, now())
            if ev:
                self._on_event(ev)
                if now() > si[K.I_T_NEXT]:
                    si[K.I_OVERRUN_FLAG] = 1  # our own event work ran past the deadline
            elif self._pending_decision_ns is not None:
                self.run_pending_decision()
                if now() > si[K.I_T_NEXT]:
                    si[K.I_OVERRUN_FLAG] = 1
            elif deferred and now() < si[K.I_T_NEXT] - slack:
                self._events.push(deferred.popleft())
