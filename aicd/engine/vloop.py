# ruff: noqa: F405  (the register names come from the generated aicd.engine.layout)
"""The compiled virtual-time loop: the engine's per-sample kernels and a compiled plant
in one numba loop, back to Python only at an event.

One sample of the loop (the same order as the real-time loop, with no waiting: the
plant is integrated to each write's time instead)::

    t_s = si[I_T_NEXT]; stop (TIME) at t_stop, (SAMPLES) after max_samples
    while an edge is due at or before t_s: plant to t_edge; effort EDGE_OUT; mark_edge
    plant to t_s; read (raw 24-bit load, motor counters, current code); unwrap
    ev = tick(t_s, y, y_m, i)
    if the output changed: the plant's effort = the output; mark_write(t_s)
    while an edge is due before t_s + T: plant to t_edge; effort EDGE_OUT; mark_edge
                                        (EDGE_OUT: the hold, 0 without one; a plan's
                                         brake start writes the brake's level)
    next deadline t_s + T; return ev if ev != NONE
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

from aicd.engine.kernels import (
    FArray,
    IArray,
    mark_edge,
    mark_write,
    schedule_next,
    tick,
    unwrap24,
)
from aicd.engine.layout import *  # noqa: F403
from aicd.jit import NO_RUNTIME

# kernel cache stamp: 0b270efbf64b

_RUNNERS: dict[tuple[int, int, float, float], Callable[..., int]] = {}


def make_virtual_runner(
    plant_advance: Callable[..., Any],
    plant_read: Callable[..., Any],
    current_scale: tuple[float, float] | None = None,
) -> Callable[..., int]:
    """The compiled virtual-time loop for one plant: ``loop(si, sf, ring, pid_s, pid_p,
    pstate, pparams, rbuf, t_stop, max_samples) -> event``.

    ``plant_advance(state, params, duration_s, effort)`` integrates the plant;
    ``plant_read(state, params, out)`` fills ``out`` with the raw 24-bit load counter,
    the raw 24-bit motor counter and the current code; the current in amperes is
    ``(code - offset) * scale`` with ``current_scale = (offset, scale)`` (None: NaN).
    The plant functions are compile-time constants of the loop (a closure), so the
    loop is compiled once per process and plant (about a second), not cached on disk.
    """
    cur_off, cur_scale = current_scale if current_scale is not None else (0.0, float("nan"))
    key = (id(plant_advance), id(plant_read), cur_off, cur_scale)
    if key in _RUNNERS:
        return _RUNNERS[key]
    advance = plant_advance
    read = plant_read

    def _plant_to(si: IArray, sf: FArray, pstate: FArray, pparams: FArray, t: int) -> None:
        d = t - si[I_PLANT_T]
        if d > 0:
            advance(pstate, pparams, d * 1e-9, sf[F_PLANT_EFFORT])
            si[I_PLANT_T] = t

    plant_to: Any = njit(inline="always")(_plant_to)

    def _loop(
        si: IArray,
        sf: FArray,
        ring: FArray,
        pid_s: FArray,
        pid_p: FArray,
        pstate: FArray,
        pparams: FArray,
        rbuf: FArray,
        t_stop: int,
        max_samples: int,
    ) -> int:
        period = si[I_PERIOD]
        n = 0
        while True:
            t_s = si[I_T_NEXT]
            if t_s >= t_stop:
                return EV_TIME
            if n >= max_samples:
                return EV_SAMPLES
            n += 1
            te = si[I_EDGE_T]
            while te <= t_s:  # (a plan's move end, brake start and brake end may all be due)
                plant_to(si, sf, pstate, pparams, te)
                sf[F_PLANT_EFFORT] = sf[F_EDGE_OUT]
                mark_edge(si, sf, te)
                te = si[I_EDGE_T]
            plant_to(si, sf, pstate, pparams, t_s)
            read(pstate, pparams, rbuf)
            raw_l = np.int64(rbuf[0])
            raw_m = np.int64(rbuf[1])
            # tick adds the position offset; the unwrap continues the driver's own count
            y = unwrap24(si[I_RAW_L], raw_l, si[I_Y] - si[I_POS_OFFSET])  # type: ignore[arg-type]
            ym = unwrap24(si[I_RAW_M], raw_m, si[I_YM])  # type: ignore[arg-type]
            si[I_RAW_L] = raw_l
            si[I_RAW_M] = raw_m
            cur = (float(rbuf[2]) - cur_off) * cur_scale
            ev = tick(si, sf, ring, pid_s, pid_p, t_s, y, ym, cur)
            if sf[F_OUT] != sf[F_OUT_W]:
                sf[F_PLANT_EFFORT] = sf[F_OUT]
                mark_write(si, sf, t_s)
            te = si[I_EDGE_T]
            while te < t_s + period:
                plant_to(si, sf, pstate, pparams, te)
                sf[F_PLANT_EFFORT] = sf[F_EDGE_OUT]
                mark_edge(si, sf, te)
                te = si[I_EDGE_T]
            schedule_next(si, t_s, t_s)
            if ev != EV_NONE:
                return ev

    # without numba's runtime, like every kernel it calls (why: aicd.jit)
    loop: Any = njit(**NO_RUNTIME)(_loop)  # returns the event code as a Python int
    _RUNNERS[key] = loop
    return _RUNNERS[key]
