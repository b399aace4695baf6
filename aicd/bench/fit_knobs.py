"""The knobs of ``aicbench fit``: each a physical parameter of a preset document, moved on an
unconstrained axis (``exp`` = log-scaled, ``sig`` = logistic in a range), and the stages that
group them (which stage moves what, and why: :mod:`aicd.bench.fit`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

Knob = tuple[str, Callable[[dict[str, Any], float], None], Callable[[dict[str, Any]], float]]


def _sig(x: float, lo: float, hi: float) -> float:
    return lo + (hi - lo) / (1.0 + math.exp(-x))


def _unsig(y: float, lo: float, hi: float) -> float:
    f = min(max((y - lo) / (hi - lo), 1e-6), 1 - 1e-6)
    return math.log(f / (1 - f))


def _n(d: dict[str, Any]) -> float:
    return float(d["belt"]["rw_m"]) / float(d["belt"]["rm_m"])


def _motor_share(d: dict[str, Any]) -> float:
    n = _n(d)
    jm, jw = float(d["motor"]["jm_kgm2"]), float(d["jw_kgm2"]) / (n * n)
    return jm / (jm + jw)


def _set_j(d: dict[str, Any], x: float) -> None:
    """Total motor-referred inertia ``exp(x)``, the motor/load split kept."""
    j = math.exp(x)
    n = _n(d)
    share = _motor_share(d)
    d["motor"]["jm_kgm2"] = share * j
    d["jw_kgm2"] = (1.0 - share) * j * n * n


def _set_share(d: dict[str, Any], x: float) -> None:
    """Motor-side share of the total motor-referred inertia (logistic 0.2..0.9), total kept."""
    n = _n(d)
    j = float(d["motor"]["jm_kgm2"]) + float(d["jw_kgm2"]) / (n * n)
    share = _sig(x, 0.2, 0.9)
    d["motor"]["jm_kgm2"] = share * j
    d["jw_kgm2"] = (1.0 - share) * j * n * n


def _get_share(d: dict[str, Any]) -> float:
    return _unsig(_motor_share(d), 0.2, 0.9)


def _get_j(d: dict[str, Any]) -> float:
    n = _n(d)
    return math.log(float(d["motor"]["jm_kgm2"]) + float(d["jw_kgm2"]) / (n * n))


def _ratio_knob(section: str, lo: float, hi: float) -> Knob:
    def set_(d: dict[str, Any], x: float) -> None:
        d[section]["tc_nm"] = _sig(x, lo, hi) * float(d[section]["ts_nm"])

    def get(d: dict[str, Any]) -> float:
        return _unsig(float(d[section]["tc_nm"]) / float(d[section]["ts_nm"]), lo, hi)

    return (f"{section}.tc/ts", set_, get)


def _exp_knob(section: str, key: str, keep_ratio: bool = False) -> Knob:
    def set_(d: dict[str, Any], x: float) -> None:
        sec = d[section] if section else d
        if keep_ratio:  # moving ts keeps tc/ts
            r = float(sec["tc_nm"]) / float(sec["ts_nm"])
            sec[key] = math.exp(x)
            sec["tc_nm"] = r * math.exp(x)
        else:
            sec[key] = math.exp(x)

    def get(d: dict[str, Any]) -> float:
        sec = d[section] if section else d
        return math.log(float(sec[key]))

    return (f"{section}.{key}", set_, get)


def _lin_knob(section: str, key: str) -> Knob:
    def set_(d: dict[str, Any], x: float) -> None:
        d[section][key] = float(x)

    def get(d: dict[str, Any]) -> float:
        return float(d[section][key])

    return (f"{section}.{key}", set_, get)


J_KNOB: Knob = ("inertia_total", _set_j, _get_j)
SHARE_KNOB: Knob = ("inertia_motor_share", _set_share, _get_share)

STAGES: dict[str, list[Knob]] = {
    "breakaway": [
        _exp_knob("load_friction", "ts_nm", keep_ratio=True),
        _lin_knob("load_friction", "a1"),
        _lin_knob("load_friction", "phi1_rad"),
        _lin_knob("load_friction", "a2"),
    ],
    "open": [
        J_KNOB,
        _ratio_knob("load_friction", 0.3, 1.0),
        _exp_knob("load_friction", "sigma2_nm_s_per_rad"),
        _exp_knob("load_friction", "negative_scale"),
        _exp_knob("motor_friction", "ts_nm", keep_ratio=True),
        _exp_knob("belt", "kb_n_per_m"),
    ],
    "closed": [
        _exp_knob("load_friction", "ws_rad_per_s"),
        _ratio_knob("load_friction", 0.3, 1.0),
        _ratio_knob("motor_friction", 0.3, 1.0),
        _exp_knob("load_friction", "sigma1_nm_s_per_rad"),
        J_KNOB,
    ],
    "small": [
        _exp_knob("amplifier", "zero_command_current_gain_v_per_a"),
        J_KNOB,
        _ratio_knob("load_friction", 0.3, 1.0),
        _exp_knob("load_friction", "sigma2_nm_s_per_rad"),
        _exp_knob("load_friction", "negative_scale"),
    ],
    "hunt": [
        _ratio_knob("load_friction", 0.3, 1.0),
        _exp_knob("load_friction", "ws_rad_per_s"),
        _exp_knob("load_friction", "sigma2_nm_s_per_rad"),
        _exp_knob("load_friction", "negative_scale"),
    ],
    "light": [
        _exp_knob("load_friction", "ts_nm", keep_ratio=True),
        _ratio_knob("load_friction", 0.3, 1.0),
        _exp_knob("load_friction", "ws_rad_per_s"),
        _exp_knob("load_friction", "sigma2_nm_s_per_rad"),
        _exp_knob("load_friction", "negative_scale"),
        _exp_knob("motor_friction", "ts_nm", keep_ratio=True),
    ],
}
#: what the two brake settings share (the same rig, motor, belt and wheel)
SHARED_KEYS = (
    "motor",
    "amplifier",
    "converters",
    "encoders",
    "belt",
    "jw_kgm2",
    "motor_friction",
    "integrator",
)
