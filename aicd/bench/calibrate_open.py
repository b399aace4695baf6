"""The open-loop experiments of ``aicbench calibrate`` on the simulated ECP 220.

In virtual time on the plant's spring-free integrator (``drivers.sim.plant.plant_advance``:
the source's rig has no spring; :func:`aicd.bench.calibrate.run` refuses a preset with one),
10 kHz sampling where a controller runs:

break-away (``breakaway_*``)
    At N >= 300 load positions evenly over one revolution (plus y = 10 and y = 2000), the
    axis rests (bristles relaxed); the effort is ramped at ``RAMP_PER_S`` (0.25 /s, i.e.
    2.5 V/s at the motor, ~0.08 Nm/s at stall) until the load encoder has moved
    ``BREAKAWAY_COUNTS`` (2) counts; the break-away torque is Kt times the ADC current
    at that sample (motor torque, as the source states it).
learned d/p^2 (``b_d*``) and ``b_single_2000``
    Instead of running AIC for 42 pulses, the pulse that the learning converges to is
    found directly: for each target d, bisection on the pulse length p (full +-Vsat,
    then 0 V) such that the *mean* displacement over ``N_START`` start positions evenly
    spread over a revolution equals d; the fingerprint is d/p^2 (counts/us^2).
    ``b_single_2000``: the source's own procedure, with the project's Yang & Tomizuka
    output-error STR (``aicd.control.fixed_law.fixed_b_from_output_str``, cold start
    b = 1e-7, Kc = 1, lambda1 = 0.95): 1000 pulses on the trajectory r = [2000, 0, ...]
    (reference switched at |e| <= 1 count), b = mean of the last 100 estimates.
belt (``belt_peak_difference_10``)
    The single pulse that moves the load 10 counts from y = 0 (bisection); the fingerprint
    is the peak |motor counts - load counts| (both encoders, load-equivalent) during it.
training map (``ecp220-light``: ``map_p_at_d[d]``)
    The training pulses +-100 ... +-1e6 us applied open loop from rest, displacement
    averaged over ``N_START`` start positions, then the (d, p) pairs interpolated
    linearly onto the d grid with the end segments extrapolated (SPEC, eq. 22-25).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from aicd.bench.calibrate_table import MAP_GRID
from aicd.control.fixed_law import fixed_b_from_output_str
from drivers.sim.layout import (
    P_ADC_HALF,
    P_ADC_LSB,
    P_KT,
    P_LOAD_CPR,
    P_MOTOR_CPR,
    P_RSENSE,
    S_I,
    S_THM,
    S_THW,
    S_WM,
    S_WW,
)
from drivers.sim.plant import Advance, Ecp220Plant, advance_kernel_for, plant_read
from drivers.sim.presets import Preset

Array = npt.NDArray[np.float64]

SAMPLE_S = 1e-4
RAMP_PER_S = 0.25
BREAKAWAY_COUNTS = 2.0
N_START = 8
TWO_PI = 2.0 * math.pi
TRAINING_US = (100.0, 1000.0, 1e4, 1e5, 1e6)


# -- kernels ---------------------------------------------------------------------------------


@njit(cache=True)
def _load_counts(state: Array, params: Array) -> float:
    return float(math.floor(state[S_THW] * params[P_LOAD_CPR] / TWO_PI))


@njit(cache=True)
def _motor_counts(state: Array, params: Array) -> float:
    return float(math.floor(state[S_THM] * params[P_MOTOR_CPR] / TWO_PI))


@njit(cache=False)  # callers of the plant kernels: numba would not see their changes
def k_breakaway(
    advance: Advance,
    state: Array,
    params: Array,
    rate_per_s: float,
    dt: float,
    thresh: float,
    t_max: float,
) -> float:
    """Ramp effort at ``rate_per_s``; Kt x ADC current when the load has moved ``thresh``."""
    out = np.zeros(3)
    y0 = _load_counts(state, params)
    t = 0.0
    amps = params[P_ADC_LSB] / params[P_RSENSE]
    half = params[P_ADC_HALF]
    while t < t_max:
        effort = rate_per_s * t
        if effort > 1.0:
            effort = 1.0
        advance(state, params, dt, effort)
        t += dt
        if abs(_load_counts(state, params) - y0) >= thresh:
            plant_read(state, params, out)
            return float(params[P_KT] * (out[2] - half) * amps)
    return math.nan


@njit(cache=False)  # callers of the plant kernels: numba would not see their changes
def k_pulse(
    advance: Advance, state: Array, params: Array, pulse_s: float, effort: float, t_max: float
) -> tuple[float, float]:
    """Pulse of ``pulse_s`` s at ``effort``, then 0 until at rest (20 ms quiet) or t_max.

    Returns (load displacement in counts, exact; peak |motor - load| counts, encoders).
    """
    cpr = params[P_LOAD_CPR]
    x0 = state[S_THW] * cpr / TWO_PI
    peak = 0.0
    t = 0.0
    dt = 1e-4
    while t < pulse_s - 1e-12:
        h = min(dt, pulse_s - t)
        advance(state, params, h, effort)
        t += h
        d = abs(_motor_counts(state, params) - _load_counts(state, params))
        if d > peak:
            peak = d
    quiet = 0
    t = 0.0
    while t < t_max:
        advance(state, params, dt, 0.0)
        t += dt
        d = abs(_motor_counts(state, params) - _load_counts(state, params))
        if d > peak:
            peak = d
        if abs(state[S_WW]) < 1e-4 and abs(state[S_WM]) < 1e-3 and abs(state[S_I]) < 1e-4:
            quiet += 1
            if quiet >= 200:
                break
        else:
            quiet = 0
    return state[S_THW] * cpr / TWO_PI - x0, peak


# -- experiments -------------------------------------------------------------------------------


@dataclass
class Resolution:
    """How finely to run the experiments (the fit and the tests use coarser ones)."""

    n_positions: int = 320
    n_start: int = N_START
    bisect_iters: int = 22
    ku_iters: int = 14
    str_iters: int = 1000
    law_repeats: int = 5  # plant seeds per closed-loop law figure (median: each is a draw)

    @classmethod
    def reduced(cls) -> Resolution:
        return cls(
            n_positions=32, n_start=4, bisect_iters=14, ku_iters=9, str_iters=300, law_repeats=2
        )


def breakaway_torque(plant: Ecp220Plant, y: float) -> float:
    plant.reset(y)
    return float(
        k_breakaway(
            advance_kernel_for(plant.params),
            plant.state,
            plant.params,
            RAMP_PER_S,
            SAMPLE_S,
            BREAKAWAY_COUNTS,
            8.0,
        )
    )


def breakaway_profile(plant: Ecp220Plant, n_positions: int) -> Array:
    cpr = plant.params[P_LOAD_CPR]
    ys = np.arange(n_positions) * (cpr / n_positions)
    return np.array([breakaway_torque(plant, float(y)) for y in ys])


def count_peaks(profile: Array, smooth: int = 21) -> int:
    """Local maxima of a periodic profile after a circular moving mean of ``smooth``."""
    n = profile.size
    h = smooth // 2
    k = np.ones(smooth) / smooth
    sm = np.convolve(np.r_[profile[-h:], profile, profile[:h]], k, "valid")
    return sum(1 for i in range(n) if sm[i] > sm[i - 1] and sm[i] >= sm[(i + 1) % n])


def start_positions(plant: Ecp220Plant, n: int) -> list[float]:
    cpr = float(plant.params[P_LOAD_CPR])
    return [cpr * (k + 0.25) / n for k in range(n)]


def mean_displacement(
    plant: Ecp220Plant, pulse_us: float, starts: list[float]
) -> tuple[float, float]:
    """Mean load displacement (counts) and mean peak motor-load difference for a pulse."""
    effort = 1.0 if pulse_us > 0 else -1.0
    ds, peaks = [], []
    for y in starts:
        plant.reset(y)
        d, pk = k_pulse(
            advance_kernel_for(plant.params),
            plant.state,
            plant.params,
            abs(pulse_us) * 1e-6,
            effort,
            2.0,
        )
        ds.append(d)
        peaks.append(pk)
    return float(np.mean(ds)), float(np.mean(peaks))


def pulse_for(plant: Ecp220Plant, d: float, starts: list[float], iters: int) -> float:
    """Signed pulse (us) whose mean displacement over ``starts`` is ``d`` (bisection in log p)."""
    sgn = 1.0 if d > 0 else -1.0
    lo, hi = math.log(20.0), math.log(2e6)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        disp, _pk = mean_displacement(plant, sgn * math.exp(mid), starts)
        if abs(disp) < abs(d):
            lo = mid
        else:
            hi = mid
    return sgn * math.exp(0.5 * (lo + hi))


def b_learned(plant: Ecp220Plant, d: float, res: Resolution) -> float:
    p = pulse_for(plant, d, start_positions(plant, res.n_start), res.bisect_iters)
    return d / (p * p)


def b_single(plant: Ecp220Plant, res: Resolution, tol: float = 1.0) -> float:
    """Output-error STR (``aicd.control``) on the trajectory r = [2000, 0, 2000, ...].

    Each iteration is one pulse from where the axis rests, error read from the load
    encoder; the reference switches once |e| <= ``tol`` (or after 30 pulses). b is the
    mean of the last 100 of ``res.str_iters`` estimates (the fixed law's initialisation).
    """
    plant.reset(0.0)
    refs = (2000.0, 0.0)
    state = {"ref": 0, "pulses": 0}

    def y() -> float:
        return float(_load_counts(plant.state, plant.params))

    def errors() -> Iterator[float]:
        while True:
            e = refs[state["ref"]] - y()
            if abs(e) <= tol or state["pulses"] >= 30:
                state["ref"] = 1 - state["ref"]
                state["pulses"] = 0
                e = refs[state["ref"]] - y()
            state["pulses"] += 1
            yield e

    def move(p_us: float) -> float:
        y0 = y()
        if p_us != 0.0:
            effort = 1.0 if p_us > 0 else -1.0
            k_pulse(
                advance_kernel_for(plant.params),
                plant.state,
                plant.params,
                min(abs(p_us), 2e6) * 1e-6,
                effort,
                2.0,
            )
        return y() - y0

    return fixed_b_from_output_str(move, errors=errors(), n_iter=res.str_iters, n_last=100).b


def belt_peak(plant: Ecp220Plant, res: Resolution) -> float:
    p = pulse_for(plant, 10.0, [0.0], res.bisect_iters)
    _d, pk = mean_displacement(plant, p, [0.0])
    return pk


def interpolate_map(
    pairs: list[tuple[float, float]], grid: tuple[float, ...]
) -> dict[float, float]:
    """Linear interpolation of (d, p) pairs onto ``grid``, end segments extrapolated."""
    pts = sorted(pairs)
    ds = np.array([d for d, _p in pts])
    ps = np.array([p for _d, p in pts])
    out: dict[float, float] = {}
    for g in grid:
        j = int(np.searchsorted(ds, g))
        j = min(max(j, 1), len(ds) - 1)
        d0, d1, p0, p1 = ds[j - 1], ds[j], ps[j - 1], ps[j]
        out[g] = float(p0 + (g - d0) * (p1 - p0) / (d1 - d0)) if d1 != d0 else float(p0)
    return out


def measure_light(preset: Preset, seed: int = 1, res: Resolution | None = None) -> dict[str, float]:
    res = res or Resolution()
    plant = Ecp220Plant(preset, seed=seed)
    starts = start_positions(plant, res.n_start)
    pairs = []
    for p in TRAINING_US:
        for sgn in (-1.0, 1.0):
            d, _pk = mean_displacement(plant, sgn * p, starts)
            pairs.append((d, sgn * p))
    mp = interpolate_map(pairs, MAP_GRID)
    out = {f"map_p_at_d[{int(g)}]": v for g, v in mp.items()}
    for d, p in pairs:
        out[f"training_d[{int(p)}]"] = d
    return out
