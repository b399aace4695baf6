"""Study jobs through the real engine and plant in virtual time (small, deterministic)."""

from __future__ import annotations

import math

from aicd.bench.jobs import JobSpec
from aicd.bench.study_job import run_job


def test_aic_job_settles_every_reference_and_is_deterministic() -> None:
    spec = JobSpec("ecp220", "aic", 1, 6, seed=42)
    a = run_job(spec, lambda n: None)
    b = run_job(spec, lambda n: None)
    assert a == b
    assert len(a) == 6
    assert all(r.met and 0.0 <= r.settling_s <= r.duration_s for r in a)
    assert all(abs(r.step_counts) <= 16000 for r in a)
    assert all(r.pulses >= 1 for r in a if abs(r.step_counts) > 1)


def test_pid_job_is_capped_and_counts_unsettled_honestly() -> None:
    spec = JobSpec("ecp220", "pid", 0, 3, seed=7, pid_cap_s=0.5)
    recs = run_job(spec, lambda n: None)
    assert len(recs) == 3
    for r in recs:
        assert r.pulses == 0
        assert r.duration_s <= 0.5 + 1e-3
        assert r.met == math.isfinite(r.settling_s)


def test_aic_variant_runs_the_aic_law_with_its_settings() -> None:
    from aicd.bench.study_job import laws_for

    spec = JobSpec("ecp220", "aic-enhanced-lookup-xi", 2, 3, seed=5)
    laws = laws_for(spec)
    assert list(laws) == ["aic-enhanced-lookup-xi"]
    assert next(iter(laws.values())).distribution == "enhanced-lookup-xi"
    recs = run_job(spec, lambda n: None)
    assert [r.method for r in recs] == ["aic-enhanced-lookup-xi"] * 3
    assert all(r.met for r in recs)
    # the same trajectory under the source's split: the variant changed the run
    base = run_job(JobSpec("ecp220", "aic", 2, 3, seed=5), lambda n: None)
    assert [r.reference for r in base] == [r.reference for r in recs]
    assert [r.pulses for r in base] != [r.pulses for r in recs]


def test_hybrid_job_approaches_with_the_study_pid_and_trains_its_aic_part() -> None:
    from aicd.bench.study_job import laws_for, zn_gains
    from aicd.control.hybrid import DEFAULT_BAND_COUNTS, Hybrid
    from aicd.control.pid import PID

    spec = JobSpec("ecp220", "hybrid", 0, 3, seed=5)
    (law,) = laws_for(spec).values()
    assert isinstance(law, Hybrid) and law.hand_over().band_counts == DEFAULT_BAND_COUNTS
    ku, pu, vfs = zn_gains("ecp220")
    zn = PID.from_ziegler_nichols(ku, pu, volts_full_scale=vfs)
    assert law.sample_phase().status() == zn.status()  # the gains the pid method runs with
    recs = run_job(JobSpec("ecp220", "hybrid", 0, 5, seed=5), lambda n: None)
    # pulses after the hand-over: the AIC part was trained (untrained, its map is empty
    # and it decides no pulse: every reference the PID leaves ends unsettled)
    assert sum(r.pulses >= 1 for r in recs) >= 2, recs


def test_study_cli_refuses_unknown_methods_and_bad_tolerances(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import subprocess
    import sys

    base = [sys.executable, "-m", "aicd.cli.aicbench_main", "study", "--out", str(tmp_path)]
    proc = subprocess.run([*base, "--methods", "aic,magic"], capture_output=True, text=True)
    assert proc.returncode != 0 and "unknown method(s) ['magic']" in proc.stderr
    proc = subprocess.run([*base, "--tolerances", "1,x"], capture_output=True, text=True)
    assert proc.returncode != 0 and "expected integers" in proc.stderr
    assert not any(tmp_path.iterdir())  # nothing was written
