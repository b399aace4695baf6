"""The calibrated presets reproduce the source's fingerprints (reduced resolution).

The same experiments as ``aicbench calibrate`` with fewer positions, start points and
bisection steps; the bands are the issue's: open-loop 0.75-1.33, closed-loop 0.5-2.0,
the first pulse of the fixed law inside 3..17 counts, ZN PID must hunt and never settle
to tol 7; the Table 4 times are the instants the moves come to rest (docs/plant.md,
"Small steps"). Virtual time only.
"""

from __future__ import annotations

import pytest

from aicd.bench import calibrate as cal
from aicd.bench import small_steps as small
from drivers.sim.presets import load_preset


def _out_of_band(rows: list[dict[str, object]]) -> list[str]:
    return [f"{r['name']}: ratio {r['ratio']:.3f}" for r in rows if not cal.in_band(r)]


@pytest.mark.slow
def test_ecp220_fingerprints_in_band() -> None:
    model = cal.measure_ecp220(load_preset("ecp220"), seed=1, res=cal.Resolution.reduced())
    rows = cal.fingerprint_table("ecp220", model)
    assert [r["name"] for r in rows] == list(cal.ECP220_NAMES)
    assert _out_of_band(rows) == []
    # the instants of each Table 4 move: it enters the band, then comes to rest (the
    # fingerprint); at tol 0 the band is the final position, so the two coincide: this
    # checks that both are timed from the sample the engine applies the reference to
    for name in small.SETTLE_NAMES:
        rest, entered = model[name], model[name.replace("_settle_", "_entered_")]
        assert entered <= rest + 1e-9, name
        if name.endswith("_tol0_s"):
            assert rest == pytest.approx(entered, abs=1e-9), name
    assert model["pid_hunts"] == 1.0, "ZN PID settled: the model does not hunt"


@pytest.mark.slow
def test_ecp220_light_training_map_in_band() -> None:
    model = cal.measure_light(load_preset("ecp220-light"), seed=1, res=cal.Resolution.reduced())
    rows = cal.fingerprint_table("ecp220-light", model)
    assert len(rows) == 12
    assert _out_of_band(rows) == []


def test_units_reading_matters() -> None:
    """The P-only boundary in V/count differs by the amplifier gain between the readings."""
    assert cal.VOLTS_FULL_SCALE["motor"] / cal.VOLTS_FULL_SCALE["dac"] == pytest.approx(5.08)


def test_interpolate_map_reproduces_eq24() -> None:
    """SPEC: linear interpolation of the source's training pairs gives eq. 24 exactly."""
    fp = cal.load_fingerprints()["ecp220-light"]
    pairs = [(float(d), float(p)) for p, d in fp["training"]]
    got = cal.interpolate_map(pairs, cal.MAP_GRID)
    for g in cal.MAP_GRID:
        assert got[g] == pytest.approx(float(fp["map_p_at_d"][int(g)]), abs=1.0)
