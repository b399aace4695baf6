"""The oracle as a study job: the study's trajectory and plant seed, every prediction checked.

A job is :func:`aicd.bench.study_job.run_job`'s, with the oracle for the law: the plant
seed ``spec.seed``, the references ``random_references(spec.settles, spec.seed)`` (the
first an unmeasured move, then one :class:`SettleRecord` per reference, by
:func:`aicd.bench.study_job.measure`), the study's engine config (n_max 200, no
watchdog). No training: the oracle needs none.

Each decision's :class:`~aicd.bench.oracle_law.Prediction` is compared with the engine's
report of the pulse it applied: ``y_f`` and the settle sample ``t_s`` of its pulse record,
and, for the reference's last pulse, the ``done`` event's ``settling_s``. A prediction
matches when all of them are equal (exactly: the replay runs the engine's own compiled
loop on a copy of its state).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from aicd.bench.jobs import JobSpec
from aicd.bench.oracle_clone import ENGINE_SLOT
from aicd.bench.oracle_law import OracleLaw, Prediction, build_oracle
from aicd.bench.settling import SettleRecord
from aicd.bench.study_job import measure, study_config
from aicd.bench.trajectory import random_references
from aicd.engine.link import LocalEngineLink

METHOD = "oracle"


class OracleLink(LocalEngineLink):
    """A study link whose ``oracle`` moves run the oracle (in :data:`ENGINE_SLOT`) and
    whose events are also kept (``kept``) for the prediction check."""

    def __init__(self, *args: Any, scan_points: int = 12, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.kept: list[dict[str, Any]] = []
        self.oracle: OracleLaw = build_oracle(self.engine, scan_points=scan_points)
        self.engine.set_law(ENGINE_SLOT, self.oracle)

    def move(
        self, reference: int, tolerance: float = 0, method: str | None = None
    ) -> dict[str, Any]:
        return super().move(reference, tolerance, ENGINE_SLOT if method == METHOD else method)

    def poll_events(self, max_events: int = 1000) -> list[dict[str, Any]]:
        out = super().poll_events(max_events)
        self.kept.extend(e for e in out if e.get("ev") in ("pulse", "done"))
        return out


@dataclass
class PredictionCheck:
    """Predictions against the engine's reports, pulse by pulse."""

    events: int = 0
    matches: int = 0
    mismatches: list[dict[str, Any]] = field(default_factory=list)

    def add(self, pred: Prediction, pulse: dict[str, Any], done: dict[str, Any] | None) -> None:
        self.events += 1
        o = pred.outcome
        why = []
        if int(pulse["y_f"]) != o.y_f_counts:
            why.append(f"y_f {pulse['y_f']} != predicted {o.y_f_counts}")
        if float(pulse["t_s"]) != o.settle_ns * 1e-9:
            why.append(f"settle sample {pulse['t_s']} s != predicted {o.settle_ns * 1e-9} s")
        if float(pulse["p_us"]) != o.p_us:
            why.append(f"pulse {pulse['p_us']} µs != chosen {o.p_us} µs")
        if done is not None and pred.lands and done.get("settling_s") != pred.settling_s:
            why.append(f"settling {done.get('settling_s')} s != predicted {pred.settling_s} s")
        if why:
            self.mismatches.append({"r": pred.r_counts, "why": "; ".join(why)})
        else:
            self.matches += 1


@dataclass
class OracleJobResult:
    records: list[SettleRecord]
    check: PredictionCheck
    status: dict[str, Any]  # the oracle's status at the end (decisions, replays, ...)
    predictions: list[Prediction]  # one per decision, in order
    wall_s: float  # wall time of the measured references (decision cost included)

    @property
    def windows_us(self) -> list[float]:
        """Each decision's landing-window width [µs] (within ``resolution_us`` per edge)."""
        return [w[1] - w[0] for p in self.predictions if (w := p.window_us) is not None]


def check_predictions(kept: list[dict[str, Any]], predictions: list[Prediction]) -> PredictionCheck:
    """Pair the closed-loop pulse records in order with the predictions; the last pulse
    before each ``done`` is checked against the done's settling time too."""
    check = PredictionCheck()
    pulses = [e for e in kept if e.get("ev") == "pulse" and not e.get("open_loop")]
    if len(pulses) != len(predictions):
        check.mismatches.append(
            {"r": None, "why": f"{len(pulses)} pulses for {len(predictions)} predictions"}
        )
    done_after: dict[int, dict[str, Any]] = {}
    last_pulse = -1
    n = 0
    for e in kept:
        if e.get("ev") == "pulse" and not e.get("open_loop"):
            last_pulse = n
            n += 1
        elif e.get("ev") == "done" and last_pulse >= 0 and last_pulse not in done_after:
            done_after[last_pulse] = e
    for i, (pred, pulse) in enumerate(zip(predictions, pulses, strict=False)):
        check.add(pred, pulse, done_after.get(i))
    return check


def run_detailed(
    spec: JobSpec, progress: Callable[[int], None], *, scan_points: int = 12
) -> OracleJobResult:
    cfg = study_config(spec.preset, ENGINE_SLOT, spec.seed, pid_cap_s=spec.pid_cap_s)
    link = OracleLink(cfg, samples=False, scan_points=scan_points)
    link.start()
    try:
        refs = [int(r) for r in random_references(spec.settles, spec.seed)]
        t0 = time.perf_counter()
        records = measure(link, METHOD, spec.tol, refs, progress)
        wall_s = time.perf_counter() - t0
    finally:
        link.stop()
    law = link.oracle
    return OracleJobResult(
        records,
        check_predictions(link.kept, law.predictions),
        law.status(),
        law.predictions,
        wall_s,
    )


def run_job(spec: JobSpec, progress: Callable[[int], None]) -> list[SettleRecord]:
    """The study's job runner for ``oracle`` (same shape as ``study_job.run_job``).

    A prediction that missed means the clone is not the engine: the job fails loudly
    rather than report a limit that is not one.
    """
    result = run_detailed(spec, progress)
    if result.check.mismatches:
        first = result.check.mismatches[0]
        raise RuntimeError(
            f"oracle job {spec.stem}: {len(result.check.mismatches)} of "
            f"{result.check.events} predictions missed the engine's outcome "
            f"(first at r={first['r']}: {first['why']}); the clone adapter "
            "(aicd/bench/oracle_clone.py) no longer mirrors the engine"
        )
    return result.records
