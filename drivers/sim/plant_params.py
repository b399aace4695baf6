"""The simulated ECP 220's parameter array from a preset: ``build_params(preset, seed)``.

Every cell is a preset value in SI units (drivers/sim/layout.py names them), except:
    P_DAC_LSB  = 2 * dac_range_v / 2^dac_bits              V per DAC code
    P_DAC_FS   = ceil(Vsat / (|Av| P_DAC_LSB))             DAC codes for effort 1
    P_ADC_LSB  = 2 * adc_range_v / 2^adc_bits              V per ADC code
    P_NOISE_RHO = exp(-noise_dt / noise_tau_s)             AR(1) coefficient of n(t)
    table      f(th_w) on TAB_N points over one load revolution (the position factor:
               two peaks plus a seeded smooth texture), the last entry repeating the first
and the friction levels scaled as the preset says. Pure numpy, run once per plant; the
kernels that read the array are in drivers/sim/plant.py.
"""

from __future__ import annotations

import math

import numpy as np

from drivers.sim.layout import (
    LCG_M,
    N_PARAMS,
    P_ADC_HALF,
    P_ADC_LSB,
    P_AMP_HOLD,
    P_AMP_K0,
    P_AV,
    P_CB,
    P_COUNTER_MOD,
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
    P_LOAD_CPR,
    P_M_NEG,
    P_M_S0,
    P_M_S1,
    P_M_S2,
    P_M_TC,
    P_M_TS,
    P_M_WS,
    P_MOTOR_CPR,
    P_NOISE_DT,
    P_NOISE_RHO,
    P_NOISE_STD,
    P_R,
    P_RM,
    P_RSENSE,
    P_RW,
    P_SPRING_K,
    P_SPRING_TH0,
    P_TAB0,
    P_TAB_N,
    P_VSAT,
    P_W_NEG,
    P_W_S0,
    P_W_S1,
    P_W_S2,
    P_W_TC,
    P_W_TS,
    P_W_WS,
    TAB_N,
    TWO_PI,
)
from drivers.sim.presets import Preset


def _texture(rng: np.random.Generator, bins: int, std: float) -> np.ndarray:
    """Smooth periodic random relative texture on TAB_N points, zero mean, std ``std``."""
    if std <= 0.0:
        return np.zeros(TAB_N)
    n_harm = max(1, bins // 2)
    k = np.arange(3, 3 + n_harm)
    amp = rng.standard_normal(n_harm) / k
    ph = rng.uniform(0.0, TWO_PI, n_harm)
    th = np.arange(TAB_N) * (TWO_PI / TAB_N)
    tex = (amp[:, None] * np.cos(k[:, None] * th[None, :] + ph[:, None])).sum(axis=0)
    s = float(tex.std())
    return np.asarray(tex * (std / s) if s > 0 else tex)


def build_params(preset: Preset, seed: int) -> np.ndarray:
    """The kernel parameter array for ``preset`` with the run-to-run draws of ``seed``."""
    rng = np.random.default_rng(seed)
    p = np.zeros(N_PARAMS)
    mo, amp, cv, en, belt = (
        preset.motor,
        preset.amplifier,
        preset.converters,
        preset.encoders,
        preset.belt,
    )
    p[P_KT] = mo.kt_nm_per_a
    p[P_KE] = mo.ke_v_s_per_rad
    p[P_R] = mo.r_ohm
    p[P_L] = mo.l_h
    p[P_JM] = mo.jm_kgm2
    p[P_JW] = preset.jw_kgm2
    p[P_RM] = belt.rm_m
    p[P_RW] = belt.rw_m
    p[P_KB] = belt.kb_n_per_m
    p[P_CB] = belt.cb_n_s_per_m
    p[P_AV] = amp.gain_v_per_v
    p[P_VSAT] = amp.vsat_v
    p[P_AMP_K0] = amp.zero_command_current_gain_v_per_a
    p[P_AMP_HOLD] = 1.0 if amp.hold_after_cut else 0.0
    dac_lsb = 2.0 * cv.dac_range_v / 2**cv.dac_bits
    p[P_DAC_LSB] = dac_lsb
    p[P_DAC_FS] = math.ceil(amp.vsat_v / (abs(amp.gain_v_per_v) * dac_lsb) - 1e-9)
    p[P_DAC_HALF] = 2 ** (cv.dac_bits - 1)
    p[P_ADC_LSB] = 2.0 * cv.adc_range_v / 2**cv.adc_bits
    p[P_ADC_HALF] = 2 ** (cv.adc_bits - 1)
    p[P_RSENSE] = cv.r_sense_ohm
    p[P_LOAD_CPR] = en.load_counts_per_rev
    p[P_MOTOR_CPR] = en.motor_counts_per_rev
    p[P_COUNTER_MOD] = 2**en.counter_bits
    # belt pre-tension loads the motor bearings: motor friction scales with it (seeded)
    tension_rel = belt.pretension_std * float(rng.standard_normal())
    mscale = max(0.2, 1.0 + belt.pretension_friction_gain * tension_rel)
    mf = preset.motor_friction
    p[P_M_TC] = mf.tc_nm * mscale
    p[P_M_TS] = mf.ts_nm * mscale
    p[P_M_WS] = mf.ws_rad_per_s
    p[P_M_S0] = mf.sigma0_nm_per_rad
    p[P_M_S1] = mf.sigma1_nm_s_per_rad
    p[P_M_S2] = mf.sigma2_nm_s_per_rad
    p[P_M_NEG] = mf.negative_scale
    lf = preset.load_friction
    p[P_W_TC] = lf.tc_nm
    p[P_W_TS] = lf.ts_nm
    p[P_W_WS] = lf.ws_rad_per_s
    p[P_W_S0] = lf.sigma0_nm_per_rad
    p[P_W_S1] = lf.sigma1_nm_s_per_rad
    p[P_W_S2] = lf.sigma2_nm_s_per_rad
    p[P_W_NEG] = lf.negative_scale
    p[P_NOISE_STD] = lf.noise_std
    noise_dt = min(1e-3, lf.noise_tau_s / 4.0)
    p[P_NOISE_DT] = noise_dt
    p[P_NOISE_RHO] = math.exp(-noise_dt / lf.noise_tau_s)
    p[P_SPRING_K] = preset.load_spring.k_nm_per_rad
    p[P_SPRING_TH0] = preset.load_spring.rest_counts * TWO_PI / en.load_counts_per_rev
    p[P_HMAX] = preset.integrator.max_step_s
    p[P_TAB_N] = TAB_N
    th = np.arange(TAB_N) * (TWO_PI / TAB_N)
    prof = 1.0 + lf.a1 * np.cos(th - lf.phi1_rad) + lf.a2 * np.cos(2.0 * th - lf.phi2_rad)
    tab = prof * (1.0 + _texture(rng, lf.texture_bins, lf.texture_std))
    p[P_TAB0 : P_TAB0 + TAB_N] = tab
    p[P_TAB0 + TAB_N] = tab[0]
    return p


def _lcg_seed(seed: int) -> float:
    rng = np.random.default_rng([seed, 0x5EED])
    return float(rng.integers(1, int(LCG_M) - 1))
