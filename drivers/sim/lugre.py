"""The LuGre friction element (Canudas de Wit et al. 1995), a reusable numba component.

Model (SI units; "velocity" is m/s or rad/s, "force" is N or N·m, the element does not care)::

    g(v)   = Fc + (Fs - Fc) * exp(-(v / vs)^2)                 Stribeck curve, > 0
    dz/dt  = v - sigma0 * |v| / g(v) * z                       bristle deflection z
    F      = sigma0 * z + sigma1 * dz/dt + sigma2 * v          friction, opposing motion

Update over one substep of length ``h`` s with the velocity ``v`` frozen (the caller's
semi-implicit Euler step supplies the velocity at the start of the substep)::

    a      = sigma0 * |v| / g(v)                               1/s
    z_ss   = sgn(v) * g(v) / sigma0                            steady-state deflection
    z'     = z_ss + (z - z_ss) * exp(-a h)                     exact solution of the z ODE
    zdot   = (z' - z) / h                                      mean dz/dt over the substep
    F      = sigma0 * z' + sigma1 * zdot + sigma2 * v

The exact exponential makes the bristle update unconditionally stable for any stiffness
``sigma0`` (the stiff part ``a`` can be 1e6 1/s while sliding). The mechanical update that
uses ``F`` (v' = v + h (applied - F)/m; x' = x + h v') is the caller's; it is stable while
``h * sqrt(sigma0 / m) < 2`` and ``h * sigma1 / m < 2`` (checked by the plant's presets).

The classic check is :func:`stick_slip`: a unit mass pulled through a spring k = 2 N/m whose
far end moves at 0.1 m/s (Canudas de Wit et al. 1995, fig. 5), integrated by the very same
element and the same semi-implicit step as the ECP 220 plant (:mod:`drivers.sim.plant`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def stribeck(v: float, fc: float, fs: float, vs: float) -> float:
    """Stribeck curve ``g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2)`` (force, > 0)."""
    q = v / vs
    q2 = q * q
    if q2 > 50.0:  # exp(-50) < 2e-22: the Stribeck term is gone
        return fc
    if q2 < 1e-3:  # exp(-q2) to 3rd order: relative error < q2^4/24 < 5e-14
        return fc + (fs - fc) * (1.0 - q2 * (1.0 - q2 * (0.5 - q2 * (1.0 / 6.0))))
    return fc + (fs - fc) * math.exp(-q2)


@njit(cache=True, inline="always")
def lugre_update(
    z: float,
    v: float,
    h: float,
    inv_h: float,
    g: float,
    sigma0: float,
    sigma1: float,
    sigma2: float,
) -> tuple[float, float]:
    """Advance the bristle state ``z`` by ``h`` s at velocity ``v``; return (z', F).

    ``g`` is the Stribeck value g(v) (> 0), ``inv_h`` = 1/h (a multiplication is cheaper
    than a division on the critical path). Exact in z for frozen v; see the module header.
    """
    if v == 0.0:
        z_new = z
    else:
        av = v if v > 0.0 else -v
        inv_g = 1.0 / g
        z_abs = g * (1.0 / sigma0)  # 1/sigma0 is loop-invariant: hoisted by the compiler
        z_ss = z_abs if v > 0.0 else -z_abs
        x = av * h * sigma0 * inv_g
        if x > 40.0:
            z_new = z_ss
        elif x < 1e-4:  # exp(-x) to 4th order: error < x^4/24 < 5e-18
            z_new = z_ss + (z - z_ss) * (1.0 - x * (1.0 - x * (0.5 - x * (1.0 / 6.0))))
        else:
            z_new = z_ss + (z - z_ss) * math.exp(-x)
    zdot = (z_new - z) * inv_h
    f = sigma0 * z_new + sigma1 * zdot + sigma2 * v
    return z_new, f


@njit(cache=True)
def stick_slip_kernel(
    seconds: float,
    h: float,
    sample_s: float,
    m: float,
    k: float,
    v_pull: float,
    sigma0: float,
    sigma1: float,
    sigma2: float,
    fc: float,
    fs: float,
    vs: float,
    out: np.ndarray,
) -> int:
    """Canudas de Wit stick-slip: fill ``out[n, 0:4] = (t, x, v, F)`` every ``sample_s``.

    ``m x'' = k (v_pull t - x) - F``, starting at rest with x = z = 0. Semi-implicit Euler
    with the exact bristle update (the plant's integrator). Returns the number of rows.
    """
    n_samples = out.shape[0]
    steps_per_sample = max(1, math.ceil(sample_s / h - 1e-9))
    hh = sample_s / steps_per_sample
    x = 0.0
    v = 0.0
    z = 0.0
    f = 0.0
    t = 0.0
    row = 0
    out[0, 0] = 0.0
    out[0, 1] = 0.0
    out[0, 2] = 0.0
    out[0, 3] = 0.0
    row = 1
    while row < n_samples and t < seconds - 1e-12:
        for _ in range(steps_per_sample):
            g = stribeck(v, fc, fs, vs)
            z, f = lugre_update(z, v, hh, 1.0 / hh, g, sigma0, sigma1, sigma2)
            spring = k * (v_pull * t - x)
            v = v + hh * (spring - f) / m
            x = x + hh * v
            t += hh
        out[row, 0] = row * sample_s
        out[row, 1] = x
        out[row, 2] = v
        out[row, 3] = f
        row += 1
    return row


#: the parameters of Canudas de Wit et al. (1995), section 4 (SI units)
CANUDAS_1995 = {
    "m": 1.0,
    "k": 2.0,
    "v_pull": 0.1,
    "sigma0": 1e5,
    "sigma1": math.sqrt(1e5),
    "sigma2": 0.4,
    "fc": 1.0,
    "fs": 1.5,
    "vs": 0.001,
}


def stick_slip(seconds: float = 30.0, h: float = 1e-5, sample_s: float = 1e-3) -> np.ndarray:
    """Run the Canudas de Wit stick-slip experiment; rows of (t_s, x_m, v_m_per_s, f_n)."""
    if not seconds > 0.0:
        raise ValueError(f"stick_slip: seconds must be > 0 (got {seconds!r})")
    n = round(seconds / sample_s) + 1
    out = np.zeros((n, 4))
    p = CANUDAS_1995
    rows = stick_slip_kernel(
        seconds,
        h,
        sample_s,
        p["m"],
        p["k"],
        p["v_pull"],
        p["sigma0"],
        p["sigma1"],
        p["sigma2"],
        p["fc"],
        p["fs"],
        p["vs"],
        out,
    )
    return out[:rows]
