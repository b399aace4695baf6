"""The calibrated presets reproduce the source's fingerprints (reduced resolution).

The same experiments as ``aicbench calibrate`` with fewer positions, start points and
bisection steps; the bands are the issue's: open-loop 0.75-1.33, closed-loop 0.5-2.0,
the first pulse of the fixed law inside 3..17 counts, ZN PID must hunt and never settle
to tol 7. Virtual time only.
"""

from __future__ import annotations

import pytest

from aicd.bench import calibrate as cal
from drivers.sim.presets import load_preset


def _out_of_band(rows: list[dict[str, object]]) -> list[str]:
    return [f"{r['name']}: ratio {r['ratio']:.3f}" for r in rows if not cal.in_band(r)]


#: out of band, measured and documented (docs/plant.md, "Small steps"): the model's AIC
#: enters tol 7 of a 10-count step 6-7 ms after the reference, the source reports 24 ms;
#: the source's figure matches the instant the move is declared met (the 20 ms settle
#: window after the pulse), which calibrate reports beside it (``declared_s``)
KNOWN_BELOW_BAND = ("aic_settle_10_tol7_s",)
#: out of band, measured and documented (docs/plant.md): the model's ZN PID hunts at 8.5
#: counts, so a stick phase inside +-7 can outlast the record (the rig's 10-count hunt
#: never did)
KNOWN_OUT = ("pid_unsettled_2000_tol7",)


@pytest.mark.slow
def test_ecp220_fingerprints_in_band() -> None:
    model = cal.measure_ecp220(load_preset("ecp220"), seed=1, res=cal.Resolution.reduced())
    rows = cal.fingerprint_table("ecp220", model)
    assert [r["name"] for r in rows] == list(cal.ECP220_NAMES)
    known = [r for r in rows if r["name"] in KNOWN_BELOW_BAND]
    skip = (*KNOWN_BELOW_BAND, *KNOWN_OUT)
    assert _out_of_band([r for r in rows if r["name"] not in skip]) == []
    # the known ones are measured (each 10-count step settled) and short, as documented
    assert all(0.1 < r["ratio"] < 0.5 for r in known), [(r["name"], r["ratio"]) for r in known]
    # declared met = entered the band + the rest of the motion + the 20 ms settle window
    for law in ("aic", "yt_output", "fixed"):
        entered, declared = model[f"{law}_settle_10_tol7_s"], model[f"{law}_declared_10_tol7_s"]
        assert declared >= entered + 0.02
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
