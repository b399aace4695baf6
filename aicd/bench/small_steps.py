"""Small-step and Table 4 fingerprints: the source's individual step responses on the model.

Part of ``aicbench calibrate`` (and of ``aicbench fit``). Source: Hakala (2005) Table 4 and
figures 32, 35 and 37, all on the chapter-5 brake. Experiments, virtual time:

``fixed_first_pulse_10`` [counts], count window 3..17 (|10 - d| <= 7)
    The fixed law's pulse for a 10-count step at the source's b = 9.839e-7 counts/µs²
    (``p = sqrt(10/b)`` = 3188 µs, full +Vsat, then 0 V) applied open loop from rest at
    ``n_start`` start positions evenly over one load revolution
    (:func:`aicd.bench.calibrate.start_positions`); the fingerprint is the mean load
    displacement. On the rig the step met tolerance 7 with this one pulse.
``<law>_settle_<step>_tol<tol>_s`` [s], closed loop, band 0.5-2.0
    ``law`` in ``aic``, ``yt_output``, ``fixed``; each runs through the daemon's engine
    (:class:`aicd.engine.link.LocalEngineLink`) on the preset, ``n_max`` 200. The figure is
    the instant the move ends: from the sample the reference is applied to the first sample
    of the final rest, the run of ``settle_samples`` identical positions after the last
    pulse that the engine declares the move met on (so ``declared - (settle_samples - 1)``
    sample periods). Why the source's Table 4 times are read this way and not as the entry
    into the band: docs/plant.md, "Small steps" (a single 3 ms pulse's motion is over about
    20 ms after the reference, the source's three 10-count figures are 24, 25 and 24 ms for
    three different pulses, and every step the model meets with its first pulse, as each of
    the source's did, enters the band at 6-8 ms).
    How the laws have learned before they are measured:

    * ``aic``: the study's cold start (the source's training pulses, default 13-point
      map, log-log, enhanced split, λ = 0.1), then ``WARMUP`` (the repetitive trajectory
      of chapter 5.3, r = [2000, 0] x 6 at tolerance 1) with learning on every pulse.
    * ``yt_output``: from b = 1e-7 with the library's source-neutral λ1 = 0.95, Kc = 1
      (the settings :func:`aicd.bench.calibrate.b_single` uses), learning on ``WARMUP``.
    * ``fixed``: b = 9.839e-7 (the source's value), no learning; ``WARMUP`` is run so the
      axis starts from the same kind of state.

    Then, still learning, the measured steps in this order: y -> 2000 at tol 7 from the
    rest y after approaching 0 at tol 1, the same at tol 0; then the 10-count
    step from each of ``SMALL_STARTS`` (a quarter revolution apart, approached at tol 1,
    not measured): from the rest position y there (the law may not meet tol 1 there: the
    fixed law limit-cycles on this model near some positions and gives up at n_max),
    y -> y + 10 at tol 7. Each 2000-count figure is the median over ``repeats``
    plant seeds (``seed``, ``seed+1``, ...), each 10-count figure the median over the
    seeds and the start positions (a single position is a draw from the brake's
    position dependence, as the source's one response was); a step that does not settle
    within ``n_max`` counts as NaN, and the median of a figure with a NaN half is NaN
    (out of band).
``<law>_entered_<step>_tol<tol>_s`` and ``<law>_declared_<step>_tol<tol>_s`` [s], diagnostics
    The same moves timed to the entry into the band for good (the engine's settling time,
    the study's definition: the first sample of the final unbroken run inside
    ``|r - y| <= tol``) and to the sample at which the engine declares the move met (the end
    of the settle window, when the source's main loop, fig. 17, reads y_f and finds
    |e| <= tol).
``pid_unsettled_2000_tol7`` [1 = never settles]
    ZN PID (the calibration's own Ku, Pu), step 0 -> 2000 over a 2.0 s record (the
    study's PID cap): settled = a final unbroken run inside ±7 that starts before 1.8 s.
    The fingerprint is 1 if at most half of six seeded records settle (the source's Table 4
    entry; :func:`aicd.bench.calibrate_closed.zn_pid_metrics`).
"""

from __future__ import annotations

import math
import statistics
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from aicd.config import AicdConfig, DriverSection
from aicd.control.config import ControllerConfig, YTConfig
from aicd.control.factory import make_controller
from aicd.engine.config import EngineConfig
from aicd.engine.link import LocalEngineLink
from drivers.sim.presets import Preset

