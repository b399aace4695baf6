"""A prototype two-axis engine loop: one process, one schedule, the real kernels per axis.

Bench-only (``aicbench axes``, see :mod:`aicd.bench.axes` and docs/axis-model.md): it
answers "what does a kernel over an axis dimension cost?" without changing
:mod:`aicd.engine`. Each axis is a real :class:`~aicd.engine.engine.Engine` used only for
its set-up and shut-down (``start()``: driver configured and ACTIVE, limits in the
registers, first reading, IDLE; ``zero_and_close()``: output zero, driver closed) and
for its state arrays ``si``/``sf``/``ring``. The per-sample loop is this module's.

One sample for ``N`` axes, all on the same deadline ``t_s = t_0 + k·T`` (T = 100 µs)::

    for each axis whose pulse end is due by t_s + guard (earliest first):
        spin until t_edge; write 0; mark_edge
    wait until t_s (spin instead if any pulse end falls in this period)
    for each axis k = 0..N-1:                 axis k's lateness includes axes 0..k-1's work
        t_r = now; read; tick(t_r, y, y_m, i)
        if the output changed: write it; mark_write
    for each axis whose pulse end falls before t_s + T (earliest first):
        spin until t_edge; write 0; mark_edge
    schedule_next on every axis (skip and count missed deadlines)
    events: SETTLED / SETTLE_TIMEOUT on axis k -> arm axis k's next pattern pulse
            (starts pulse_lead_samples periods later); FAULT on any axis -> trip every
            axis and write 0 to each (one machine: one axis' fault stops all)

What the real engine does and this loop does not: command polling, JSON events, the
edge-phase placement of pulse starts, the supervisor-death check. The sample ring is
written as in the engine and emptied every 1024 samples (a stand-in for the reader).

``python -m aicd.bench.axes_loop SECONDS WARMUP_S REALTIME`` (axis configs, raw JSON
documents, as a JSON list on stdin) runs the loop in its own process, real time, and
prints one JSON line: ``{"pid", "rt", "cpu_s", "wall_s", "axes": [window, ...]}`` with
each axis' :func:`window_stats` over the measured window (after ``WARMUP_S``).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from aicd.config import LoadedConfig, load_config_text
from aicd.engine import kernels as K
from aicd.engine.channels import Channels, sizes_from_config
from aicd.engine.clock import MonotonicClock, VirtualClock
from aicd.engine.engine import Engine, ListChannel
from aicd.engine.link import build_driver

RING_DRAIN_MASK = 1023  # the ring's tail is moved to its head every 1024 samples


def build_axes(
    configs: Sequence[LoadedConfig], clock: MonotonicClock | VirtualClock
) -> list[Engine]:
    """One started Engine per axis config, all on ``clock`` (no watchdog: no supervisor)."""
    engines: list[Engine] = []
    try:
        for loaded in configs:
            cfg = loaded.config
            eng = Engine(
                cfg,
                build_driver(cfg, loaded.driver_params, clock),
                clock,
                Channels.local(sizes_from_config(cfg.engine)),
                commands=ListChannel(),
                events=ListChannel(),
                fast=False,
                watchdog=False,
            )
            engines.append(eng)
            eng.start()
    except BaseException:
        close_axes(engines)
        raise
    return engines


def close_axes(engines: Sequence[Engine]) -> None:
    """Output zero on every axis, drivers closed (``Engine.zero_and_close`` never raises)."""
    for eng in engines:
        eng.zero_and_close()


def arm_pulse(eng: Engine, p_us: float, arm_t_ns: int) -> None:
    """Make axis ``eng`` start an open-loop pulse of ``p_us`` µs at the first sample at
    or after ``arm_t_ns`` (the kernel's ARMED mode does the rest)."""
    si = eng.si
    si[K.I_ARM_T] = arm_t_ns
    si[K.I_TRAVEL_CUT] = 0
    si[K.I_PULSE_NS] = round(abs(p_us) * 1000.0)
    si[K.I_PULSE_LEVEL] = 1 if p_us > 0 else -1
    si[K.I_PULSES] += 1
    si[K.I_MODE] = K.M_ARMED


class AxesLoop:
    """The loop of the module header over ``engines``, repeating ``pattern_us`` on each."""

    def __init__(
        self,
        engines: Sequence[Engine],
        clock: MonotonicClock | VirtualClock,
        pattern_us: Sequence[float],
        *,
        guard_ns: int,
    ) -> None:
        if not engines:
            raise ValueError("AxesLoop needs at least one axis")
        if not pattern_us or any(p == 0 for p in pattern_us):
            raise ValueError(f"pattern_us must be non-empty and free of zeros, got {pattern_us}")
        periods = {e.period_ns for e in engines}
        if len(periods) != 1:
            raise ValueError(f"every axis needs the same sample period, got {sorted(periods)} ns")
        self.engines = list(engines)
        self.clock = clock
        self.pattern_us = list(pattern_us)
        self.guard_ns = guard_ns
        self.period_ns = periods.pop()
        self.next_pulse = [0] * len(engines)
        #: axis whose fault tripped every axis (-1 = none) and the outputs in force when
        #: the last run() returned, before anything zeroed them
        self.fault_axis = -1
        self.out_at_stop = [0.0] * len(engines)

    def start(self) -> None:
        """Put every axis on one schedule starting two periods from now; arm first pulses."""
        t0 = int(self.clock.now_ns()) + 2 * self.period_ns
        for k, eng in enumerate(self.engines):
            eng.si[K.I_T_NEXT] = t0
            self._arm_next(k, t0)

    def _arm_next(self, k: int, t_s: int) -> None:
        eng = self.engines[k]
        p = self.pattern_us[self.next_pulse[k] % len(self.pattern_us)]
        self.next_pulse[k] += 1
        arm_pulse(eng, p, t_s + eng.ecfg.pulse_lead_samples * self.period_ns)

    def _trip_all(self, k: int) -> None:
        si = self.engines[k].si
        self.fault_axis = k
        code, value = int(si[K.I_FAULT]), int(si[K.I_FAULT_VALUE])
        for eng in self.engines:
            K.trip(eng.si, eng.sf, code, value)
            eng.driver.write_effort(0.0)
            K.mark_write(eng.si, eng.sf, int(self.clock.now_ns()))

    def _edges(self, axes: list[Any], before_ns: int) -> None:
        due = [ax for ax in axes if int(ax[0][K.I_EDGE_T]) <= before_ns]
        due.sort(key=lambda ax: int(ax[0][K.I_EDGE_T]))
        spin, now = self.clock.spin_until, self.clock.now_ns
        for si, sf, _ring, _rd, write in due:
            spin(int(si[K.I_EDGE_T]))
            tw = now()
            write(0.0)
            K.mark_edge(si, sf, tw)

    def run(self, n_samples: int) -> None:
        """``n_samples`` samples of every axis (each its own driver and state)."""
        clock, period, guard = self.clock, self.period_ns, self.guard_ns
        wait, spin, now = clock.wait_until, clock.spin_until, clock.now_ns
        tick, mark_write, schedule_next = K.tick, K.mark_write, K.schedule_next
        dummy = np.zeros(16)
        axes = [(e.si, e.sf, e.ring, e.driver.read, e.driver.write_effort) for e in self.engines]
        head = self.engines[0].si
        for n in range(n_samples):
            t_s = int(head[K.I_T_NEXT])
            first_edge = min(int(ax[0][K.I_EDGE_T]) for ax in axes)
            if first_edge <= t_s + guard:
                self._edges(axes, t_s + guard)
            if first_edge < t_s + period:
                spin(t_s)  # a pulse ends in this period: no sleep, no wake-up latency
            else:
                wait(t_s)
            events: list[tuple[int, int]] = []
            for k, (si, sf, ring, read, write) in enumerate(axes):
                t_r = now()
                rd = read()
                ev = tick(si, sf, ring, dummy, dummy, t_r, rd[0], rd[1], rd[2])
                if sf[K.F_OUT] != sf[K.F_OUT_W]:
                    tw = now()
                    write(float(sf[K.F_OUT]))
                    mark_write(si, sf, tw)
                if ev:
                    events.append((k, ev))
            if min(int(ax[0][K.I_EDGE_T]) for ax in axes) < t_s + period:
                self._edges(axes, t_s + period - 1)
            t_now = now()
            for si, _sf, _ring, _rd, _wr in axes:
                schedule_next(si, t_s, t_now)
                if n & RING_DRAIN_MASK == 0:
                    si[K.I_RING_TAIL] = si[K.I_RING_HEAD]
            for k, ev in events:
                if ev == K.EV_FAULT and self.fault_axis < 0:
                    self._trip_all(k)
                elif ev == K.EV_SETTLED or ev == K.EV_SETTLE_TIMEOUT:
                    self._arm_next(k, t_s)
            if events and now() > head[K.I_T_NEXT]:
                for si, _sf, _ring, _rd, _wr in axes:
                    si[K.I_OVERRUN_FLAG] = 1  # our own event work ran past the deadline
        self.out_at_stop = [float(e.sf[K.F_OUT_W]) for e in self.engines]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far [s] (``/proc/PID/stat``)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def window_stats(before: K.IArray, after: K.IArray) -> dict[str, Any]:
    """One axis over a window, from two copies of its ``si``: lateness percentiles
    (100 ns bins, upper edges, µs; the last bin holds everything from 5 ms), late
    fraction (> 1 period late), missed deadlines, pulses started, the fault the axis is in
    at the end (None: none). ``_hist`` (sparse
    lateness histogram, bin -> count) is for pooling windows."""
    hist = K.lateness_hist(after) - K.lateness_hist(before)
    nz = np.flatnonzero(hist)

    def d(i: int) -> int:
        return int(after[i]) - int(before[i])

    st = stats_from_hist(
        {int(b): int(hist[b]) for b in nz}, d(K.I_LATE_SAMPLES), d(K.I_MISSED), d(K.I_PULSES)
    )
    st["fault"] = K.FAULT_NAMES[int(after[K.I_FAULT])] if int(after[K.I_FAULT]) else None
    return st


def stats_from_hist(sparse: dict[int, int], late: int, missed: int, pulses: int) -> dict[str, Any]:
    """The figures of :func:`window_stats` from a sparse lateness histogram."""
    hist = np.zeros(K.LAT_BINS, dtype=np.int64)
    for b, c in sparse.items():
        hist[b] = c
    samples = int(hist.sum())
    top = max(sparse) if sparse else -1
    return {
        "samples": samples,
        "lateness_us": {
            "p50": K.percentile_from_hist(hist, 0.5),
            "p99": K.percentile_from_hist(hist, 0.99),
            "p999": K.percentile_from_hist(hist, 0.999),
            "max": (top + 1) * K.HIST_BIN_NS / 1000.0 if top >= 0 else float("nan"),
        },
        "late_fraction": late / samples if samples else 0.0,
        "missed": missed,
        "pulses": pulses,
        "_hist": sparse,
        "_late": late,
    }


def child_main(argv: list[str]) -> int:
    """The measured prototype process (see the module header)."""
    from aicd.engine.rt import gc_quiet, setup_realtime

    seconds, warmup_s, realtime = float(argv[0]), float(argv[1]), argv[2] == "1"
    configs = [load_config_text(json.dumps(raw), "<axes>") for raw in json.loads(sys.stdin.read())]
    rcfg = configs[0].config.engine.realtime
    report = setup_realtime(rcfg, realtime=realtime)
    clock = MonotonicClock(rcfg.spin_us)
    engines = build_axes(configs, clock)
    try:
        from aicd.bench.loop import PATTERN_US

        loop = AxesLoop(engines, clock, PATTERN_US, guard_ns=round(rcfg.edge_guard_us * 1000))
        rate = engines[0].ecfg.sample_rate_hz
        with gc_quiet(rcfg.gc_freeze):
            loop.start()
            loop.run(max(1, round(warmup_s * rate)))
            before = [e.si.copy() for e in engines]
            cpu0, t0 = cpu_seconds(os.getpid()), time.monotonic()
            loop.run(max(1, round(seconds * rate)))
            cpu1, t1 = cpu_seconds(os.getpid()), time.monotonic()
        windows = [window_stats(b, e.si) for b, e in zip(before, engines, strict=True)]
    finally:
        close_axes(engines)
    rt = {"sched": report["sched"], "cpu": report["cpu"], "degraded": report["degraded"]}
    out = {"pid": os.getpid(), "rt": rt, "cpu_s": cpu1 - cpu0, "wall_s": t1 - t0, "axes": windows}
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(child_main(sys.argv[1:]))
