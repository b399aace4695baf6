"""``aicbench sim-speed``: the compiled plant against scipy's solve_ivp, same second, same run.

Workload: one simulated second of the ``ecp220`` plant (friction noise off, so both
integrators see the same deterministic equations) sampled at 10 kHz like the engine:
each 100 us sample reads the sensors (``plant_read``) and advances (``plant_advance``);
the input is a train of +-Vsat pulses (3.2, 7.7, 12.3, ... ms, ends off the sample grid,
alternating sign, one every 100 ms) with 0 V in between, so the second contains
acceleration, dynamic braking, stick, pre-sliding and break-away.

``realtime_factor`` = simulated seconds / wall seconds for the compiled kernel (best of 10
after a warm-up, one core). ``reference_realtime_factor``: ``scipy.integrate.solve_ivp``
(LSODA, rtol 1e-6, atol 1e-9, which switches to BDF on the stiff bristles) integrating
the *same* continuous equations (the LuGre ODE for z instead of its exact update)
piecewise over the same constant-input segments, with the reads taken from its dense
output. ``ratio`` = realtime_factor / reference_realtime_factor.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy.integrate import solve_ivp

from aicd.bench.common import preset_arg
from drivers.sim import layout as pl
from drivers.sim.plant import Ecp220Plant, effort_to_motor_volts, plant_advance, plant_read

Array = npt.NDArray[np.float64]
SAMPLE_S = 1e-4


def segments(seconds: float = 1.0) -> Array:
    """(duration_s, effort, read_after) rows covering ``seconds``: 10 kHz grid + pulse ends."""
    rows: list[tuple[float, float, float]] = []
    n = round(seconds / SAMPLE_S)
    pulses = {}
    for k in range(round(seconds / 0.1)):
        start = k * 0.1 + 0.01
        length = 3.2e-3 + 4.55e-3 * k
        pulses[k] = (start, start + length, 1.0 if k % 2 == 0 else -1.0)

    def effort_at(t: float) -> float:
        for a, b, e in pulses.values():
            if a <= t < b:
                return e
        return 0.0

    edges = sorted({b for _a, b, _e in pulses.values()} | {a for a, _b, _e in pulses.values()})
    for i in range(n):
        t0, t1 = i * SAMPLE_S, (i + 1) * SAMPLE_S
        cuts = [t0] + [t for t in edges if t0 < t < t1 - 1e-12] + [t1]
        for j in range(len(cuts) - 1):
            a, b = cuts[j], cuts[j + 1]
            rows.append((b - a, effort_at(0.5 * (a + b)), 1.0 if j == len(cuts) - 2 else 0.0))
    return np.array(rows)


@njit(cache=False)  # callers of plant_advance: numba would not see its changes
def run_segments(state: Array, params: Array, segs: Array, reads: Array) -> int:
    out = np.zeros(3)
    k = 0
    for i in range(segs.shape[0]):
        plant_read(state, params, out)
        plant_advance(state, params, segs[i, 0], segs[i, 1])
        if segs[i, 2] != 0.0:
            reads[k] = out[0]
            k += 1
    return k


def _rhs_factory(params: Array, v: float) -> Any:
    p = params
    tab = p[pl.P_TAB0 : pl.P_TAB0 + pl.TAB_N + 1]
    n_tab = pl.TAB_N

    def g(w: float, tc: float, ts: float, ws: float, neg: float) -> float:
        q = w / ws
        out = tc + (ts - tc) * math.exp(-q * q)
        return out * neg if w < 0 else out

    def rhs(_t: float, y: Array) -> list[float]:
        thm, wm, thw, ww, i, zm, zw = y
        u = thw * n_tab / (2 * math.pi)
        fl = math.floor(u)
        k = int(fl % n_tab)
        f = tab[k] + (u - fl) * (tab[k + 1] - tab[k])
        gm = g(wm, p[pl.P_M_TC], p[pl.P_M_TS], p[pl.P_M_WS], p[pl.P_M_NEG])
        gw = g(ww, p[pl.P_W_TC], p[pl.P_W_TS], p[pl.P_W_WS], p[pl.P_W_NEG]) * f
        dzm = wm - p[pl.P_M_S0] * abs(wm) / gm * zm
        dzw = ww - p[pl.P_W_S0] * abs(ww) / gw * zw
        fm = p[pl.P_M_S0] * zm + p[pl.P_M_S1] * dzm + p[pl.P_M_S2] * wm
        fw = p[pl.P_W_S0] * zw + p[pl.P_W_S1] * dzw + p[pl.P_W_S2] * ww
        stretch = p[pl.P_RW] * thw - p[pl.P_RM] * thm
        rate = p[pl.P_RW] * ww - p[pl.P_RM] * wm
        tension = 2 * p[pl.P_KB] * stretch + 2 * p[pl.P_CB] * rate
        di = (v - p[pl.P_R] * i - p[pl.P_KE] * wm) / p[pl.P_L]
        dwm = (p[pl.P_KT] * i - fm + p[pl.P_RM] * tension) / p[pl.P_JM]
        dww = (-fw - p[pl.P_RW] * tension) / p[pl.P_JW]
        return [wm, dwm, ww, dww, di, dzm, dzw]

    return rhs


def reference(plant: Ecp220Plant, segs: Array) -> tuple[float, Array]:
    """solve_ivp over the constant-input pieces of ``segs``; (wall s, final state)."""
    s = plant.state
    y = np.array([s[pl.S_THM], s[pl.S_WM], s[pl.S_THW], s[pl.S_WW], s[pl.S_I], 0.0, 0.0])
    # merge consecutive segments of equal effort (the reference may take long steps)
    pieces: list[tuple[float, float]] = []
    for dur, eff, _r in segs:
        if pieces and pieces[-1][1] == eff:
            pieces[-1] = (pieces[-1][0] + dur, eff)
        else:
            pieces.append((dur, eff))
    t = 0.0
    t0 = time.perf_counter()
    for dur, eff in pieces:
        v = effort_to_motor_volts(plant.params, eff)
        sol = solve_ivp(
            _rhs_factory(plant.params, v),
            (t, t + dur),
            y,
            method="LSODA",
            rtol=1e-6,
            atol=1e-9,
            dense_output=True,
        )
        y = sol.y[:, -1]
        t += dur
    return time.perf_counter() - t0, y


def measure(preset: str = "ecp220", seconds: float = 1.0, repeats: int = 10) -> dict[str, Any]:
    plant = Ecp220Plant(preset, seed=1)
    plant.params[pl.P_NOISE_STD] = 0.0
    segs = segments(seconds)
    reads = np.zeros(segs.shape[0])
    run_segments(plant.state, plant.params, segs[:10], reads)  # compile / warm up
    best = math.inf
    for _ in range(repeats):
        plant.reset(0.0)
        t0 = time.perf_counter()
        run_segments(plant.state, plant.params, segs, reads)
        best = min(best, time.perf_counter() - t0)
    final = plant.load_counts()
    plant.reset(0.0)
    ref_wall, yref = reference(plant, segs)
    ref_counts = float(yref[2] * plant.params[pl.P_LOAD_CPR] / (2 * math.pi))
    rtf = seconds / best
    ref_rtf = seconds / ref_wall
    return {
        "realtime_factor": rtf,
        "reference_realtime_factor": ref_rtf,
        "ratio": rtf / ref_rtf,
        "simulated_s": seconds,
        "wall_s": best,
        "reference_wall_s": ref_wall,
        "final_load_counts": final,
        "reference_final_load_counts": ref_counts,
        "max_step_s": float(plant.params[pl.P_HMAX]),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores,"
        f" {_cpu_model()}",
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", type=preset_arg)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    res = measure(args.preset, args.seconds)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        for k, v in res.items():
            print(f"{k:28s} {v}")
    return 0
