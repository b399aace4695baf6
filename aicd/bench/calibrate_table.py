"""The fingerprint table of ``aicbench calibrate``: names, the source's values, the bands.

The source's values are ``aicd/data/fingerprints.yaml``. A row is ``{name, model, source,
ratio = model/source, band}``; :func:`in_band` is the test:

    open-loop fingerprints and the light brake's map points   0.75 <= ratio <= 1.33
    closed-loop fingerprints (a law in the loop)               0.5 <= ratio <= 2.0
    ``fixed_first_pulse_10``                                    3..17 counts (the window)
    ``pid_unsettled_2000_tol7``                                 == 1 (the source's never settled)

A NaN ratio (a fingerprint that could not be measured) is out of band.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml

from aicd.bench import small_steps as small

FINGERPRINTS = Path(__file__).resolve().parent.parent / "data" / "fingerprints.yaml"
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
MAP_GRID = (-1e5, -1e4, -1e3, -100.0, -10.0, -1.0, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)


def load_fingerprints() -> dict[str, Any]:
    data = yaml.safe_load(FINGERPRINTS.read_text())
    assert isinstance(data, dict)
    return data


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
