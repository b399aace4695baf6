"""``aicbench calibrate``: run the source's lab experiments on the simulated ECP 220.

Every fingerprint of SPEC.md is measured on the model the way a lab would measure it on
the rig, then printed beside the source's value (``aicd/data/fingerprints.yaml``) and the
ratio model/source. Experiments (all in virtual time, 10 kHz sampling where a controller
runs; the plant integrator is ``drivers.sim.plant.plant_advance``):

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
P-only boundary (``ku``, ``pu``)
    PID with Ti = Td = 0 (0 = off), gains in V/count at the volts named by ``--volts``
    (``dac``: the amplifier's input, effort 1 = 10/5.08 V; ``motor``: effort 1 = 10 V).
    From rest, a 200-count step; K is bisected (log scale) between "the motion dies out"
    and "an oscillation of >= 4 counts peak-to-peak is still there after 1.0-1.5 s".
    Pu is the mean period (upward mean crossings) at K = 1.05 Ku.
ZN PID (``pid_*``)
    PID.from_ziegler_nichols(model Ku, model Pu) (the lab's procedure), derivative on
    measurement, anti-windup. Step 0 -> 2000: ``pid_settle_10_s`` = the time y enters
    +-10 counts and then stays inside for 50 ms (the transient is over);
    the limit cycle is read over 0.5-2.0 s: amplitude = half the peak-to-peak of y,
    period = mean time between upward crossings of the window's mean.
    ``pid_cycle_amplitude_10``: the same for the step 2000 -> 10.
belt (``belt_peak_difference_10``)
    The single pulse that moves the load 10 counts from y = 0 (bisection); the fingerprint
    is the peak |motor counts - load counts| (both encoders, load-equivalent) during it.
small steps and Table 4 (``fixed_first_pulse_10``, ``<law>_settle_*``, ``pid_unsettled_*``)
    :mod:`aicd.bench.small_steps` (the laws' learning before the measurement is stated
    there); ``pid_unsettled_2000_tol7`` reads the ZN PID records above.
training map (``ecp220-light``: ``map_p_at_d[d]``)
    The training pulses +-100 ... +-1e6 us applied open loop from rest, displacement
    averaged over ``N_START`` start positions, then the (d, p) pairs interpolated
    linearly onto the d grid with the end segments extrapolated (SPEC, eq. 22-25).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml
from numba import njit

from aicd.bench import small_steps as small
from aicd.bench.common import preset_arg
from aicd.control.fixed_law import fixed_b_from_output_str
from aicd.control.pid import PID, pid_step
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
from drivers.sim.plant import Ecp220Plant, plant_advance, plant_read
from drivers.sim.presets import Preset, load_preset

Array = npt.NDArray[np.float64]

FINGERPRINTS = Path(__file__).resolve().parent.parent / "data" / "fingerprints.yaml"
SAMPLE_S = 1e-4
RAMP_PER_S = 0.25
BREAKAWAY_COUNTS = 2.0
N_START = 8
TWO_PI = 2.0 * math.pi
VOLTS_FULL_SCALE = {"dac": 10.0 / 5.08, "motor": 10.0}
ECP220_NAMES = (
    "breakaway_max_min_ratio",
    "breakaway_at_10",
    "breakaway_at_2000",
    "b_d100",
    "b_d1000",
    "b_dm1000",
    "b_d10000",
    "b_single_2000",
    "ku",
    "pu",
    "pid_settle_10_s",
    "pid_cycle_amplitude_2000",
    "pid_cycle_period_s",
    "pid_cycle_amplitude_10",
    "belt_peak_difference_10",
    *small.NAMES,
)
#: the closed-loop fingerprints (band 0.5-2.0); the count window and the PID flag have
#: their own test (:func:`in_band`); the others are open-loop (0.75-1.33)
CLOSED_LOOP = frozenset((*ECP220_NAMES[8:14], *small.SETTLE_NAMES))
OWN_TEST = frozenset((small.FIRST_PULSE, small.PID_UNSETTLED))
OPEN_LOOP = frozenset(n for n in ECP220_NAMES if n not in CLOSED_LOOP | OWN_TEST)
PARTS = ("breakaway", "pulses", "closed", "belt", "small")
TRAINING_US = (100.0, 1000.0, 1e4, 1e5, 1e6)
MAP_GRID = (-1e5, -1e4, -1e3, -100.0, -10.0, -1.0, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)


def load_fingerprints() -> dict[str, Any]:
    data = yaml.safe_load(FINGERPRINTS.read_text())
    assert isinstance(data, dict)
    return data


# -- kernels ---------------------------------------------------------------------------------


@njit(cache=True)
def _load_counts(state: Array, params: Array) -> float:
    return float(math.floor(state[S_THW] * params[P_LOAD_CPR] / TWO_PI))


@njit(cache=True)
def _motor_counts(state: Array, params: Array) -> float:
    return float(math.floor(state[S_THM] * params[P_MOTOR_CPR] / TWO_PI))


@njit(cache=False)  # callers of plant_advance: numba would not see its changes
def k_breakaway(
    state: Array, params: Array, rate_per_s: float, dt: float, thresh: float, t_max: float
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
        plant_advance(state, params, dt, effort)
        t += dt
        if abs(_load_counts(state, params) - y0) >= thresh:
            plant_read(state, params, out)
            return float(params[P_KT] * (out[2] - half) * amps)
    return math.nan


@njit(cache=False)  # callers of plant_advance: numba would not see its changes
def k_pulse(
    state: Array, params: Array, pulse_s: float, effort: float, t_max: float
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
        plant_advance(state, params, h, effort)
        t += h
        d = abs(_motor_counts(state, params) - _load_counts(state, params))
        if d > peak:
            peak = d
    quiet = 0
    t = 0.0
    while t < t_max:
        plant_advance(state, params, dt, 0.0)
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


@njit(cache=False)  # callers of plant_advance: numba would not see its changes
def k_closed_loop(
    state: Array,
    params: Array,
    pid_state: Array,
    pid_params: Array,
    r: float,
    dt: float,
    y_out: Array,
    m_out: Array,
) -> None:
    """PID at 1/dt: sample y, effort = pid_step(r - y), hold it for dt. Records y and motor."""
    for k in range(y_out.shape[0]):
        y = _load_counts(state, params)
        y_out[k] = y
        m_out[k] = _motor_counts(state, params)
        u = pid_step(pid_state, pid_params, r - y, dt)
        plant_advance(state, params, dt, u)


# -- experiments -------------------------------------------------------------------------------


@dataclass
class Resolution:
    """How finely to run the experiments (the fit and the tests use coarser ones)."""

    n_positions: int = 320
    n_start: int = N_START
    bisect_iters: int = 22
    ku_iters: int = 14
    str_iters: int = 1000
    law_repeats: int = 3  # plant seeds per closed-loop law figure (median)

    @classmethod
    def reduced(cls) -> Resolution:
        return cls(
            n_positions=32, n_start=4, bisect_iters=14, ku_iters=9, str_iters=300, law_repeats=2
        )


def breakaway_torque(plant: Ecp220Plant, y: float) -> float:
    plant.reset(y)
    return float(
        k_breakaway(plant.state, plant.params, RAMP_PER_S, SAMPLE_S, BREAKAWAY_COUNTS, 8.0)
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
        d, pk = k_pulse(plant.state, plant.params, abs(pulse_us) * 1e-6, effort, 2.0)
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
            k_pulse(plant.state, plant.params, min(abs(p_us), 2e6) * 1e-6, effort, 2.0)
        return y() - y0

    return fixed_b_from_output_str(move, errors=errors(), n_iter=res.str_iters, n_last=100).b


def _oscillation(y: Array) -> tuple[float, float, int]:
    """(half peak-to-peak, mean period in samples, number of upward mean crossings)."""
    if y.size == 0:
        return 0.0, math.nan, 0
    amp = 0.5 * float(y.max() - y.min())
    m = float(y.mean())
    above = y > m
    ups = np.nonzero(~above[:-1] & above[1:])[0]
    period = float(np.mean(np.diff(ups))) if ups.size >= 2 else math.nan
    return amp, period, int(ups.size)


def closed_loop(
    plant: Ecp220Plant, pid: PID, y0: float, r: float, seconds: float
) -> tuple[Array, Array]:
    plant.reset(y0)
    pid.reset()
    n = round(seconds / SAMPLE_S)
    y = np.zeros(n)
    m = np.zeros(n)
    k_closed_loop(
        plant.state, plant.params, pid.kernel_state(), pid.kernel_params(), r, SAMPLE_S, y, m
    )
    return y, m


def p_only_oscillates(plant: Ecp220Plant, k: float, vfs: float) -> tuple[bool, float]:
    pid = PID(k, 0.0, 0.0, volts_full_scale=vfs)
    y, _m = closed_loop(plant, pid, 0.0, 200.0, 1.5)
    tail = y[int(1.0 / SAMPLE_S) :]
    amp, period, n_up = _oscillation(tail)
    return (2.0 * amp >= 4.0 and n_up >= 3), period * SAMPLE_S


def stability_boundary(plant: Ecp220Plant, vfs: float, iters: int) -> tuple[float, float]:
    lo, hi = math.log(1e-3), math.log(3.0)
    if p_only_oscillates(plant, math.exp(lo), vfs)[0]:
        return math.nan, math.nan
    if not p_only_oscillates(plant, math.exp(hi), vfs)[0]:
        return math.nan, math.nan
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if p_only_oscillates(plant, math.exp(mid), vfs)[0]:
            hi = mid
        else:
            lo = mid
    ku = math.exp(hi)
    _osc, pu = p_only_oscillates(plant, 1.05 * ku, vfs)
    return ku, pu


def settling_time(y: Array, r: float, tol: float, dwell_s: float = 0.05) -> float:
    """Time (s) at which y enters +-``tol`` of ``r`` and then stays inside for ``dwell_s``.

    The SPEC's "enters and stays within" with a finite dwell: the source's PID reached
    10 counts at 0.149 s *and then* limit-cycled with an amplitude of about 10 counts,
    so one later excursion to 11 counts must not move the end of the transient. NaN if
    it never dwells.
    """
    inside = np.abs(r - y) <= tol
    need = max(1, round(dwell_s / SAMPLE_S))
    run = 0
    for k in range(inside.size):
        run = run + 1 if inside[k] else 0
        if run >= need:
            return (k - need + 1) * SAMPLE_S
    return math.nan


def _zn_single(plant: Ecp220Plant, pid: PID) -> dict[str, float]:
    out: dict[str, float] = {}
    y, _m = closed_loop(plant, pid, 0.0, 2000.0, 2.0)
    out["settle"] = settling_time(y, 2000.0, 10.0)
    tail = y[int(0.5 / SAMPLE_S) :]
    amp, period, _n = _oscillation(tail)
    out["amp2000"] = amp
    out["period"] = period * SAMPLE_S
    out["hunts"] = float(np.max(np.abs(2000.0 - tail)) > 2.0)
    out["settled7"] = float(small.pid_settled(y, 2000.0, 7.0, SAMPLE_S, 1.8))
    y10, _m10 = closed_loop(plant, pid, 2000.0, 10.0, 2.0)
    amp10, _p10, _n10 = _oscillation(y10[int(0.5 / SAMPLE_S) :])
    out["amp10"] = amp10
    return out


def study_zn_boundary(
    preset: str | Preset, seed: int = 1, volts: str = "dac"
) -> tuple[float, float, float]:
    """(Ku [V/count], Pu [s], volts_full_scale [V]) of the P-only search on the model.

    For ``PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)`` in the study; the
    gains are in the volts the calibration settled on (DAC volts, docs/plant.md).
    """
    pre = load_preset(preset) if isinstance(preset, str) else preset
    vfs = VOLTS_FULL_SCALE[volts]
    ku, pu = stability_boundary(Ecp220Plant(pre, seed=seed), vfs, Resolution().ku_iters)
    return ku, pu, vfs


def zn_pid_metrics(
    preset: Preset, seed: int, ku: float, pu: float, vfs: float, repeats: int = 3
) -> dict[str, float]:
    """ZN PID step tests, repeated on ``repeats`` seeds (days); the median of each figure."""
    keys = ("settle", "amp2000", "period", "amp10", "hunts", "unsettled7")
    if not (math.isfinite(ku) and math.isfinite(pu)):
        return {k: math.nan for k in keys}
    pid = PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)
    runs = [_zn_single(Ecp220Plant(preset, seed=seed + k), pid) for k in range(repeats)]
    flags = ("hunts", "unsettled7")
    out = {k: float(np.nanmedian([r[k] for r in runs])) for k in keys if k not in flags}
    out["hunts"] = float(np.mean([r["hunts"] for r in runs]) > 0.5)
    out["unsettled7"] = float(np.mean([r["settled7"] for r in runs]) <= 0.5)
    return out


def source_gains_evidence(preset: Preset, seed: int = 1) -> dict[str, dict[str, float]]:
    """The source's own PID gains (K 0.024 V/count, Ti 0.014 s, Td 0.0038 s) on the model,
    read as DAC volts and as motor volts: which reading reproduces the rig's hunting?"""
    out: dict[str, dict[str, float]] = {}
    for volts, vfs in VOLTS_FULL_SCALE.items():
        pid = PID(0.024, 0.014, 0.0038, volts_full_scale=vfs)
        runs = [_zn_single(Ecp220Plant(preset, seed=seed + k), pid) for k in range(3)]
        out[volts] = {
            k: float(np.nanmedian([r[k] for r in runs])) for k in ("settle", "amp2000", "period")
        }
        out[volts]["hunts"] = float(np.mean([r["hunts"] for r in runs]))
    return out


