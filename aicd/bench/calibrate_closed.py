"""The closed-loop experiments of ``aicbench calibrate``: the P-only boundary and ZN PID.

PID (``aicd.control.pid``) at 10 kHz on the plant's spring-free integrator, in virtual time:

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

``VOLTS_FULL_SCALE``: where the source's V/count gains are read (docs/plant.md, "Volts at
the DAC"): effort 1 is 10/5.08 V at the DAC or 10 V at the motor.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from aicd.bench import small_steps as small
from aicd.bench.calibrate_open import SAMPLE_S, Array, Resolution, _load_counts, _motor_counts
from aicd.control.config import DAC_VOLTS_FULL_SCALE
from aicd.control.pid import PID, pid_step
from drivers.sim.plant import Advance, Ecp220Plant, advance_kernel_for
from drivers.sim.presets import Preset, load_preset

VOLTS_FULL_SCALE = {"dac": DAC_VOLTS_FULL_SCALE, "motor": 10.0}


@njit(cache=False)  # callers of the plant kernels: numba would not see their changes
def k_closed_loop(
    advance: Advance,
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
        advance(state, params, dt, u)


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
        advance_kernel_for(plant.params),
        plant.state,
        plant.params,
        pid.kernel_state(),
        pid.kernel_params(),
        r,
        SAMPLE_S,
        y,
        m,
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


def _step_2000(plant: Ecp220Plant, pid: PID) -> Array:
    """The load's record [counts] of a 0 -> 2000 step over 2.0 s (the study's PID cap)."""
    y, _m = closed_loop(plant, pid, 0.0, 2000.0, 2.0)
    return y


def _settles_to_tol7(y: Array) -> float:
    """1.0 if the 0 -> 2000 record ``y`` settles to tol 7 (:func:`small.pid_settled`)."""
    return float(small.pid_settled(y, 2000.0, 7.0, SAMPLE_S, 1.8))


def _zn_single(plant: Ecp220Plant, pid: PID) -> dict[str, float]:
    out: dict[str, float] = {}
    y = _step_2000(plant, pid)
    out["settle"] = settling_time(y, 2000.0, 10.0)
    tail = y[int(0.5 / SAMPLE_S) :]
    amp, period, _n = _oscillation(tail)
    out["amp2000"] = amp
    out["period"] = period * SAMPLE_S
    out["hunts"] = float(np.max(np.abs(2000.0 - tail)) > 2.0)
    out["settled7"] = _settles_to_tol7(y)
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
    preset: Preset,
    seed: int,
    ku: float,
    pu: float,
    vfs: float,
    repeats: int = 3,
    tol7_repeats: int = 6,
) -> dict[str, float]:
    """ZN PID step tests on ``repeats`` seeds (days): the median of each figure; whether
    the record settles to tol 7 on ``tol7_repeats`` seeds (the first ``repeats`` shared):
    ``settled7_fraction`` and ``unsettled7`` = 1 if at most half of them settle. The flag
    is a threshold on a chaotic stick-slip record, so it takes more seeds than the medians.
    """
    keys = ("settle", "amp2000", "period", "amp10", "hunts", "unsettled7", "settled7_fraction")
    if not (math.isfinite(ku) and math.isfinite(pu)):
        return {k: math.nan for k in keys}
    pid = PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)
    runs = [_zn_single(Ecp220Plant(preset, seed=seed + k), pid) for k in range(repeats)]
    tol7 = [r["settled7"] for r in runs]
    for k in range(repeats, tol7_repeats):
        tol7.append(_settles_to_tol7(_step_2000(Ecp220Plant(preset, seed=seed + k), pid)))
    flags = ("hunts", "unsettled7", "settled7_fraction")
    out = {k: float(np.nanmedian([r[k] for r in runs])) for k in keys if k not in flags}
    out["hunts"] = float(np.mean([r["hunts"] for r in runs]) > 0.5)
    out["settled7_fraction"], out["unsettled7"] = small.tol7_verdict(tol7)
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
