"""The ECP Model 220 plant (Hakala 2005, chapter 3) as numba kernels on float64 arrays.

Continuous model (SI; motor frame m, load/wheel frame w; n = rw/rm = 4)::

    DAC      code offset c = round(effort * C_fs), clamped to [-2^(b-1), 2^(b-1)-1];
             v_dac = -c * LSB_dac (LSB = 2*5 V / 2^12); the minus sign is the driver's:
             the amplifier inverts, so +effort writes a negative DAC voltage.
             C_fs = ceil(Vsat / (|Av| LSB_dac)) = 807 codes, so effort +1 -> 10.009 V
             before the clamp, i.e. exactly +Vsat at the motor; effort steps are 12.4 mV.
    amp      v = clamp(Av * v_dac, -Vsat, +Vsat)           Av = -5.08 V/V, Vsat = 10 V
             at DAC code 0 (after every pulse) with k0 > 0: v = clamp(-k0 i, +-Vsat),
             the amplifier drives the winding current to zero (k0 =
             zero_command_current_gain_v_per_a; 0 = off: it holds 0 V); with
             hold_after_cut only until the pulse's current first crosses zero, then
             v = 0 (the winding shorted: dynamic braking) until the next pulse
    motor    L di/dt = v - R i - Ke w_m                      (eq. 19)
             tau_a = Kt i                                    (eq. 17)
    belt     s = rw th_w - rm th_m,  T = T1 - T2 = 2 kb s + 2 cb ds/dt   (eq. 12-13)
    motor    Jm dw_m/dt = tau_a - tau_mf + rm T              (eq. 10)
    load     Jw dw_w/dt = -tau_wf - rw T - k_s (th_w - th_s)  (eq. 11, plus a return spring)
             k_s = load_spring.k_nm_per_rad (0 = no spring, the source's rig), relaxed at
             th_s = load_spring.rest_counts * 2pi / cpr_w: a steady load (issue 14)
    friction tau_mf, tau_wf: LuGre (eq. 14-16, drivers.sim.lugre) with
             g_w(v, th_w) = f(th_w) (1 + n(t)) s(v) [x negative_scale if v < 0]
             f: position factor over one load revolution (two peaks + seeded texture),
             tabulated in ``params`` and linearly interpolated;
             n(t): seeded AR(1) friction noise, piecewise constant over noise_dt.
    sensors  load count = floor(th_w * cpr_w / 2pi), motor count = floor(th_m * cpr_m / 2pi)
             (cpr_w, cpr_m: the preset's counts per revolution, encoder.load_counts_per_rev
             and motor_counts_per_rev: 16000 and 4000 on the ECP 220), both as
             counter_bits-bit counter values (count mod 2^bits, 24 on the ECP 220);
             ADC code = clamp(round(i R_sense / LSB_adc) + 2048, 0, 4095) (the 12-bit ADC).


The integration, the four compiled integrators and the DAC mapping are in
drivers/sim/integrator.py (re-exported here); this module has the sensors and the Python
face (:class:`Ecp220Plant`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from aicd.jit import kernel
from drivers.sim.integrator import (
    Advance,
    advance_kernel_for,
    effort_to_motor_volts,
    plant_advance,
    plant_advance_hold,
    plant_advance_sprung,
    plant_advance_sprung_hold,
)
from drivers.sim.layout import (
    N_STATE,
    P_ADC_HALF,
    P_ADC_LSB,
    P_COUNTER_MOD,
    P_JM,
    P_JW,
    P_KB,
    P_L,
    P_LOAD_CPR,
    P_M_S0,
    P_MOTOR_CPR,
    P_RM,
    P_RSENSE,
    P_RW,
    P_SPRING_K,
    P_SPRING_TH0,
    P_W_S0,
    S_I,
    S_NOISE,
    S_RNG,
    S_T,
    S_THM,
    S_THW,
    S_V,
    S_WM,
    S_WW,
    S_ZM,
    S_ZW,
    TWO_PI,
)
from drivers.sim.plant_params import _lcg_seed, build_params
from drivers.sim.presets import Preset, load_preset

__all__ = [
    "Advance",
    "Ecp220Plant",
    "advance_kernel_for",
    "effort_to_motor_volts",
    "load_counts_exact",
    "motor_counts_exact",
    "plant_advance",
    "plant_advance_hold",
    "plant_advance_sprung",
    "plant_advance_sprung_hold",
    "plant_read",
]


@njit(cache=True, inline="always")
def _counter(theta: float, cpr: float, mod: float) -> float:
    c = math.floor(theta * (cpr / TWO_PI))
    return float(c - mod * math.floor(c / mod))


@kernel()
def plant_read(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Sensors: out[0] load 24-bit counter, out[1] motor 24-bit counter, out[2] ADC code."""
    mod = params[P_COUNTER_MOD]
    out[0] = _counter(state[S_THW], params[P_LOAD_CPR], mod)
    out[1] = _counter(state[S_THM], params[P_MOTOR_CPR], mod)
    half = params[P_ADC_HALF]
    code = math.floor(state[S_I] * params[P_RSENSE] / params[P_ADC_LSB] + 0.5) + half
    if code < 0.0:
        code = 0.0
    elif code > 2.0 * half - 1.0:
        code = 2.0 * half - 1.0
    out[2] = code