def belt_peak(plant: Ecp220Plant, res: Resolution) -> float:
    p = pulse_for(plant, 10.0, [0.0], res.bisect_iters)
    _d, pk = mean_displacement(plant, p, [0.0])
    return pk


def measure_ecp220(
    preset: Preset,
    seed: int = 1,
    res: Resolution | None = None,
    volts: str = "dac",
    parts: tuple[str, ...] = PARTS,
) -> dict[str, float]:
    """Measure the ``ecp220`` fingerprints (``parts`` selects groups, for the fit)."""
    res = res or Resolution()
    plant = Ecp220Plant(preset, seed=seed)
    vfs = VOLTS_FULL_SCALE[volts]
    m: dict[str, float] = {}
    if "breakaway" in parts:
        prof = breakaway_profile(plant, res.n_positions)
        m["breakaway_max_min_ratio"] = float(np.max(prof) / np.min(prof))
        m["breakaway_peaks"] = float(count_peaks(prof))
        m["breakaway_at_10"] = breakaway_torque(plant, 10.0)
        m["breakaway_at_2000"] = breakaway_torque(plant, 2000.0)
    if "pulses" in parts:
        m["b_d100"] = b_learned(plant, 100.0, res)
        m["b_d1000"] = b_learned(plant, 1000.0, res)
        m["b_dm1000"] = b_learned(plant, -1000.0, res)
        m["b_d10000"] = b_learned(plant, 10000.0, res)
        m["b_single_2000"] = b_single(plant, res)
    if "closed" in parts:
        ku, pu = stability_boundary(plant, vfs, res.ku_iters)
        m["ku"] = ku
        m["pu"] = pu
        z = zn_pid_metrics(preset, seed, ku, pu, vfs)
        m["pid_settle_10_s"] = z["settle"]
        m["pid_cycle_amplitude_2000"] = z["amp2000"]
        m["pid_cycle_period_s"] = z["period"]
        m["pid_cycle_amplitude_10"] = z["amp10"]
        m["pid_hunts"] = z["hunts"]
        m[small.PID_UNSETTLED] = z["unsettled7"]
    if "belt" in parts:
        m["belt_peak_difference_10"] = belt_peak(plant, res)
    if "small" in parts:
        starts = start_positions(plant, res.n_start)
        m[small.FIRST_PULSE] = mean_displacement(plant, small.first_pulse_us(), starts)[0]
        m.update(small.law_settle_times(preset, seed, res.law_repeats))
    return m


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