SOURCE_FIXED_B = 9.839e-7  # counts/µs², the source's fixed law (its STR after 23 iterations)
FIRST_PULSE_STEP = 10.0
FIRST_PULSE_WINDOW = 7.0
WARMUP = (2000, 0) * 6
N_MAX = 200
LAWS = ("aic", "yt_output", "fixed")
STEPS = ((2000, 7), (2000, 0), (10, 7))
SMALL_STARTS = (0, 4000, 8000, 12000)
#: the source's Table 4 / figures 32, 35, 37 (s); PID never settles at tol 7
SETTLE_NAMES = tuple(f"{law}_settle_{step}_tol{tol}_s" for law in LAWS for step, tol in STEPS)
#: the same moves timed to the entry into the band for good and to the sample at which the
#: engine declares them met (diagnostics, not fingerprints)
ENTERED_NAMES = tuple(n.replace("_settle_", "_entered_") for n in SETTLE_NAMES)
DECLARED_NAMES = tuple(n.replace("_settle_", "_declared_") for n in SETTLE_NAMES)
PID_UNSETTLED = "pid_unsettled_2000_tol7"
FIRST_PULSE = "fixed_first_pulse_10"
NAMES = (FIRST_PULSE, *SETTLE_NAMES, PID_UNSETTLED)


def first_pulse_us(b: float = SOURCE_FIXED_B, step: float = FIRST_PULSE_STEP) -> float:
    """The fixed law's pulse ``sqrt(|e|/b)`` [µs] for a step of ``step`` counts."""
    return math.sqrt(step / b)


def first_pulse_in_window(d_counts: float) -> bool:
    return math.isfinite(d_counts) and abs(d_counts - FIRST_PULSE_STEP) <= FIRST_PULSE_WINDOW


def _config(preset_path: str, method: str, seed: int) -> AicdConfig:
    return AicdConfig(
        driver=DriverSection(
            name="sim", params={"preset": preset_path, "seed": seed, "clock": "virtual"}
        ),
        engine=EngineConfig(pid_max_s=2.0, watchdog_ms=0),
        controller=ControllerConfig(method=method, n_max=N_MAX, yt=YTConfig()),
    )


def _train(link: LocalEngineLink) -> None:
    link.post({"cmd": "map.train", "id": "train"})
    link.run()
    done = [e for e in link.poll_events(1_000_000) if e.get("ev") == "done"]
    if not done or not done[-1].get("met"):
        raise RuntimeError(f"AIC training failed: {done[-1:]}")


def _settling(done: dict[str, Any]) -> float:
    s = done.get("settling_s")
    return float(s) if bool(done["met"]) and isinstance(s, int | float) else math.nan


def rest_s(declared_s: float, settle_samples: int, sample_s: float) -> float:
    """The first sample of the final rest, from the instant the move was declared met: the
    engine declares it on the last of ``settle_samples`` identical samples [s]."""
    return declared_s - (settle_samples - 1) * sample_s


def law_run(preset_path: str, law: str, seed: int) -> dict[str, list[float]]:
    """One learned run of ``law`` (see the module header); settling times [s], NaN = unmet."""
    method = law.replace("_", "-")
    laws: dict[str, Any] = {}
    if law == "fixed":
        laws = {"fixed": make_controller("fixed", b=SOURCE_FIXED_B)}
    cfg = _config(preset_path, method, seed)
    settle_samples, sample_s = cfg.engine.settle_samples, 1.0 / cfg.engine.sample_rate_hz
    link = LocalEngineLink(cfg, laws=laws, samples=False)
    link.start()
    out: dict[str, list[float]] = {}
    try:
        if law == "aic":
            _train(link)
        for r in WARMUP:
            link.move(r, 1, method)
        for step, tol in STEPS:  # a 2000-count step is 0 -> 2000 (the trajectory's)
            starts = SMALL_STARTS if step == 10 else (0,)
            name = f"{law}_settle_{step}_tol{tol}_s"
            rests = out.setdefault(name, [])
            entered = out.setdefault(name.replace("_settle_", "_entered_"), [])
            declared = out.setdefault(name.replace("_settle_", "_declared_"), [])
            for s0 in starts:
                y = int(link.move(s0, 1, method)["y"])  # at rest (met or given up)
                link.poll_events(1_000_000)
                # an idle engine applies a reference at its next sample (engine/references.py)
                t_ref = link.now_s + sample_s
                done = link.move(y + step, tol, method)
                pulses = [e for e in link.poll_events(1_000_000) if e.get("ev") == "pulse"]
                entered.append(_settling(done))
                met = math.isfinite(entered[-1])
                declared.append(float(done["t"]) - t_ref if met else math.nan)
                # a last settle that timed out never saw the load at rest: no rest instant
                timed_out = bool(pulses) and bool(pulses[-1].get("settle_timeout"))
                rest = math.nan if timed_out else rest_s(declared[-1], settle_samples, sample_s)
                rests.append(rest)
            link.move(0, 1, method)
            link.poll_events(1_000_000)
    finally:
        link.stop()
    return out


