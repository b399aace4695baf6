"""One job of the study: one method at one tolerance, cold start, ``settles`` references.

Everything runs through :class:`aicd.engine.link.LocalEngineLink`, i.e. the daemon's own
engine and control-law code on the simulated plant in virtual time. Cold starts, as in
the source:

* ``aic``: an empty map; the engine's ``map.train`` applies the training pulses open
  loop and builds the map (chapter 4.6), then learning runs on every pulse.
* ``yt-output``, ``yt-input``, ``yt-mrac``: ``b = 1e-7 counts/µs²``.
* ``fixed``: ``b`` = mean of the last 100 of 1000 output-STR estimates, the STR run on
  this plant through the engine (a separate random trajectory) and its ``(u, δ)`` pulse
  records replayed through :func:`aicd.control.fixed_law.fixed_b_from_output_str`.
* ``pid``: Ziegler–Nichols gains from the P-only stability boundary found on this model
  (:func:`zn_gains`), at most ``pid_cap_s`` per reference.
* ``hybrid``: that ZN PID for the approach, its hand-over rule and AIC part from the
  defaults (aicd.control.hybrid); the AIC part trains as AIC does.
* any other trainable law (``aic-pos``, ``aic-brake``, ``aic-mixed``): its own training.

A trajectory starts with an unmeasured move to a random start position; each of the
``settles`` following references is one measurement (a :class:`SettleRecord`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

from aicd.bench.jobs import JobSpec
from aicd.bench.settling import SettleRecord
from aicd.bench.trajectory import random_references
from aicd.config import AicdConfig, DriverSection
from aicd.control import registry
from aicd.control.config import ControllerConfig, YTConfig
from aicd.control.factory import make_controller
from aicd.control.fixed_law import fixed_b_from_output_str
from aicd.engine.config import EngineConfig
from aicd.engine.link import LocalEngineLink

#: Beyond the source: AIC variants the study can run beside the six methods (``--methods
#: aic,aic-enhanced-log``). Each is an AIC law with other settings, named after what
#: differs from ``aic``; it runs in the engine under its own name and its records
#: carry that name.
AIC_VARIANTS: dict[str, dict[str, Any]] = {
    "aic-enhanced-log": {"distribution": "enhanced-log"},  # exact pass-through under log-log
    "aic-enhanced-lookup-xi": {"distribution": "enhanced-lookup-xi"},  # the lookup's ξ
    "aic-pchip": {"interp": "pchip"},
    "aic-lam-0.3": {"lam": 0.3},
}
#: the variants' earlier names (docs/study/PROVENANCE.md's commands use them)
VARIANT_ALIASES: dict[str, str] = {
    "aic-log": "aic-enhanced-log",
    "aic-lookup-xi": "aic-enhanced-lookup-xi",
    "aic-fast": "aic-lam-0.3",
}

FIXED_INIT_PULSES = 1000
FIXED_INIT_LAST = 100
STUDY_N_MAX = 200  # the source: n_max "between 20 and 200"; its study's upper end


#: Y&T free parameters, chosen on the model by ``aicbench tune-yt`` (seed 1001, tol 1,
#: lowest booked mean over the λ1 sweep x Kc grid; docs/study/tune-yt.json and
#: docs/study/yt-lambda1-sweep.md). The library defaults stay the source-neutral ones.
YT_TUNED: dict[str, dict[str, float]] = {
    "yt-output": {"lambda1": 0.01, "kc": 1.0},
    "yt-input": {"lambda1": 0.02, "kc": 0.85},
    "yt-mrac": {"mrac_f_gain": 1e5, "mrac_k_gain": 0.1, "kc": 0.7},
}


def study_config(
    preset: str,
    method: str,
    seed: int,
    *,
    pid_cap_s: float = 2.0,
    yt: dict[str, float] | None = None,
) -> AicdConfig:
    """The engine config of one study run: the sim plant in virtual time, no watchdog."""
    if yt is None:
        yt = YT_TUNED.get(method, YT_TUNED["yt-output"] if method == "fixed" else {})
    return AicdConfig(
        driver=DriverSection(
            name="sim", params={"preset": preset, "seed": seed, "clock": "virtual"}
        ),
        engine=EngineConfig(pid_max_s=pid_cap_s, watchdog_ms=0),
        controller=ControllerConfig(method=method, n_max=STUDY_N_MAX, yt=YTConfig(**yt)),
    )


@functools.cache
def zn_gains(preset: str) -> tuple[float, float, float]:
    """(Ku [V/count], Pu [s], volts_full_scale [V]) found on the model by P-only search."""
    from aicd.bench.calibrate import study_zn_boundary

    return study_zn_boundary(preset)


def laws_for(spec: JobSpec) -> dict[str, Any]:
    from aicd.control.pid import PID

    if spec.method == "pid":
        ku, pu, vfs = zn_gains(spec.preset)
        return {"pid": PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)}
    if spec.method == "fixed":
        return {"fixed": make_controller("fixed", b=fixed_law_b(spec))}
    if spec.method == "hybrid":  # its approach is the study's ZN PID (as aicbench hybrid-sweep)
        from aicd.control.hybrid import Hybrid
        from aicd.control.pid import PID

        cfg = study_config(spec.preset, spec.method, spec.seed, pid_cap_s=spec.pid_cap_s)
        law = registry.build_law("hybrid", cfg.controller)
        assert isinstance(law, Hybrid)
        ku, pu, vfs = zn_gains(spec.preset)
        zn = PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)
        return {"hybrid": Hybrid(zn, law.impulse_phase(), law.hand_over())}
    if spec.method in AIC_VARIANTS:
        return {spec.method: make_controller("aic", **AIC_VARIANTS[spec.method])}
    if spec.method not in registry.BUILTIN:  # a plug-in law, with its defaults
        cfg = study_config(spec.preset, spec.method, spec.seed, pid_cap_s=spec.pid_cap_s)
        return {spec.method: registry.build_law(spec.method, cfg.controller)}
    return {}


def fixed_law_b(spec: JobSpec) -> float:
    """The fixed law's ``b``: replay 1000 output-STR pulse records from this plant."""
    seed = spec.seed ^ 0x5F5F
    link = LocalEngineLink(
        study_config(spec.preset, "yt-output", seed, yt=YT_TUNED["yt-output"]), samples=False
    )
    link.start()
    pairs: list[tuple[float, float]] = []
    refs = random_references(100_000, seed)
    try:
        for r in refs:
            link.move(int(r), 0, "yt-output")
            for ev in link.poll_events(1_000_000):
                if ev.get("ev") == "pulse" and not ev.get("late"):
                    p = float(ev["p_us"])
                    pairs.append((math.copysign(p * p, p), float(ev["e_i"]) - float(ev["e_f"])))
            if len(pairs) >= FIXED_INIT_PULSES:
                break
    finally:
        link.stop()
    str_params: dict[str, Any] = dict(YT_TUNED["yt-output"])
    init = fixed_b_from_output_str(
        pairs, n_iter=FIXED_INIT_PULSES, n_last=FIXED_INIT_LAST, **str_params
    )
    return float(init.b)


