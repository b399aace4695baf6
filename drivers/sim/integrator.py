"""The integrator of the simulated ECP 220 (model: drivers/sim/plant.py), numba kernels.

Integration: ``plant_advance(state, params, duration_s, effort)`` splits ``duration_s``
into n = ceil(duration_s / max_step_s) equal substeps h <= max_step_s (so any duration,
sub-sample or not, ends exactly on its boundary). Each substep, with the velocities at its
start: (1) current exactly for frozen w_m: i' = i_ss + (i - i_ss) exp(-h R/L),
i_ss = (v - Ke w_m)/R; (2) both bristle states exactly (lugre_update); (3) semi-implicit
Euler for the two inertias: w' = w + h * torque / J, th' = th + h * w'. At code 0 with
k0 > 0 the winding sees v = -k0 i: while |k0 i| < Vsat, exactly
i' = i_ss + (i - i_ss) exp(-h (R + k0)/L), i_ss = -Ke w_m/(R + k0); beyond, v = -sgn(i) Vsat
frozen over the substep (the step above).
With ``hold_after_cut`` (P_AMP_HOLD) a pulse sets S_CUT = sgn(v); at code 0 the k0 loop
runs while S_CUT != 0 and ends (S_CUT = 0) at the substep where i * S_CUT <= 0 first; from
then on the winding sees v = 0 (dynamic braking: i_ss = -Ke w_m / R), as with k0 = 0.
The spring's torque -k_s (th_w - th_s) joins the load's update in (3), at the substep's start
position. Four compiled integrators (:func:`advance_kernel_for` picks one per parameter
array): :data:`plant_advance` (neither spring nor hold: the kernel the presets were first
fitted on), :data:`plant_advance_sprung`, :data:`plant_advance_hold` and
:data:`plant_advance_sprung_hold`; the options' lines are compiled only into the kernels
that have them.
Kernels allocate nothing and are compiled without numba's runtime (:func:`aicd.jit.kernel`: no
reference counting at calls with array arguments). ``plant_advance`` allows the compiler
to reassociate sums and ignore the sign of zero (``reassoc``, ``nsz``; 13 % faster): the
model is the same, results differ from strict IEEE order in the last bits.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import cast

import numpy as np
from numba import njit

from aicd.jit import kernel
from drivers.sim.layout import (
    LCG_A,
    LCG_M,
    P_AMP_HOLD,
    P_AMP_K0,
    P_AV,
    P_CB,
    P_DAC_FS,
    P_DAC_HALF,
    P_DAC_LSB,
    P_HMAX,
    P_JM,
    P_JW,
    P_KB,
    P_KE,
    P_KT,
    P_L,
    P_M_NEG,
    P_M_S0,
    P_M_S1,
    P_M_S2,
    P_M_TC,
    P_M_TS,
    P_M_WS,
    P_NOISE_DT,
    P_NOISE_RHO,
    P_NOISE_STD,
    P_R,
    P_RM,
    P_RW,
    P_SPRING_K,
    P_SPRING_TH0,
    P_TAB0,
    P_VSAT,
    P_W_NEG,
    P_W_S0,
    P_W_S1,
    P_W_S2,
    P_W_TC,
    P_W_TS,
    P_W_WS,
    S_CUT,
    S_I,
    S_NOISE,
    S_NOISE_T,
    S_RNG,
    S_T,
    S_THM,
    S_THW,
    S_V,
    S_WM,
    S_WW,
    S_ZM,
    S_ZW,
    TAB_N,
    TAB_OFFSET,
    TWO_PI,
)
from drivers.sim.lugre import lugre_update, stribeck


@njit(cache=True, inline="always")
def _lcg_uniform(state: np.ndarray) -> float:
    x = (LCG_A * state[S_RNG]) % LCG_M
    state[S_RNG] = x
    return float(x / LCG_M)


@njit(cache=True, inline="always")
def _position_factor(params: np.ndarray, th_w: float) -> float:
    # offset by 2^20 bins (1024 revolutions, beyond the 24-bit counter's +-524) so that
    # int() truncation is the floor; TAB_N is a power of two, so & is the modulo
    u = th_w * (TAB_N / TWO_PI) + TAB_OFFSET
    kk = int(u)
    frac = u - kk
    k = kk & (TAB_N - 1)
    a = params[P_TAB0 + k]
    return float(a + frac * (params[P_TAB0 + k + 1] - a))


@kernel()
def effort_to_motor_volts(params: np.ndarray, effort: float) -> float:
    """Motor terminal voltage for ``effort`` through the 12-bit DAC and the amplifier."""
    half = params[P_DAC_HALF]
    c = math.floor(effort * params[P_DAC_FS] + 0.5)
    if c > half - 1.0:
        c = half - 1.0
    elif c < -half:
        c = -half
    v_dac = -c * params[P_DAC_LSB]
    v = params[P_AV] * v_dac
    vsat = params[P_VSAT]
    if v > vsat:
        v = vsat
    elif v < -vsat:
        v = -vsat
    return float(v)


#: ``advance(state, params, duration_s, effort)``
Advance = Callable[[np.ndarray, np.ndarray, float, float], None]
#: the integrator's fastmath flags (module doc)
FASTMATH = {"arcp", "contract", "nsz", "reassoc"}


def _advance_kernel(with_spring: bool, hold_after_cut: bool = False) -> Advance:
    """The integrator, compiled with or without the load's return spring and the
    amplifier's hold after the cut.

    ``with_spring`` and ``hold_after_cut`` are closure constants, so numba prunes their
    lines from the rig's variant: under fastmath any extra term in the loop (even one that
    adds an exact zero) changes how LLVM contracts the load's update, and the presets
    without them must keep their numerics bit for bit.
    """

    def advance(state: np.ndarray, params: np.ndarray, duration_s: float, effort: float) -> None:
        """Advance ``state`` by ``duration_s`` s with constant ``effort`` (-1..1). No allocation."""
        if not duration_s > 0.0:
            return
        v = effort_to_motor_volts(params, effort)
        state[S_V] = v
        hmax = params[P_HMAX]
        nsteps = math.ceil(duration_s / hmax - 1e-9)
        if nsteps < 1:
            nsteps = 1
        h = duration_s / nsteps

        kt = params[P_KT]
        ke = params[P_KE]
        r = params[P_R]
        e_i = math.exp(-h * r / params[P_L])
        inv_r = 1.0 / r
        k0 = params[P_AMP_K0]
        regulate = k0 > 0.0 and v == 0.0  # code 0: the amplifier drives i to zero
        if hold_after_cut:
            cut = state[S_CUT]
            if v != 0.0:  # a pulse: its current is to be cut when it ends
                cut = 1.0 if v > 0.0 else -1.0
            regulate = regulate and cut != 0.0
        e_i0 = math.exp(-h * (r + k0) / params[P_L])
        inv_rk = 1.0 / (r + k0)
        vsat = params[P_VSAT]
        inv_h = 1.0 / h
        inv_jm = 1.0 / params[P_JM]
        inv_jw = 1.0 / params[P_JW]
        rm = params[P_RM]
        rw = params[P_RW]
        kb2 = 2.0 * params[P_KB]
        cb2 = 2.0 * params[P_CB]
        m_tc = params[P_M_TC]
        m_ts = params[P_M_TS]
        m_ws = params[P_M_WS]
        m_s0 = params[P_M_S0]
        m_s1 = params[P_M_S1]
        m_s2 = params[P_M_S2]
        m_neg = params[P_M_NEG]
        w_tc = params[P_W_TC]
        w_ts = params[P_W_TS]
        w_ws = params[P_W_WS]
        w_s0 = params[P_W_S0]
        w_s1 = params[P_W_S1]
        w_s2 = params[P_W_S2]
        w_neg = params[P_W_NEG]
        spring_dw = h * params[P_SPRING_K] / params[P_JW]  # rad/s per rad of spring, per substep
        spring_th0 = params[P_SPRING_TH0]
        noise_std = params[P_NOISE_STD]
        noise_dt = params[P_NOISE_DT]
        rho = params[P_NOISE_RHO]
        noise_gain = math.sqrt(max(0.0, 1.0 - rho * rho)) * noise_std * math.sqrt(12.0)

        thm = state[S_THM]
        wm = state[S_WM]
        thw = state[S_THW]
        ww = state[S_WW]
        cur = state[S_I]
        zm = state[S_ZM]
        zw = state[S_ZW]
        t = state[S_T]
        noise = state[S_NOISE]
        noise_t = state[S_NOISE_T]

        fac = _position_factor(params, thw)
        for _ in range(nsteps):
            if noise_std > 0.0 and t >= noise_t:
                while t >= noise_t:
                    noise = rho * noise + noise_gain * (_lcg_uniform(state) - 0.5)
                    noise_t += noise_dt
            # (1) R-L winding, exact for frozen back-EMF
            if regulate and abs(k0 * cur) < vsat:
                i_ss = -ke * wm * inv_rk
                cur = i_ss + (cur - i_ss) * e_i0
            else:
                vv = v if not regulate else (-vsat if cur > 0.0 else vsat)
                i_ss = (vv - ke * wm) * inv_r
                cur = i_ss + (cur - i_ss) * e_i
            if hold_after_cut:  # noqa: SIM102 (the outer test is pruned at compile time)
                if regulate and cur * cut <= 0.0:  # the pulse's current is gone: 0 V
                    regulate = False
                    cut = 0.0
            tau_a = kt * cur
            # belt differential tension
            stretch = rw * thw - rm * thm
            stretch_rate = rw * ww - rm * wm
            tension = kb2 * stretch + cb2 * stretch_rate
            # (2) friction, bristles exact
            gm = stribeck(wm, m_tc, m_ts, m_ws)
            if wm < 0.0:
                gm *= m_neg
            zm, fm = lugre_update(zm, wm, h, inv_h, gm, m_s0, m_s1, m_s2)
            gw = stribeck(ww, w_tc, w_ts, w_ws) * fac * (1.0 + noise)
            if ww < 0.0:
                gw *= w_neg
            zw, fw = lugre_update(zw, ww, h, inv_h, gw, w_s0, w_s1, w_s2)
            # (3) semi-implicit Euler
            wm = wm + h * (tau_a - fm + rm * tension) * inv_jm
            ww = ww + h * (-fw - rw * tension) * inv_jw
            if with_spring:  # a compile-time constant: the rig's variant has no such line
                ww = ww - spring_dw * (thw - spring_th0)
            thm = thm + h * wm
            # the factor for the next substep, from this substep's start position: off the
            # critical path (it changes by < 1e-3 of a table bin per substep)
            fac = _position_factor(params, thw)
            thw = thw + h * ww
            t += h

        state[S_THM] = thm
        state[S_WM] = wm
        state[S_THW] = thw
        state[S_WW] = ww
        state[S_I] = cur
        state[S_ZM] = zm
        state[S_ZW] = zw
        state[S_T] = t
        state[S_NOISE] = noise
        state[S_NOISE_T] = noise_t
        if hold_after_cut:
            state[S_CUT] = cut

    # a name of its own per variant (numba names its cache files by the qualified name)
    name = (
        "plant_advance" + ("_sprung" if with_spring else "") + ("_hold" if hold_after_cut else "")
    )
    advance.__name__ = advance.__qualname__ = name
    return cast(Advance, kernel(fastmath=FASTMATH)(advance))


#: the integrator of the source's rig (no spring); bit-identical to the kernel before the
#: spring existed
plant_advance = _advance_kernel(False)
#: the same integrator with the load's return spring (``load_spring.k_nm_per_rad > 0``)
plant_advance_sprung = _advance_kernel(True)
#: the two with the amplifier's hold after the cut (``amplifier.hold_after_cut``)
plant_advance_hold = _advance_kernel(False, True)
plant_advance_sprung_hold = _advance_kernel(True, True)


def advance_kernel_for(params: np.ndarray) -> Advance:
    """The integrator for ``params``: with the spring's line only if it has a spring, with
    the amplifier's hold only if it has one.

    Separate kernels, not one with a branch or a dispatcher: either changed how LLVM
    optimised the rig's loop (last-bit changes; a cached dispatcher even differed from a
    fresh one).
    """
    spring = params[P_SPRING_K] > 0.0
    hold = params[P_AMP_HOLD] > 0.0 and params[P_AMP_K0] > 0.0
    if hold:
        return plant_advance_sprung_hold if spring else plant_advance_hold
    return plant_advance_sprung if spring else plant_advance