def fingerprint_table(name: str, model: dict[str, float]) -> list[dict[str, Any]]:
    fp = load_fingerprints()
    rows: list[dict[str, Any]] = []
    if name == "ecp220-light":
        src = fp["ecp220-light"]["map_p_at_d"]
        for g in MAP_GRID:
            key = f"map_p_at_d[{int(g)}]"
            s = float(src[int(g)])
            v = model[key]
            rows.append({"name": key, "model": v, "source": s, "ratio": v / s})
        return rows
    src = fp[name if name in fp else "ecp220"]
    for key in ECP220_NAMES:
        if key not in model:  # a part not measured (--parts)
            continue
        s = float(src[key])
        v = float(model[key])
        rows.append({"name": key, "model": v, "source": s, "ratio": v / s, "band": band(key)})
    return rows


def band(name: str) -> str:
    if name == small.FIRST_PULSE:
        return "counts 3..17"
    if name == small.PID_UNSETTLED:
        return "== 1"
    return "0.5-2.0" if name in CLOSED_LOOP else "0.75-1.33"


def in_band(row: dict[str, Any]) -> bool:
    name = str(row["name"])
    if name == small.FIRST_PULSE:
        return small.first_pulse_in_window(float(row["model"]))
    if name == small.PID_UNSETTLED:
        return float(row["model"]) == 1.0
    r = float(row["ratio"])
    if not math.isfinite(r):
        return False
    if name in OPEN_LOOP or name.startswith("map_p_at_d"):
        return 0.75 <= r <= 1.33
    return 0.5 <= r <= 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset", default="ecp220", type=preset_arg, help="preset name or YAML path"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--volts",
        choices=sorted(VOLTS_FULL_SCALE),
        default="dac",
        help="where the source's V/count gains are measured (default: dac, see docs/plant.md)",
    )
    parser.add_argument("--reduced", action="store_true", help="coarse, fast resolution")
    parser.add_argument(
        "--parts",
        default=",".join(PARTS),
        help=f"ecp220: comma list of experiment groups among {','.join(PARTS)} (default all)",
    )
    parser.add_argument(
        "--small-step-sensitivity",
        action="store_true",
        help="only: mean displacement of ~10..1e4-count pulses with one parameter changed"
        " at a time (aicd.bench.small_steps.SENSITIVITY)",
    )
    parser.add_argument(
        "--units-evidence",
        action="store_true",
        help="also run the source's literal PID gains under both readings of its volts",
    )


