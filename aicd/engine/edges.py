# ruff: noqa: F405  (the register names come from the generated aicd.engine.layout)
"""The write side of a sample, as numba kernels: a write or a pulse end was made at
``t_w`` (:func:`mark_write`, :func:`mark_edge`), the next deadline
(:func:`schedule_next`), the 24-bit counter unwrap, and the 100 ns histograms in ``si``
(wake-up lateness, pulse-end edge error). See :mod:`aicd.engine.kernels` for a
sample's order.

``tick`` (kernels.py) takes in :func:`hist_add`'s code: numba's disk cache of a kernel is
keyed on its own file only, so kernels.py's stamp covers this file's text (a change here
makes it stale; ``python -m aicd.engine.registers`` rewrites it).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from aicd.engine.layout import *  # noqa: F403
from aicd.jit import kernel

# kernel cache stamp: 0b270efbf64b

IArray = npt.NDArray[np.int64]
FArray = npt.NDArray[np.float64]

NEVER = 1 << 62

HIST_BIN_NS = 100
LAT_BINS = 50_001  # 0 .. 5 ms in 100 ns bins, last bin = overflow
EDGE_BINS = 10_001  # 0 .. 1 ms in 100 ns bins, last bin = overflow
I_EDGE_HIST = I_LAT_HIST + LAT_BINS
SI_SIZE = I_EDGE_HIST + EDGE_BINS
assert SI_SCALARS <= I_LAT_HIST


@njit(cache=True, inline="always")
def hist_add(si: IArray, base: int, nbins: int, value_ns: int) -> None:
    b = value_ns // HIST_BIN_NS
    if b < 0:
        b = 0
    if b >= nbins:
        b = nbins - 1
    si[base + b] += 1


@kernel()
def mark_write(si: IArray, sf: FArray, t_w: int) -> None:
    """The output ``sf[F_OUT]`` was written at ``t_w``; a starting pulse is timed from here
    (its end is due at ``t_w + |p|`` and writes the hold, ``EDGE_OUT``)."""
    sf[F_OUT_W] = sf[F_OUT]
    si[I_WRITES] += 1
    if si[I_MODE] == M_PULSE and si[I_PULSE_START] < 0:
        si[I_PULSE_START] = t_w
        si[I_ON_T] = t_w
        si[I_EDGE_NOM] = t_w + si[I_PULSE_NS]
        si[I_EDGE_T] = si[I_EDGE_NOM]
        sf[F_EDGE_OUT] = sf[F_HOLD_EFFORT]


@kernel()
def mark_edge(si: IArray, sf: FArray, t_w: int) -> None:
    """The edge due at ``si[I_EDGE_T]`` wrote ``sf[F_EDGE_OUT]`` at ``t_w``.

    An ordinary pulse end (``BRAKE_STAGE`` NONE) or a brake's end (BRAKE) is the event's
    last edge: ``EDGE_ACT = t_w``, nothing more is due. A plan's move end (MOVE) makes
    the brake's start due ``BRAKE_GAP_NS`` later (it will write ``BRAKE_LEVEL``); the
    brake's start (GAP) makes its end due ``BRAKE_NS`` later (it will write the hold).
    Every edge's error ``t_w - EDGE_NOM`` goes into the histogram."""
    err = t_w - si[I_EDGE_NOM]
    out = sf[F_EDGE_OUT]
    sf[F_OUT] = out
    sf[F_OUT_W] = out
    si[I_WRITES] += 1
    si[I_EDGE_COUNT] += 1
    if err > si[I_EDGE_MAX_ERR]:
        si[I_EDGE_MAX_ERR] = err
    hist_add(si, I_EDGE_HIST, EDGE_BINS, err)
    stage = si[I_BRAKE_STAGE]
    if stage != BS_MOVE and stage != BS_GAP:  # the event's last edge
        si[I_EDGE_ACT] = t_w
        si[I_EDGE_T] = NEVER
        si[I_BRAKE_STAGE] = BS_NONE
        return
    if err > si[I_BRAKE_EDGE_ERR]:
        si[I_BRAKE_EDGE_ERR] = err
    if stage == BS_MOVE:
        si[I_MOVE_END] = t_w
        si[I_EDGE_NOM] = t_w + si[I_BRAKE_GAP_NS]
        sf[F_EDGE_OUT] = float(si[I_BRAKE_LEVEL])
        si[I_BRAKE_STAGE] = BS_GAP
    else:  # BS_GAP: the brake started now
        si[I_BRAKE_START] = t_w
        si[I_ON_T] = t_w
        si[I_EDGE_NOM] = t_w + si[I_BRAKE_NS]
        sf[F_EDGE_OUT] = sf[F_HOLD_EFFORT]
        si[I_BRAKE_STAGE] = BS_BRAKE
    si[I_EDGE_T] = si[I_EDGE_NOM]


@kernel()
def schedule_next(si: IArray, t_s: int, now: int) -> None:
    """Next deadline after the sample at ``t_s``; skip (and count) deadlines already past."""
    period = si[I_PERIOD]
    nxt = t_s + period
    if now >= nxt + period:
        n = (now - nxt) // period
        nxt += n * period
        si[I_MISSED] += n
    si[I_T_NEXT] = nxt


@njit(cache=True, inline="always")
def unwrap24(prev_raw: int, raw: int, prev_unwrapped: int) -> int:
    """Unwrap a 24-bit counter: the change is taken in [-2^23, 2^23)."""
    d = (raw - prev_raw) & 0xFFFFFF
    if d >= 0x800000:
        d -= 0x1000000
    return prev_unwrapped + d


def percentile_from_hist(hist: IArray, q: float) -> float:
    """The ``q`` quantile (0..1) of a 100 ns histogram, in µs (upper bin edge)."""
    total = int(hist.sum())
    if total == 0:
        return float("nan")
    c = np.cumsum(hist)
    idx = int(np.searchsorted(c, q * total, side="left"))
    idx = min(idx, len(hist) - 1)
    return (idx + 1) * HIST_BIN_NS / 1000.0


def lateness_hist(si: IArray) -> IArray:
    return si[I_LAT_HIST : I_LAT_HIST + LAT_BINS]


def edge_hist(si: IArray) -> IArray:
    return si[I_EDGE_HIST : I_EDGE_HIST + EDGE_BINS]
