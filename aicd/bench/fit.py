"""``aicbench fit``: fit the plant preset's parameters to the source's fingerprints.

No hand-tweaking: the fitted numbers in ``drivers/sim/preset_files/*.yaml`` are what this script
wrote. The experiments are those of :mod:`aicd.bench.calibrate` at reduced resolution.

Loss (minimised by scipy's Nelder-Mead on the unconstrained knob vector x)::

    L(x) = sum_open   hinge(|log ratio|, 0.05)^2       open-loop fingerprints (band +-0.29)
         + sum_closed w_closed * hinge(|log ratio|, 0.35)^2   closed-loop (band +-0.69)
         + w_hunt * [ZN PID does not hunt]             (Armstrong-Helouvry & Amin 1996)
         + w_hunt * (share of the seeded ZN records that settle to tol 7: the rig's never did;
                     the one term that costs inside its band, so the fit moves away from
                     the flag's edge rather than stopping on it)
         + 25 for every fingerprint that could not be measured (NaN)

with hinge(a, m) = max(0, a - m): inside the core of its band a fingerprint costs nothing,
so the optimiser spends its effort on the ones that are out (the closed-loop figures
are chaotic, stick-slip; chasing them to the digit would only fit noise).

Knobs (each a physical parameter; ``exp`` = log-scaled, ``sig`` = logistic in a range):

ecp220 (chapter-5 brake)
    stage ``breakaway``: load ts_nm (exp), position factor a1, phi1_rad, a2
    stage ``open`` (open-loop fingerprints only): total motor-referred inertia (exp;
    split 45 % motor, 55 % load as J_w / n^2), load tc/ts (sig 0.3..1), load sigma2
    (exp), load negative_scale (exp), motor ts (exp, tc/ts kept), belt kb (exp);
    stage ``closed`` (all fingerprints): load ws (exp), load tc/ts, motor tc/ts (sig
    0.3..1), load sigma1 (exp), total inertia: the knobs that set the Stribeck drop
    and the damping that decide whether and how far ZN PID hunts.
    stage ``small`` (all fingerprints, the small-step ones of
    :mod:`aicd.bench.small_steps` included): the amplifier's current feedback at DAC
    code 0 (exp; what the drive does after a pulse: hold 0 V, or drive the winding
    current to zero), total inertia (exp, split kept), load tc/ts (sig 0.3..1), load
    sigma2 (exp), load negative_scale (exp): the current's tail after the
    pulse decides how far a 3 ms pulse carries the load (docs/plant.md); the others
    keep the long pulses where they were. ``SHARE_KNOB`` (the motor/load inertia split)
    is available for other stages; measured, it barely moves the small steps.
    stage ``hunt`` (all fingerprints): the brake's Stribeck curve and viscous term only,
    load tc/ts (sig 0.3..1), load ws (exp), load sigma2 (exp), load negative_scale (exp):
    ZN PID's hunt has an amplitude of about (ts - tc)/K (Armstrong-Helouvry & Amin 1996), so
    the brake's Stribeck drop decides whether it leaves +-7 counts every half period as the
    rig's did (``pid_unsettled_2000_tol7``); sigma2 and the direction factor keep the long
    pulses. No shared key (motor, amplifier, belt, inertias) moves, so ``ecp220-light``
    stays fitted.
    In ``open``, ``closed``, ``small`` and ``hunt`` the load ts is rescaled so that the mean
    break-away stays where stage ``breakaway`` put it.
    The count window of ``fixed_first_pulse_10`` costs
    ``w_small * hinge(|log(d/10)|, log 1.5)^2`` (free inside 6.7..15 counts, w_small 4).
ecp220-light (chapter-4 brake): the same rig with a lighter brake, so the motor, belt,
    inertias and motor friction are copied from the fitted ``ecp220`` preset (``--shared``)
    and the brake is fitted: load ts (exp), tc/ts (sig 0.3..1), ws, sigma2,
    negative_scale (exp); plus the motor's (brush) friction level ts (exp, tc/ts kept),
    which the chapter-5 data cannot separate from the brake and which a different day
    of experiments may change.

Run long fits with ``nice`` (2 shared cores): ``nice -n 10 aicbench fit --preset ecp220``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.optimize import minimize

from aicd.bench import calibrate as cal
from aicd.bench import small_steps as small
from aicd.bench.fit_knobs import SHARED_KEYS, STAGES
from drivers.sim.presets import Preset, load_preset, preset_path

STAGE_PARTS = {
    "breakaway": ("breakaway",),
    "open": ("breakaway", "pulses", "belt"),
    "closed": ("breakaway", "pulses", "closed", "belt"),
    "small": cal.PARTS,
    "hunt": cal.PARTS,
}


OPEN_MARGIN = 0.05
CLOSED_MARGIN = 0.35
FIRST_PULSE_MARGIN = math.log(1.5)  # free inside 6.7..15 counts (the window is 3..17)


def _hinge(r: float, margin: float) -> float:
    if not (r > 0 and math.isfinite(r)):
        return 25.0
    return max(0.0, abs(math.log(r)) - margin) ** 2


def _loss_terms(
    name: str, model: dict[str, float], w_closed: float, w_hunt: float, w_small: float = 4.0
) -> tuple[float, dict[str, float]]:
    fp = cal.load_fingerprints()
    terms: dict[str, float] = {}
    if name == "ecp220-light":
        src = fp["ecp220-light"]["map_p_at_d"]
        for g in cal.MAP_GRID:
            key = f"map_p_at_d[{int(g)}]"
            r = model[key] / float(src[int(g)])
            terms[key] = _hinge(r, OPEN_MARGIN)
    else:
        src = fp["ecp220"]
        for key in cal.ECP220_NAMES:
            if key not in model:
                continue
            r = model[key] / float(src[key])
            if key == small.FIRST_PULSE:  # the count window 3..17, aimed at its core
                terms[key] = w_small * _hinge(r, FIRST_PULSE_MARGIN)
            elif key == small.PID_UNSETTLED:  # the share of seeded records that settle:
                # a flag on the median would flip at the threshold's edge, chaotically
                terms[key] = w_hunt * model.get("pid_settled7_fraction", 1.0 - model[key])
            elif key in cal.OPEN_LOOP:
                terms[key] = _hinge(r, OPEN_MARGIN)
            else:
                terms[key] = w_closed * _hinge(r, CLOSED_MARGIN)
        if "pid_hunts" in model:
            terms["hunting"] = 0.0 if model["pid_hunts"] == 1.0 else w_hunt
    # two peaks per revolution: the 2nd harmonic must be able to make a second maximum
    return float(sum(terms.values())), terms


def fit_stage(
    base: dict[str, Any],
    stage: str,
    maxiter: int,
    seed: int,
    log: Callable[[str], None],
    w_closed: float = 1.0,
    w_hunt: float = 2.0,
    checkpoint: Path | None = None,
) -> dict[str, Any]:
    knobs = STAGES[stage]
    name = str(base["name"])
    res = cal.Resolution.reduced()
    parts = STAGE_PARTS.get(stage, ())
    x0 = np.array([get(base) for _n, _s, get in knobs])
    mean_break = None
    if stage in ("open", "closed", "small", "hunt"):
        m0 = cal.measure_ecp220(Preset.model_validate(base), seed, res, parts=("breakaway",))
        mean_break = 0.5 * (m0["breakaway_at_10"] + m0["breakaway_at_2000"])
    best: dict[str, Any] = {"loss": math.inf, "d": base, "terms": {}}
    calls = [0]

    def build(x: np.ndarray) -> dict[str, Any]:
        d = copy.deepcopy(base)
        for (_n, set_, _g), xi in zip(knobs, x, strict=True):
            set_(d, float(xi))
        return d

    def f(x: np.ndarray) -> float:
        calls[0] += 1
        d = build(x)
        try:
            pre = Preset.model_validate(d)
        except ValueError:
            return 1e3
        if name == "ecp220-light":
            model = cal.measure_light(pre, seed, res)
        else:
            if mean_break is not None:
                # keep the break-away level of stage 1: rescale the load ts (and tc)
                mb = cal.measure_ecp220(pre, seed, res, parts=("breakaway",))
                now = 0.5 * (mb["breakaway_at_10"] + mb["breakaway_at_2000"])
                tm = float(d["motor_friction"]["ts_nm"])
                scale = max(0.05, (mean_break - tm) / max(1e-6, now - tm))
                d["load_friction"]["ts_nm"] = float(d["load_friction"]["ts_nm"]) * scale
                d["load_friction"]["tc_nm"] = float(d["load_friction"]["tc_nm"]) * scale
                try:
                    pre = Preset.model_validate(d)
                except ValueError:
                    return 1e3
            model = cal.measure_ecp220(pre, seed, res, parts=parts)
        loss, terms = _loss_terms(name, model, w_closed, w_hunt)
        if loss < best["loss"]:
            best.update(loss=loss, d=d, terms=terms)
            if checkpoint is not None:
                write_preset(d, checkpoint, f"# checkpoint of aicbench fit, loss {loss:.5g}\n")
            log(
                f"[{stage} {calls[0]}] loss {loss:.4f} "
                + json.dumps({k: round(v, 4) for k, v in terms.items()})
            )
        return loss

    simplex = [x0]
    for i in range(len(x0)):
        step = np.zeros(len(x0))
        step[i] = 0.25 if abs(x0[i]) > 0.05 or "a" in knobs[i][0] else 0.1
        simplex.append(x0 + step)
    minimize(
        f,
        x0,
        method="Nelder-Mead",
        options={
            "maxfev": maxiter,
            "initial_simplex": np.array(simplex),
            "xatol": 1e-3,
            "fatol": 1e-4,
        },
    )
    return dict(best["d"])


def _round(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _round(v) for k, v in d.items()}
    if isinstance(d, float):
        return float(f"{d:.6g}")
    return d


def write_preset(d: dict[str, Any], path: Path, header: str) -> None:
    text = yaml.safe_dump(_round(d), sort_keys=False)
    path.write_text(header + text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="ecp220", help="preset to start from and rewrite")
    parser.add_argument(
        "--stages", default=None, help="comma-separated stages (default: all for the preset)"
    )
    parser.add_argument("--maxfev", type=int, default=300, help="evaluations per stage")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--output", default=None, help="write here instead of the preset file")
    parser.add_argument("--w-closed", type=float, default=1.0)
    parser.add_argument(
        "--shared",
        default="ecp220",
        help="for ecp220-light: preset whose motor/belt/inertia/motor friction are copied"
        " ('' = none)",
    )
    parser.add_argument("--w-hunt", type=float, default=2.0)


def run(args: argparse.Namespace) -> int:
    path = preset_path(args.preset)
    d = yaml.safe_load(path.read_text())
    load_preset(path)  # validate the start
    name = str(d["name"])
    default = ["light"] if name == "ecp220-light" else ["breakaway", "open", "closed"]
    if name == "ecp220-light" and args.shared:
        shared = yaml.safe_load(preset_path(args.shared).read_text())
        for key in SHARED_KEYS:
            d[key] = copy.deepcopy(shared[key])
    stages = args.stages.split(",") if args.stages else default
    t0 = time.time()

    def log(msg: str) -> None:
        print(f"{time.time() - t0:7.1f}s {msg}", file=sys.stderr, flush=True)

    for st in stages:  # validate all first
        if st not in STAGES:
            print(f"aicbench fit: unknown stage {st!r} (expected one of {sorted(STAGES)})")
            return 2
    out = Path(args.output) if args.output else path
    ckpt = Path(tempfile.gettempdir()) / f"aicbench-fit-{name}.checkpoint.yaml"
    log(f"best-so-far checkpoints: {ckpt}")
    for st in stages:
        d = fit_stage(d, st, args.maxfev, args.seed, log, args.w_closed, args.w_hunt, ckpt)
    header = (
        f"# ECP Model 220 preset {name!r}. SI units; load-side values in the load frame.\n"
        f"# Written by `aicbench fit --preset {args.preset}` (stages {','.join(stages)},"
        f" seed {args.seed}); do not hand-edit the fitted values.\n"
    )
    write_preset(d, out, header)
    log(f"wrote {out}")
    return 0