def _sensitivity(preset: Preset, seed: int, res: Resolution, as_json: bool) -> int:
    base = preset.model_dump(mode="json")
    rows = []
    for label, section, key, x in small.SENSITIVITY:
        var = small.sensitivity_variant(base, section, key, x)
        plant = Ecp220Plant(var, seed=seed)
        starts = start_positions(plant, res.n_start)
        ds = [mean_displacement(plant, p, starts)[0] for p in small.SENSITIVITY_PULSES_US]
        rows.append({"variant": label, "displacement_counts": ds})
        if not as_json:
            print(f"{label:36s} " + "  ".join(f"{d:9.1f}" for d in ds), flush=True)
    if as_json:
        print(json.dumps({"pulses_us": small.SENSITIVITY_PULSES_US, "rows": rows}))
    return 0


def run(args: argparse.Namespace) -> int:
    parts = tuple(x.strip() for x in str(args.parts).split(",") if x.strip())
    bad = [x for x in parts if x not in PARTS]
    if bad or not parts:
        raise SystemExit(f"aicbench calibrate: --parts {bad or parts}: expected some of {PARTS}")
    preset = load_preset(args.preset)
    res = Resolution.reduced() if args.reduced else Resolution()
    if args.small_step_sensitivity:
        return _sensitivity(preset, args.seed, res, args.json)
    light = preset.name == "ecp220-light"
    if light:
        model = measure_light(preset, args.seed, res)
    else:
        model = measure_ecp220(preset, args.seed, res, args.volts, parts)
    rows = fingerprint_table(preset.name, model)
    doc: dict[str, Any] = {"preset": preset.name, "fingerprints": rows}
    if not light:
        doc["volts"] = args.volts
        if "closed" in parts:
            doc["pid_hunts"] = bool(model["pid_hunts"] == 1.0)
        if "breakaway" in parts:
            doc["breakaway_peaks_per_rev"] = int(model["breakaway_peaks"])
        if args.units_evidence:
            doc["source_gains"] = source_gains_evidence(preset, args.seed)
    hunts = light or "closed" not in parts or doc["pid_hunts"]
    doc["all_in_band"] = all(in_band(r) for r in rows) and hunts
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        for r in rows:
            flag = "ok " if in_band(r) else "OUT"
            print(
                f"{flag} {r['name']:28s} model {r['model']:<12.5g} source {r['source']:<12.5g}"
                f" ratio {r['ratio']:.3f}  band {r.get('band', '0.75-1.33')}"
            )
        if "pid_hunts" in doc:
            print(f"ZN PID hunts: {doc['pid_hunts']}  (volts at the {args.volts})")
            for volts, ev in doc.get("source_gains", {}).items():
                print(f"source gains as {volts} volts: {ev}")
    return 0
