"""``aicbench calibrate``: run the source's lab experiments on the simulated ECP 220.

Every fingerprint of SPEC.md is measured on the model the way a lab would measure it on
the rig, then printed beside the source's value (``aicd/data/fingerprints.yaml``) and the
ratio model/source. The experiments, each with its exact procedure in its module's header:

* :mod:`aicd.bench.calibrate_open`: break-away (``breakaway_*``), learned d/p^2
  (``b_d*``, ``b_single_2000``), the belt (``belt_peak_difference_10``), the light
  brake's training map (``map_p_at_d[d]``);
* :mod:`aicd.bench.calibrate_closed`: the P-only boundary (``ku``, ``pu``) and ZN PID
  (``pid_*``);
* :mod:`aicd.bench.small_steps`: the small steps and Table 4;
* :mod:`aicd.bench.calibrate_table`: the table, the source's values and the bands.

small steps and Table 4 (``fixed_first_pulse_10``, ``<law>_settle_*``, ``pid_unsettled_*``)
    :mod:`aicd.bench.small_steps` (the laws' learning before the measurement is stated
    there); ``pid_unsettled_2000_tol7`` reads the ZN PID records above.

This module runs them for a preset (:func:`measure_ecp220`, ``calibrate_open.measure_light``)
and is the command line. The source's rig has no return spring, and the experiments run
the plant's spring-free integrator, so a preset with ``load_spring`` is refused.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from aicd.bench import small_steps as small
from aicd.bench.calibrate_closed import (
    VOLTS_FULL_SCALE,
    source_gains_evidence,
    stability_boundary,
    study_zn_boundary,
    zn_pid_metrics,
)
from aicd.bench.calibrate_open import (
    Resolution,
    b_learned,
    b_single,
    belt_peak,
    breakaway_profile,
    breakaway_torque,
    count_peaks,
    interpolate_map,
    mean_displacement,
    measure_light,
    start_positions,
)
from aicd.bench.calibrate_table import (
    ECP220_NAMES,
    MAP_GRID,
    OPEN_LOOP,
    fingerprint_table,
    in_band,
    load_fingerprints,
)
from aicd.bench.common import preset_arg
from drivers.sim.plant import Ecp220Plant
from drivers.sim.presets import Preset, load_preset

#: the names other modules and the tests use from here (``cal.X``)
__all__ = [
    "ECP220_NAMES",
    "MAP_GRID",
    "OPEN_LOOP",
    "PARTS",
    "VOLTS_FULL_SCALE",
    "Resolution",
    "breakaway_torque",
    "fingerprint_table",
    "in_band",
    "interpolate_map",
    "load_fingerprints",
    "measure_ecp220",
    "measure_light",
    "run",
    "start_positions",
    "study_zn_boundary",
]

PARTS = ("breakaway", "pulses", "closed", "belt", "small")


def measure_ecp220(
    preset: Preset,
    seed: int = 1,
    res: Resolution | None = None,
    volts: str = "dac",
    parts: tuple[str, ...] = PARTS,
) -> dict[str, float]:
    """Measure the ``ecp220`` fingerprints (``parts`` selects groups, for the fit)."""
    res = res or Resolution()
    plant = Ecp220Plant(preset, seed=seed)
    vfs = VOLTS_FULL_SCALE[volts]
    m: dict[str, float] = {}
    if "breakaway" in parts:
        prof = breakaway_profile(plant, res.n_positions)
        m["breakaway_max_min_ratio"] = float(np.max(prof) / np.min(prof))
        m["breakaway_peaks"] = float(count_peaks(prof))
        m["breakaway_at_10"] = breakaway_torque(plant, 10.0)
        m["breakaway_at_2000"] = breakaway_torque(plant, 2000.0)
    if "pulses" in parts:
        m["b_d100"] = b_learned(plant, 100.0, res)
        m["b_d1000"] = b_learned(plant, 1000.0, res)
        m["b_dm1000"] = b_learned(plant, -1000.0, res)
        m["b_d10000"] = b_learned(plant, 10000.0, res)
        m["b_single_2000"] = b_single(plant, res)
    if "closed" in parts:
        ku, pu = stability_boundary(plant, vfs, res.ku_iters)
        m["ku"] = ku
        m["pu"] = pu
        z = zn_pid_metrics(preset, seed, ku, pu, vfs)
        m["pid_settle_10_s"] = z["settle"]
        m["pid_cycle_amplitude_2000"] = z["amp2000"]
        m["pid_cycle_period_s"] = z["period"]
        m["pid_cycle_amplitude_10"] = z["amp10"]
        m["pid_hunts"] = z["hunts"]
        m[small.PID_UNSETTLED] = z["unsettled7"]
        m["pid_settled7_fraction"] = z["settled7_fraction"]
    if "belt" in parts:
        m["belt_peak_difference_10"] = belt_peak(plant, res)
    if "small" in parts:
        starts = start_positions(plant, res.n_start)
        m[small.FIRST_PULSE] = mean_displacement(plant, small.first_pulse_us(), starts)[0]
        m.update(small.law_settle_times(preset, seed, res.law_repeats))
    return m


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset", default="ecp220", type=preset_arg, help="preset name or YAML path"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--volts",
        choices=sorted(VOLTS_FULL_SCALE),
        default="dac",
        help="where the source's V/count gains are measured (default: dac, see docs/plant.md)",
    )
    parser.add_argument("--reduced", action="store_true", help="coarse, fast resolution")
    parser.add_argument(
        "--parts",
        default=",".join(PARTS),
        help=f"ecp220: comma list of experiment groups among {','.join(PARTS)} (default all)",
    )
    parser.add_argument(
        "--small-step-sensitivity",
        action="store_true",
        help="only: mean displacement of ~10..1e4-count pulses with one parameter changed"
        " at a time (aicd.bench.small_steps.SENSITIVITY)",
    )
    parser.add_argument(
        "--units-evidence",
        action="store_true",
        help="also run the source's literal PID gains under both readings of its volts",
    )


def _sensitivity(preset: Preset, seed: int, res: Resolution, as_json: bool) -> int:
    base = preset.model_dump(mode="json")
    rows = []
    for label, section, key, x in small.SENSITIVITY:
        var = small.sensitivity_variant(base, section, key, x)
        plant = Ecp220Plant(var, seed=seed)
        starts = start_positions(plant, res.n_start)
        ds = [mean_displacement(plant, p, starts)[0] for p in small.SENSITIVITY_PULSES_US]
        rows.append({"variant": label, "displacement_counts": ds})
        if not as_json:
            print(f"{label:36s} " + "  ".join(f"{d:9.1f}" for d in ds), flush=True)
    if as_json:
        print(json.dumps({"pulses_us": small.SENSITIVITY_PULSES_US, "rows": rows}))
    return 0


def run(args: argparse.Namespace) -> int:
    parts = tuple(x.strip() for x in str(args.parts).split(",") if x.strip())
    bad = [x for x in parts if x not in PARTS]
    if bad or not parts:
        raise SystemExit(f"aicbench calibrate: --parts {bad or parts}: expected some of {PARTS}")
    preset = load_preset(args.preset)
    if preset.load_spring.k_nm_per_rad > 0.0:
        raise SystemExit(
            f"aicbench calibrate: preset {preset.name!r} has a load spring"
            f" (load_spring.k_nm_per_rad = {preset.load_spring.k_nm_per_rad:g}); the"
            " fingerprints are the source's rig, which has none: expected a preset without one"
        )
    res = Resolution.reduced() if args.reduced else Resolution()
    if args.small_step_sensitivity:
        return _sensitivity(preset, args.seed, res, args.json)
    light = preset.name == "ecp220-light"
    if light:
        model = measure_light(preset, args.seed, res)
    else:
        model = measure_ecp220(preset, args.seed, res, args.volts, parts)
    rows = fingerprint_table(preset.name, model)
    doc: dict[str, Any] = {"preset": preset.name, "fingerprints": rows}
    if not light:
        doc["volts"] = args.volts
        if "closed" in parts:
            doc["pid_hunts"] = bool(model["pid_hunts"] == 1.0)
            doc["pid_settled7_fraction"] = model["pid_settled7_fraction"]
        if "breakaway" in parts:
            doc["breakaway_peaks_per_rev"] = int(model["breakaway_peaks"])
        if "small" in parts:
            doc["entered_s"] = {k: model[k] for k in small.ENTERED_NAMES}
            doc["declared_s"] = {k: model[k] for k in small.DECLARED_NAMES}
        if args.units_evidence:
            doc["source_gains"] = source_gains_evidence(preset, args.seed)
    hunts = light or "closed" not in parts or doc["pid_hunts"]
    doc["all_in_band"] = all(in_band(r) for r in rows) and hunts
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        for r in rows:
            flag = "ok " if in_band(r) else "OUT"
            print(
                f"{flag} {r['name']:28s} model {r['model']:<12.5g} source {r['source']:<12.5g}"
                f" ratio {r['ratio']:.3f}  band {r.get('band', '0.75-1.33')}"
            )
        for key, value in doc.get("entered_s", {}).items():
            print(f"    {key:32s} {value:.4f} s (entered the band for good)")
        for key, value in doc.get("declared_s", {}).items():
            print(f"    {key:32s} {value:.4f} s (declared met: the settle window's end)")
        if "pid_hunts" in doc:
            print(
                f"ZN PID hunts: {doc['pid_hunts']}  (volts at the {args.volts});"
                f" settles to tol 7 in {doc['pid_settled7_fraction']:.0%} of the seeded records"
            )
            for volts, ev in doc.get("source_gains", {}).items():
                print(f"source gains as {volts} volts: {ev}")
    return 0
