"""The stability envelope of chapter 6 (eq. 66, 98, 114–117).

``B = (τa,max/τf,min)·(τa,max − τf,min)/J`` bounds the displacement of a pulse of
``t_p`` µs by ``δmax = ½·B·t_p²``; pulses inside ``|p| ≤ 2·sqrt(|e_i|/B)`` with
``sgn(p) = sgn(e_i)`` never increase the error (``|e_f| ≤ |e_i|``). ``B`` here is in
counts/µs²; :func:`stability_b` converts it from SI values.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from aicd.control.interpolation import check_finite

Array = npt.NDArray[np.float64]


def stability_b(
    tau_a_max_nm: float,
    tau_f_min_nm: float,
    inertia_kg_m2: float,
    counts_per_rev: float = 16000.0,
) -> float:
    """Eq. 66/98: ``B = (τa,max/τf,min)·(τa,max − τf,min)/J``, returned in counts/µs².

    ``B`` in rad/s² is converted with ``counts_per_rev/(2π)`` counts/rad and
    ``1e-12`` s²/µs². Needs ``0 < τf,min < τa,max`` and ``J > 0``.
    """
    ta = check_finite("tau_a_max_nm", tau_a_max_nm)
    tf = check_finite("tau_f_min_nm", tau_f_min_nm)
    j = check_finite("inertia_kg_m2", inertia_kg_m2)
    cpr = check_finite("counts_per_rev", counts_per_rev)
    if not (0.0 < tf < ta):
        raise ValueError(f"need 0 < tau_f_min_nm < tau_a_max_nm, got {tf!r} and {ta!r}")
    if j <= 0.0 or cpr <= 0.0:
        raise ValueError("inertia_kg_m2 and counts_per_rev must be > 0")
    b_rad_s2 = (ta / tf) * (ta - tf) / j
    return b_rad_s2 * cpr / (2.0 * math.pi) * 1e-12


def envelope_us(e: float, b: float) -> float:
    """Eq. 114: the largest stable pulse ``2·sqrt(|e|/B)`` [µs] for error ``e`` counts."""
    return 2.0 * math.sqrt(abs(e) / b)


def clamp_pulse(p: float, e: float, b: float) -> float:
    """Eq. 116–117 for a lookup: ``sgn(e)·min(|p|, 2·sqrt(|e|/B))``; ``B = 0`` = off."""
    if b <= 0.0:
        return p
    if e == 0.0:
        return 0.0
    return math.copysign(min(abs(p), envelope_us(e, b)), e)


def clamp_table(d: Array, p: Array, b: float) -> Array:
    """Eq. 116 for every map point: ``sgn(d_j)·min(|p_j|, 2·sqrt(|d_j|/B))``; 0 = off.

    On a strictly monotone table the result is strictly monotone too (the pointwise
    minimum of two increasing sequences on each side of 0).
    """
    if b <= 0.0:
        return p.copy()
    return np.array([clamp_pulse(float(pj), float(dj), b) for dj, pj in zip(d, p, strict=True)])