def measure(
    link: LocalEngineLink,
    method: str,
    tol: int,
    refs: Sequence[int],
    progress: Callable[[int], None] = lambda n: None,
    law: str | None = "",
) -> list[SettleRecord]:
    """Move to ``refs[0]`` (unmeasured), then measure one settle per later reference.

    ``law``: the engine law the moves name: ``""`` = ``method`` itself;
    None = the engine's configured method (:func:`run_job` configures the job's law)."""
    if law == "":
        law = method
    first = link.move(int(refs[0]), tol, law)
    link.poll_events(1_000_000)
    y = int(first["y"])
    records: list[SettleRecord] = []
    for i, r in enumerate(refs[1:]):
        t0 = link.now_s
        done = link.move(int(r), tol, law)
        link.poll_events(1_000_000)
        settling = done.get("settling_s")
        met = bool(done["met"]) and isinstance(settling, int | float)
        records.append(
            SettleRecord(
                method=method,
                tol=tol,
                index=i,
                start_counts=y,
                reference=int(r),
                step_counts=int(r) - y,
                met=met,
                settling_s=float(settling) if met and settling is not None else math.nan,
                pulses=int(done.get("pulses", 0)),
                duration_s=link.now_s - t0,
            )
        )
        y = int(done["y"])
        progress(1)
    return records


def train_cold(link: LocalEngineLink, method: str = "aic") -> dict[str, Any]:
    """A trainable law's cold start: the open-loop training pulses of the engine's law
    ``method``; return their ``done`` event."""
    cmd: dict[str, Any] = {"cmd": "map.train", "id": "train"}
    if method != "aic":
        cmd["method"] = method
    link.post(cmd)
    link.run()
    trained = [e for e in link.poll_events(1_000_000) if e.get("cmd_id") == "train"]
    done = [e for e in trained if e.get("ev") == "done" and e.get("met")]
    if not done:
        raise RuntimeError(f"AIC training failed: {trained[-1:]}")
    return done[-1]


def run_job(spec: JobSpec, progress: Callable[[int], None]) -> list[SettleRecord]:
    law = spec.method
    base = "aic" if spec.method in AIC_VARIANTS else spec.method
    cfg = study_config(spec.preset, base, spec.seed, pid_cap_s=spec.pid_cap_s)
    link = LocalEngineLink(cfg, laws=laws_for(spec), samples=False)
    link.start()
    try:
        if registry.plugin(base).kind in ("trainable", "hybrid"):  # a hybrid's AIC part too
            train_cold(link, law)
        refs = [int(r) for r in random_references(spec.settles, spec.seed)]
        return measure(link, spec.method, spec.tol, refs, progress, None if law == base else law)
    finally:
        link.stop()
