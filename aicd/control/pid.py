"""PID position control at the sample rate (the study's sample-rate comparison law).

Algorithm, once per sample (``pid_step``), LinuxCNC ``pid.c`` style. Units: error ``e``
in counts (``e = r - y``), ``dt`` in s, terms in volts, effort a signed fraction of
actuator full scale::

    P      = kp·e                                   kp = K            [V/count]
    if integrator dead band == 0 or |e| > dead band:
        I' = I + ki·e·dt                            ki = K/Ti         [V/(count·s)]
    else
        I' = I                                      (dead band: hold the integrator)
    if integrator limit > 0:  I' = clamp(I', ±integrator limit)       [V], 0 = off
    if history not seeded (first step after reset):
        e_prev = e   if derivative-on-measurement else 0   (see below)
    D_raw  = (e - e_prev)/dt                                           [count/s]
    if derivative filter τ > 0:  D_f = D_f + dt/(τ+dt)·(D_raw - D_f)   (backward Euler)
    else                         D_f = D_raw
    D      = kd·D_f                                 kd = K·Td         [V·s/count]
    v      = P + I' + D                                                [V]
    u      = v / volts_full_scale                                      [-]
    anti-windup (conditional integration): if |u| > 1 and sgn(e) = sgn(u), the step's
        integration is dropped (I' = I held, re-clamped) and v, u recomputed
    effort = clamp(u, -1, 1)

Derivative on measurement: with a constant reference, ``de/dt = -dy/dt``, so the
derivative of the error *is* the derivative of the measurement except at the instant
the reference jumps. The law only sees ``e``, so "derivative on measurement" is done by
:meth:`PID.reset` (called by the engine at each new reference): it clears the history
and the next step seeds ``e_prev = e``, giving ``D = 0`` on that sample instead of the
kick ``kd·Δr/dt``. With the option off the history is seeded with ``e_prev = 0`` after a
reset (classic derivative on error: the kick happens).

Gains are volts per count; ``volts_full_scale`` is the voltage that effort 1 means
(10 V if the gains are motor-terminal volts; 10/5.08 V if they are DAC volts on the
ECP 220; which one applies is decided by the plant calibration, not here).

Ziegler–Nichols from the stability boundary (Ku [V/count], Pu [s]): K = 0.6·Ku,
Ti = 0.5·Pu, Td = 0.125·Pu. The source used K = 0.024 V/count, Ti = 0.014 s,
Td = 0.0038 s.

Kernel layouts (float64 arrays; compiled loops may call :func:`pid_step` and
:func:`pid_reset` directly on :meth:`PID.kernel_state` / :meth:`PID.kernel_params`):
``params[P_*]`` (``PID_PARAMS_SIZE``) and ``state[S_*]`` (``PID_STATE_SIZE``) below.
Kernel preconditions (checked by :class:`PID`, not by the kernel): ``dt > 0`` and
finite, ``e`` finite, params valid as :func:`make_pid_params` builds them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from aicd.jit import kernel

Array = npt.NDArray[np.float64]

# params layout
P_KP = 0  # proportional gain [V/count]
P_KI = 1  # integral gain [V/(count·s)]; 0 = no integral action
P_KD = 2  # derivative gain [V·s/count]; 0 = no derivative action
P_VFS = 3  # volts meaning effort 1 [V], > 0
P_DEADBAND = 4  # integrator dead band [counts]; 0 = off
P_DFILTER = 5  # derivative low-pass time constant [s]; 0 = off
P_ILIMIT = 6  # integrator clamp [V]; 0 = off
P_ANTIWINDUP = 7  # 1.0 = conditional integration on saturation, 0.0 = off
P_DERIV_MEAS = 8  # 1.0 = derivative on measurement (no kick after reset), 0.0 = on error
PID_PARAMS_SIZE = 9

# state layout
S_INTEGRAL = 0  # integrator I [V]
S_PREV_E = 1  # e of the previous step [counts]
S_SEEDED = 2  # 1.0 once a step has run since reset
S_DFILT = 3  # filtered derivative of e [count/s]
S_P = 4  # last P term [V]
S_D = 5  # last D term [V]
S_V = 6  # last unclamped output [V]
S_EFFORT = 7  # last effort, clamped [-1, 1]
S_SATURATED = 8  # 1.0 if the last output was clamped
S_WINDUP_HELD = 9  # 1.0 if anti-windup dropped the last step's integration
PID_STATE_SIZE = 10

STATE_NAMES = (
    "integral_v",
    "prev_error_counts",
    "seeded",
    "dfilt_counts_per_s",
    "p_v",
    "d_v",
    "output_v",
    "effort",
    "saturated",
    "windup_held",
)


@kernel()
def pid_reset(state: Array) -> None:
    """Forget integrator and derivative history (a new reference)."""
    for i in range(state.shape[0]):
        state[i] = 0.0


@kernel()
def pid_step(state: Array, params: Array, e: float, dt: float) -> float:
    """One PID sample: update ``state`` in place and return the effort (-1..1)."""
    kp = params[P_KP]
    ki = params[P_KI]
    kd = params[P_KD]
    vfs = params[P_VFS]
    i_old = state[S_INTEGRAL]

    p_term = kp * e
    deadband = params[P_DEADBAND]
    integrate = deadband == 0.0 or abs(e) > deadband
    i_new = i_old + ki * e * dt if integrate else i_old
    ilim = params[P_ILIMIT]
    if ilim > 0.0:
        i_new = min(max(i_new, -ilim), ilim)

    if state[S_SEEDED] == 0.0:
        state[S_PREV_E] = e if params[P_DERIV_MEAS] != 0.0 else 0.0
        state[S_DFILT] = 0.0
    d_raw = (e - state[S_PREV_E]) / dt
    tau = params[P_DFILTER]
    d_f = state[S_DFILT] + dt / (tau + dt) * (d_raw - state[S_DFILT]) if tau > 0.0 else d_raw
    d_term = kd * d_f

    v = p_term + i_new + d_term
    u = v / vfs
    held = 0.0
    if params[P_ANTIWINDUP] != 0.0 and abs(u) > 1.0 and e * u > 0.0 and i_new != i_old:
        i_new = i_old
        if ilim > 0.0:
            i_new = min(max(i_new, -ilim), ilim)
        v = p_term + i_new + d_term
        u = v / vfs
        held = 1.0
    sat = 0.0
    if u > 1.0:
        effort = 1.0
        sat = 1.0
    elif u < -1.0:
        effort = -1.0
        sat = 1.0
    else:
        effort = u

    state[S_INTEGRAL] = i_new
    state[S_PREV_E] = e
    state[S_SEEDED] = 1.0
    state[S_DFILT] = d_f
    state[S_P] = p_term
    state[S_D] = d_term
    state[S_V] = v
    state[S_EFFORT] = effort
    state[S_SATURATED] = sat
    state[S_WINDUP_HELD] = held
    return effort


def _check(name: str, value: float, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if not positive and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def make_pid_params(
    k_v_per_count: float,
    ti_s: float,
    td_s: float,
    *,
    volts_full_scale: float = 10.0,
    integrator_deadband_counts: float = 0.0,
    derivative_filter_s: float = 0.0,
    integrator_limit_v: float = 0.0,
    anti_windup: bool = True,
    derivative_on_measurement: bool = True,
) -> Array:
    """Build a validated ``params`` array from the standard form K, Ti, Td.

    ``ti_s = 0`` means no integral action (0 = off); ``td_s = 0`` no derivative action.
    """
    k = _check("k_v_per_count", k_v_per_count)
    ti = _check("ti_s", ti_s)
    td = _check("td_s", td_s)
    vfs = _check("volts_full_scale", volts_full_scale, positive=True)
    db = _check("integrator_deadband_counts", integrator_deadband_counts)
    tau = _check("derivative_filter_s", derivative_filter_s)
    ilim = _check("integrator_limit_v", integrator_limit_v)
    for flag_name, flag in (
        ("anti_windup", anti_windup),
        ("derivative_on_measurement", derivative_on_measurement),
    ):
        if not isinstance(flag, bool | np.bool_):
            raise TypeError(f"{flag_name} must be a bool, got {type(flag).__name__}")
    params = np.zeros(PID_PARAMS_SIZE, dtype=np.float64)
    params[P_KP] = k
    params[P_KI] = k / ti if ti > 0.0 else 0.0
    params[P_KD] = k * td
    params[P_VFS] = vfs
    params[P_DEADBAND] = db
    params[P_DFILTER] = tau
    params[P_ILIMIT] = ilim
    params[P_ANTIWINDUP] = 1.0 if anti_windup else 0.0
    params[P_DERIV_MEAS] = 1.0 if derivative_on_measurement else 0.0
    return params


def ziegler_nichols(ku_v_per_count: float, pu_s: float) -> tuple[float, float, float]:
    """Classic ZN PID from the stability boundary: ``(K, Ti, Td) = (0.6Ku, 0.5Pu, 0.125Pu)``."""
    ku = _check("ku_v_per_count", ku_v_per_count, positive=True)
    pu = _check("pu_s", pu_s, positive=True)
    return 0.6 * ku, 0.5 * pu, 0.125 * pu


class PID:
    """Sample-rate PID (a :class:`~aicd.control.protocols.SampleLaw`); see module doc."""

    name = "pid"

    def __init__(
        self,
        k_v_per_count: float = 0.024,
        ti_s: float = 0.014,
        td_s: float = 0.0038,
        *,
        volts_full_scale: float = 10.0,
        integrator_deadband_counts: float = 0.0,
        derivative_filter_s: float = 0.0,
        integrator_limit_v: float = 0.0,
        anti_windup: bool = True,
        derivative_on_measurement: bool = True,
    ) -> None:
        self._params = make_pid_params(
            k_v_per_count,
            ti_s,
            td_s,
            volts_full_scale=volts_full_scale,
            integrator_deadband_counts=integrator_deadband_counts,
            derivative_filter_s=derivative_filter_s,
            integrator_limit_v=integrator_limit_v,
            anti_windup=anti_windup,
            derivative_on_measurement=derivative_on_measurement,
        )
        self.k_v_per_count = float(k_v_per_count)
        self.ti_s = float(ti_s)
        self.td_s = float(td_s)
        self._state = np.zeros(PID_STATE_SIZE, dtype=np.float64)

    @classmethod
    def from_ziegler_nichols(cls, ku_v_per_count: float, pu_s: float, **options: Any) -> PID:
        """ZN gains from (Ku, Pu); ``options`` as for the constructor's keywords."""
        k, ti, td = ziegler_nichols(ku_v_per_count, pu_s)
        return cls(k, ti, td, **options)

    def step(self, e: float, dt: float) -> float:
        """Effort (-1..1) for error ``e`` counts, ``dt`` s after the previous call."""
        if isinstance(e, bool) or not isinstance(e, int | float | np.floating | np.integer):
            raise TypeError(f"e must be a real number of counts, got {type(e).__name__}")
        if not math.isfinite(float(e)):
            raise ValueError(f"e must be finite (counts), got {e!r}")
        _check("dt", dt, positive=True)
        return float(pid_step(self._state, self._params, float(e), float(dt)))

    def reset(self) -> None:
        """Forget integrator and derivative history (call at each new reference)."""
        pid_reset(self._state)

    def kernel_state(self) -> Array:
        """The live state array (``PID_STATE_SIZE``; layout ``S_*``) — shared, not a copy."""
        return self._state

    def kernel_params(self) -> Array:
        """The live params array (``PID_PARAMS_SIZE``; layout ``P_*``) — shared, not a copy."""
        return self._params

    def status(self) -> dict[str, Any]:
        st: dict[str, Any] = {
            "name": self.name,
            "k_v_per_count": self.k_v_per_count,
            "ti_s": self.ti_s,
            "td_s": self.td_s,
            "kp_v_per_count": float(self._params[P_KP]),
            "ki_v_per_count_s": float(self._params[P_KI]),
            "kd_v_s_per_count": float(self._params[P_KD]),
            "volts_full_scale": float(self._params[P_VFS]),
            "integrator_deadband_counts": float(self._params[P_DEADBAND]),
            "derivative_filter_s": float(self._params[P_DFILTER]),
            "integrator_limit_v": float(self._params[P_ILIMIT]),
            "anti_windup": bool(self._params[P_ANTIWINDUP]),
            "derivative_on_measurement": bool(self._params[P_DERIV_MEAS]),
        }
        for i, key in enumerate(STATE_NAMES):
            st[key] = float(self._state[i])
        st["seeded"] = bool(self._state[S_SEEDED])
        st["saturated"] = bool(self._state[S_SATURATED])
        st["windup_held"] = bool(self._state[S_WINDUP_HELD])
        return st
