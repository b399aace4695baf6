"""The oracle: real engine and plant in virtual time (deterministic), and its search math."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aicd.bench.jobs import JobSpec
from aicd.bench.oracle_clone import ENGINE_SLOT, OracleUnavailable, Outcome, clone_source_for
from aicd.bench.oracle_job import OracleLink, check_predictions, run_detailed, run_job
from aicd.bench.oracle_law import OracleLaw, Prediction, build_oracle
from aicd.bench.study_job import study_config
from aicd.control.protocols import LawContext
from aicd.engine import kernels as K
from aicd.engine.link import LocalEngineLink

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("tol", [0, 1, 10])
def test_every_prediction_is_the_engines_outcome_and_one_pulse_settles(tol: int) -> None:
    res = run_detailed(JobSpec("ecp220", "oracle", tol, 5, seed=20 + tol), lambda n: None)
    assert len(res.records) == 5
    # one prediction per closed-loop pulse, each equal to what the engine then reported
    # (y_f, settle sample, pulse, settling time)
    assert res.check.mismatches == []
    assert res.check.events == res.status["decisions"] == res.check.matches >= 6
    assert res.status["prediction_matches"] == res.check.events  # observe agreed too
    assert res.status["unreachable"] == 0
    assert len(res.windows_us) == res.check.events and min(res.windows_us) > 1.0
    for p in res.predictions:
        assert p.window_us is not None and p.window_us[0] <= abs(p.outcome.p_us) <= p.window_us[1]
    for r in res.records:  # every band was reachable here: one pulse, settled
        assert r.met and r.pulses == 1, r
        assert 0.0 < r.settling_s <= r.duration_s


def test_oracle_job_is_deterministic_and_shares_the_study_trajectory() -> None:
    from aicd.bench.study_job import run_job as study_run_job

    spec = JobSpec("ecp220", "oracle", 2, 3, seed=9)
    a, b = run_job(spec, lambda n: None), run_job(spec, lambda n: None)
    assert a == b
    aic = study_run_job(JobSpec("ecp220", "aic", 2, 3, seed=9), lambda n: None)
    assert [r.reference for r in a] == [r.reference for r in aic]
    assert [r.method for r in a] == ["oracle"] * 3
    # the limit: never slower than AIC on the same references
    assert all(o.settling_s <= x.settling_s for o, x in zip(a, aic, strict=True))


def test_replay_leaves_the_engine_and_plant_untouched_and_refuses_bad_pulses() -> None:
    link = LocalEngineLink(study_config("ecp220", ENGINE_SLOT, 3), samples=False)
    link.start()
    try:
        link.post({"cmd": "pulses", "id": "p", "pulses_us": [4000.0]})
        link.run()
        src = clone_source_for(link.engine)
        before = (link.engine.si.copy(), link.engine.sf.copy(), link.driver.plant.state.copy())
        src.snapshot()
        first = src.replay(5000.0)
        assert first.event == "settled" and first.y_f_counts != int(link.engine.si[K.I_Y])
        assert src.replay(5000.0) == first  # a replay starts from the snapshot every time
        with pytest.raises(ValueError, match="finite number of µs"):
            src.replay(math.nan)
        after = (link.engine.si, link.engine.sf, link.driver.plant.state)
        for x, y in zip(before, after, strict=True):
            assert np.array_equal(x, y, equal_nan=True)
        # and the real pulse then does what the replay said
        link.post({"cmd": "pulses", "id": "q", "pulses_us": [5000.0]})
        link.run()
        evs = link.poll_events(1000)
        pulse = next(e for e in evs if e.get("ev") == "pulse" and e.get("cmd_id") == "q")
        assert pulse["y_f"] == first.y_f_counts and pulse["t_s"] == first.settle_ns * 1e-9
    finally:
        link.stop()


def test_a_driver_that_cannot_be_cloned_is_refused_by_name() -> None:
    from aicd.config import load_config

    loaded = load_config(ROOT / "config" / "ecp220-isa-emulated.yaml")
    link = LocalEngineLink(loaded, samples=False)
    with pytest.raises(OracleUnavailable, match=r"clonable simulated plant.*'ecp220-isa'"):
        build_oracle(link.engine)
    with pytest.raises(OracleUnavailable, match="'ecp220-isa'"):
        OracleLink(loaded, samples=False)
    assert isinstance(OracleUnavailable("x"), ValueError)


def test_a_failing_clone_ends_the_move_with_the_actuator_at_zero() -> None:
    link = OracleLink(study_config("ecp220", ENGINE_SLOT, 4), samples=False)

    def broken(p_us: float) -> Outcome:
        raise RuntimeError("clone lost")

    link.oracle.source.replay = broken  # type: ignore[method-assign]
    link.start()
    try:
        done = link.move(500, 0, "oracle")
        assert done["met"] is False and "clone lost" in done["reason"]
        assert link.engine.sf[K.F_OUT] == 0.0 and link.engine.sf[K.F_OUT_W] == 0.0
        assert link.driver.effort == 0.0
    finally:
        link.stop()


def test_the_prediction_check_can_fail() -> None:
    preds = _predictions(JobSpec("ecp220", "oracle", 0, 1, seed=5))
    honest = [
        {"ev": "pulse", "y_f": p.outcome.y_f_counts, "t_s": p.outcome.settle_ns * 1e-9,
         "p_us": p.outcome.p_us}
        for p in preds
    ]  # fmt: skip
    assert check_predictions(honest, preds).matches == len(preds) >= 1
    off_by_one = [{**e, "y_f": e["y_f"] + 1} for e in honest]
    check = check_predictions(off_by_one, preds)
    assert check.matches == 0 and len(check.mismatches) == len(preds)
    assert "y_f" in check.mismatches[0]["why"]
    assert (
        "2 pulses for 1 predictions"
        in check_predictions(honest * 2, preds[:1]).mismatches[0]["why"]
    )


def _predictions(spec: JobSpec) -> list[Prediction]:
    link = OracleLink(study_config(spec.preset, ENGINE_SLOT, spec.seed), samples=False)
    link.start()
    try:
        link.move(300, spec.tol, "oracle")
    finally:
        link.stop()
    return link.oracle.predictions


# -- the search on a plant of known shape (the math alone) --------------------------------


class CurveSource:
    """A clone source with displacement d(p) = b·max(0, p - p0)² counts and a settle time
    that falls with p: the search's answer is known in closed form."""

    def __init__(self, tol: float, b: float = 1e-5, p0: float = 1000.0, gap: bool = False):
        self.tol, self.b, self.p0, self.gap = tol, b, p0, gap
        self.y = 0
        self.max_pulse_us = 2e6
        self.calls = 0

    def snapshot(self) -> int:
        return 0

    def tolerance_counts(self) -> float:
        return self.tol

    def reference_applied_ns(self) -> int:
        return 0

    def replay(self, p_us: float) -> Outcome:
        self.calls += 1
        d = self.b * max(0.0, abs(p_us) - self.p0) ** 2
        if self.gap and d > 95:  # a jump over the band: no pulse lands at 100 +- 1
            d += 10
        y = self.y + int(math.copysign(math.floor(d), p_us))
        t_in = int(1e9 - abs(p_us) * 1e3)  # longer pulse, earlier entry
        return Outcome(p_us, y, 2_000_000_000, t_in, "settled")