@kernel()
def load_counts_exact(state: np.ndarray, params: np.ndarray) -> float:
    """Unquantised load position in counts (for experiments; not a sensor)."""
    return float(state[S_THW] * params[P_LOAD_CPR] / TWO_PI)


@kernel()
def motor_counts_exact(state: np.ndarray, params: np.ndarray) -> float:
    """Unquantised motor position in motor-encoder counts (load-equivalent on the ECP 220)."""
    return float(state[S_THM] * params[P_MOTOR_CPR] / TWO_PI)


# -- Python face ---------------------------------------------------------------------------


class Ecp220Plant:
    """The plant in Python: ``advance(duration_s, effort)``, ``read()``, ``state``, ``reset``.

    Deterministic per ``seed``: the seed draws the belt pre-tension (motor friction), the
    load friction texture and the friction-noise sequence.
    """

    def __init__(self, preset_params: Preset | str, seed: int = 0, position_counts: float = 0.0):
        self.preset = (
            load_preset(preset_params) if isinstance(preset_params, str) else preset_params
        )
        self.seed = int(seed)
        self.params = build_params(self.preset, self.seed)
        self.state = np.zeros(N_STATE)
        self._out = np.zeros(3)
        self.reset(position_counts)

    def reset(self, position_counts: float = 0.0, seed: int | None = None) -> None:
        """At rest at load position ``position_counts`` (the middle of that count), t = 0.

        The belt is unstretched and the bristles relaxed. A new ``seed`` redraws the
        run-to-run variation; without one the same noise sequence restarts.
        """
        if not math.isfinite(position_counts):
            raise ValueError(f"reset: position_counts must be finite (got {position_counts!r})")
        if seed is not None:
            self.seed = int(seed)
            self.params = build_params(self.preset, self.seed)
        s = self.state
        s[:] = 0.0
        n = self.preset.belt.rw_m / self.preset.belt.rm_m
        thw = (position_counts + 0.5) * TWO_PI / self.params[P_LOAD_CPR]
        s[S_THW] = thw
        s[S_THM] = n * thw
        s[S_RNG] = _lcg_seed(self.seed)

    def advance(self, duration_s: float, effort: float) -> None:
        if not (-1.0 <= effort <= 1.0):
            raise ValueError(f"advance: effort {effort!r} outside [-1, 1]")
        if not (duration_s >= 0.0 and math.isfinite(duration_s)):
            raise ValueError(f"advance: duration_s must be finite and >= 0 (got {duration_s!r})")
        advance_kernel_for(self.params)(self.state, self.params, float(duration_s), float(effort))

    def read(self) -> tuple[int, int, int]:
        """(load 24-bit counter, motor 24-bit counter, ADC code)."""
        plant_read(self.state, self.params, self._out)
        return int(self._out[0]), int(self._out[1]), int(self._out[2])

    @property
    def t_s(self) -> float:
        return float(self.state[S_T])

    def load_counts(self) -> float:
        """Unquantised load position, counts."""
        return float(self.state[S_THW] * self.params[P_LOAD_CPR] / TWO_PI)

    def motor_counts(self) -> float:
        """Unquantised motor position, motor-encoder counts (load-equivalent here)."""
        return float(self.state[S_THM] * self.params[P_MOTOR_CPR] / TWO_PI)

    def energy_j(self) -> float:
        """Stored energy: kinetic + belt + bristles + winding + return spring (J)."""
        s, p = self.state, self.params
        stretch = p[P_RW] * s[S_THW] - p[P_RM] * s[S_THM]
        spring = s[S_THW] - p[P_SPRING_TH0]
        return float(
            0.5 * p[P_JM] * s[S_WM] ** 2
            + 0.5 * p[P_JW] * s[S_WW] ** 2
            + p[P_KB] * stretch**2
            + 0.5 * p[P_M_S0] * s[S_ZM] ** 2
            + 0.5 * p[P_W_S0] * s[S_ZW] ** 2
            + 0.5 * p[P_L] * s[S_I] ** 2
            + 0.5 * p[P_SPRING_K] * spring**2
        )

    def status(self) -> dict[str, float]:
        s = self.state
        return {
            "t_s": float(s[S_T]),
            "motor_rad": float(s[S_THM]),
            "motor_rad_per_s": float(s[S_WM]),
            "load_rad": float(s[S_THW]),
            "load_rad_per_s": float(s[S_WW]),
            "current_a": float(s[S_I]),
            "motor_bristle_rad": float(s[S_ZM]),
            "load_bristle_rad": float(s[S_ZW]),
            "friction_noise": float(s[S_NOISE]),
            "motor_volts": float(s[S_V]),
            "spring_nm": float(-self.params[P_SPRING_K] * (s[S_THW] - self.params[P_SPRING_TH0])),
        }