def _median(values: list[float]) -> float:
    """The upper median (the middle value, or the upper of the two middle ones), NaN
    sorted last: a majority of unmet runs gives NaN."""
    key = sorted(values, key=lambda v: (not math.isfinite(v), v))
    return float(key[len(key) // 2]) if key else math.nan


def law_settle_times(preset: Preset, seed: int, repeats: int) -> dict[str, float]:
    """Median over ``repeats`` plant seeds of every ``<law>_settle_*`` figure."""
    with tempfile.TemporaryDirectory(prefix="aicbench-small-") as tmp:
        path = Path(tmp) / f"{preset.name}.yaml"
        path.write_text(yaml.safe_dump(preset.model_dump(mode="json"), sort_keys=False))
        runs = [law_run(str(path), law, seed + k) for law in LAWS for k in range(repeats)]
    names = (*SETTLE_NAMES, *ENTERED_NAMES, *DECLARED_NAMES)
    return {name: _median([v for r in runs for v in r.get(name, [])]) for name in names}


def pid_settled(y: np.ndarray, r: float, tol: float, sample_s: float, last_start_s: float) -> bool:
    """A final unbroken run inside ``±tol`` of ``r`` that starts before ``last_start_s``."""
    inside = np.abs(r - y) <= tol
    if not inside[-1]:
        return False
    outside = np.flatnonzero(~inside)
    start = int(outside[-1]) + 1 if outside.size else 0
    return start * sample_s < last_start_s


def tol7_verdict(settled: list[float]) -> tuple[float, float]:
    """(share of the records that settle, the fingerprint): 1.0 when at most half of the
    seeded ZN PID records settle to tol 7 (:func:`pid_settled`; the rig's never did)."""
    if not settled:
        return math.nan, math.nan
    share = float(statistics.mean(settled))
    return share, float(share <= 0.5)


#: ``aicbench calibrate --small-step-sensitivity``: one physical parameter changed at a time
#: (section, key, factor or value); "=" sets a value, "*" multiplies. The motor share moves
#: the motor/load split of the total motor-referred inertia; "motor_friction.ts_nm=0.06"
#: moves friction from the brake to the motor brushes with the total break-away kept.
SENSITIVITY: tuple[tuple[str, str, str, float], ...] = (
    ("as given", "", "", 0.0),
    ("motor share of inertia 0.70", "inertia", "share", 0.70),
    ("motor share of inertia 0.85", "inertia", "share", 0.85),
    ("belt kb x 0.5", "belt", "kb_n_per_m*", 0.5),
    ("load ws x 16", "load_friction", "ws_rad_per_s*", 16.0),
    ("load ws x 48", "load_friction", "ws_rad_per_s*", 48.0),
    ("motor brushes 0.06 Nm (brake less)", "motor_friction", "ts_nm=", 0.06),
    ("amplifier k0 = 2 V/A", "amplifier", "zero_command_current_gain_v_per_a=", 2.0),
    ("amplifier k0 = 10 V/A", "amplifier", "zero_command_current_gain_v_per_a=", 10.0),
    ("amplifier k0 = 100 V/A", "amplifier", "zero_command_current_gain_v_per_a=", 100.0),
)
SENSITIVITY_PULSES_US = (3188.0, 7594.0, 33500.0, 196500.0)  # ~10, 100, 1000, 1e4 counts


def sensitivity_variant(base: dict[str, Any], section: str, key: str, x: float) -> Preset:
    """``base`` (a preset document) with one parameter changed (see ``SENSITIVITY``)."""
    import copy

    d = copy.deepcopy(base)
    n2 = (float(d["belt"]["rw_m"]) / float(d["belt"]["rm_m"])) ** 2
    if section == "inertia":
        j = float(d["motor"]["jm_kgm2"]) + float(d["jw_kgm2"]) / n2
        d["motor"]["jm_kgm2"] = x * j
        d["jw_kgm2"] = (1.0 - x) * j * n2
    elif key.endswith("*"):
        d[section][key[:-1]] = float(d[section][key[:-1]]) * x
    elif section == "motor_friction":
        mf, lf = d["motor_friction"], d["load_friction"]
        ratio = float(mf["tc_nm"]) / float(mf["ts_nm"])
        moved = x - float(mf["ts_nm"])
        scale = 1.0 - moved * math.sqrt(n2) / float(lf["ts_nm"])  # brake less, load frame
        mf["ts_nm"], mf["tc_nm"] = x, ratio * x
        lf["ts_nm"], lf["tc_nm"] = float(lf["ts_nm"]) * scale, float(lf["tc_nm"]) * scale
    elif section:
        d[section][key[:-1]] = x
    return Preset.model_validate(d)