def test_search_lands_and_takes_the_earliest_settling_pulse_of_the_window() -> None:
    src = CurveSource(tol=1.0)
    law = OracleLaw(src, resolution_us=0.25, scan_points=8)
    p = law.next_pulse(LawContext.at_error(100.0))
    # lands: floor(b (p - p0)^2) in [99, 101]; the window's top is where floor(d) = 101
    # ends, b (p - p0)^2 = 102: the earliest settling pulse is at that edge
    top = 1000.0 + math.sqrt(102 / 1e-5)
    assert 99 <= math.floor(1e-5 * (p - 1000.0) ** 2) <= 101
    assert top - 0.25 <= p < top
    assert law.predictions[-1].lands and law.predictions[-1].settling_s == pytest.approx(
        1.0 - p * 1e-6
    )
    assert law.status()["replays"] == src.calls
    q = law.next_pulse(LawContext.at_error(-100.0))  # negative errors: a negative pulse
    assert q == pytest.approx(-p)


def test_search_gives_the_nearest_pulse_when_the_band_is_out_of_reach() -> None:
    src = CurveSource(tol=1.0, gap=True)
    law = OracleLaw(src, resolution_us=0.25)
    p = law.next_pulse(LawContext.at_error(100.0))
    assert law.unreachable == 1 and not law.predictions[-1].lands
    assert abs(100 - law.predictions[-1].outcome.y_f_counts) <= 6 and p > 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"resolution_us": 0.0}, "resolution_us must be > 0"), ({"scan_points": 1}, "scan_points")],
)
def test_bad_search_settings_are_refused(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        OracleLaw(CurveSource(tol=0.0), **kwargs)  # type: ignore[arg-type]


def test_cli_refuses_bad_arguments_before_running() -> None:
    import subprocess
    import sys

    base = [sys.executable, "-m", "aicd.cli.aicbench_main", "oracle"]
    proc = subprocess.run([*base, "--tolerances", "0,x"], capture_output=True, text=True)
    assert proc.returncode != 0 and "expected integers >= 0" in proc.stderr
    proc = subprocess.run([*base, "--references", "0"], capture_output=True, text=True)
    assert proc.returncode != 0 and "--references 0: expected >= 1" in proc.stderr
    proc = subprocess.run([*base, "--scan-points", "1"], capture_output=True, text=True)
    assert proc.returncode != 0 and "--scan-points 1: expected >= 2" in proc.stderr
    proc = subprocess.run([*base, "--preset", "no-such-rig"], capture_output=True, text=True)
    assert proc.returncode == 2 and "plant preset 'no-such-rig'" in proc.stderr
    assert "Traceback" not in proc.stderr
