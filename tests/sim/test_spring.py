"""The load's return spring (``load_spring``, issue 14): off by default with the rig's
numerics unchanged, and the physics of the ``ecp220-spring`` preset (virtual time only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from aicd.configfile import ConfigError
from drivers.sim import layout as lay
from drivers.sim import plant as pl
from drivers.sim.plant import Ecp220Plant
from drivers.sim.presets import PRESET_DIR, Preset, load_preset

#: a pulse-and-coast sequence (duration s, effort), long enough to stick, slip and ring
SEQUENCE = [(0.0031, 1.0), (0.05, 0.0), (0.0123, -1.0), (0.2, 0.0), (0.08, 0.6), (0.3, 0.0)]


def run_sequence(preset: str | Preset, seed: int = 1) -> Ecp220Plant:
    plant = Ecp220Plant(preset, seed=seed, position_counts=1234)
    for duration_s, effort in SEQUENCE:
        plant.advance(duration_s, effort)
    return plant


def quiet_spring(k_nm_per_rad: float = 0.3) -> Preset:
    """ecp220-spring without run-to-run noise (the brake's profile kept)."""
    d = yaml.safe_load((PRESET_DIR / "ecp220-spring.yaml").read_text())
    d["load_friction"]["noise_std"] = 0.0
    d["load_friction"]["texture_std"] = 0.0
    d["belt"]["pretension_std"] = 0.0
    d["load_spring"]["k_nm_per_rad"] = k_nm_per_rad
    return Preset.model_validate(d)


def test_the_spring_preset_is_ecp220_plus_a_spring() -> None:
    rig = load_preset("ecp220").model_dump()
    sprung = load_preset("ecp220-spring").model_dump()
    assert rig["load_spring"]["k_nm_per_rad"] == 0.0
    assert sprung["load_spring"]["k_nm_per_rad"] > 0.0
    for d in (rig, sprung):
        for key in ("name", "description", "load_spring"):
            del d[key]
    assert sprung == rig  # every fitted value copied: refit ecp220, copy it here


def rig_without_hold() -> Preset:
    """ecp220 with the amplifier's current loop left on after the cut: no spring, no hold."""
    d = yaml.safe_load((PRESET_DIR / "ecp220.yaml").read_text())
    d["amplifier"]["hold_after_cut"] = False
    return Preset.model_validate(d)


def test_without_a_spring_or_a_hold_the_rig_runs_the_original_kernel() -> None:
    """Neither a spring nor the hold: the kernel the presets were first fitted on (their
    lines are not even compiled into it), selected by the plant and used as is."""
    plant = Ecp220Plant(rig_without_hold(), seed=1)
    assert plant.params[lay.P_SPRING_K] == 0.0
    assert pl.advance_kernel_for(plant.params) is pl.plant_advance
    a = run_sequence(rig_without_hold())
    b = Ecp220Plant(rig_without_hold(), seed=1, position_counts=1234)
    for duration_s, effort in SEQUENCE:
        pl.plant_advance(b.state, b.params, duration_s, effort)
    assert np.array_equal(a.state, b.state)


@pytest.mark.parametrize(
    ("rig", "sprung"),
    [
        (pl.plant_advance, pl.plant_advance_sprung),
        (pl.plant_advance_hold, pl.plant_advance_sprung_hold),
    ],
)
def test_a_spring_of_zero_rate_in_the_other_kernel_changes_only_the_last_bits(
    rig: pl.Advance, sprung: pl.Advance
) -> None:
    """The sprung kernel with k = 0 is the same model: it agrees to rounding."""
    plants = [Ecp220Plant("ecp220", seed=1, position_counts=1234) for _ in range(2)]
    for kernel, plant in zip((rig, sprung), plants, strict=True):
        for duration_s, effort in SEQUENCE:
            kernel(plant.state, plant.params, duration_s, effort)
    a, b = plants
    assert b.load_counts() == pytest.approx(a.load_counts(), abs=1e-6)
    assert b.motor_counts() == pytest.approx(a.motor_counts(), abs=1e-6)


def test_the_spring_pulls_the_load_back_until_friction_holds_it() -> None:
    pre = quiet_spring()
    plant = Ecp220Plant(pre, seed=1)
    p = plant.params
    assert pl.advance_kernel_for(p) is pl.plant_advance_sprung_hold
    table = p[lay.P_TAB0 : lay.P_TAB0 + lay.TAB_N]
    k = pre.load_spring.k_nm_per_rad
    # the most static torque the brake and the brushes can hold, load frame
    brushes = p[lay.P_M_TS] * pre.belt.rw_m / pre.belt.rm_m
    strongest_hold = p[lay.P_W_TS] * float(table.max()) + brushes
    for start in (8000.0, -8000.0):
        plant.reset(start)
        plant.advance(3.0, 0.0)
        end = plant.load_counts()
        assert 0.0 < end / start < 0.9  # it moved back toward the rest position
        spring_nm = abs(plant.status()["spring_nm"])
        assert spring_nm == pytest.approx(k * abs(end) * 2 * np.pi / 16000, rel=1e-9)
        assert spring_nm <= strongest_hold
        # and it is at rest: another second changes nothing
        plant.advance(1.0, 0.0)
        assert plant.load_counts() == pytest.approx(end, abs=0.05)


def test_within_the_brakes_hold_the_load_stays_where_it_is_put() -> None:
    """1000 counts from rest the spring's 0.12 N·m is below the weakest break-away."""
    plant = Ecp220Plant(quiet_spring(), seed=1, position_counts=1000)
    plant.advance(2.0, 0.0)
    assert plant.load_counts() == pytest.approx(1000.5, abs=0.5)


def test_the_spring_stores_energy_and_friction_only_takes_it() -> None:
    plant = Ecp220Plant(quiet_spring(), seed=1, position_counts=7000)
    e0 = plant.energy_j()
    k = 0.3
    assert e0 == pytest.approx(0.5 * k * (7000.5 * 2 * np.pi / 16000) ** 2, rel=1e-9)
    e_prev = e0
    for _ in range(400):
        plant.advance(5e-3, 0.0)
        e = plant.energy_j()
        assert e <= e_prev + 1e-9 * e0
        e_prev = e
    assert e_prev < 0.6 * e0  # it slid, and friction took the difference


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [("k_nm_per_rad", -0.1, "greater than or equal"), ("stiffness", 1.0, "unknown key")],
)
def test_a_bad_spring_is_refused_by_file_line_and_key(
    tmp_path: Path, key: str, value: float, expected: str
) -> None:
    d = yaml.safe_load((PRESET_DIR / "ecp220-spring.yaml").read_text())
    d["load_spring"][key] = value
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d, sort_keys=False))
    with pytest.raises(ConfigError, match=rf"bad.yaml:\d+: load_spring.{key}.*{expected}"):
        load_preset(bad)


def test_calibrate_refuses_a_preset_with_a_spring() -> None:
    """The fingerprints are the source's spring-free rig, and the calibration's kernels run
    the spring-free integrator: a sprung preset is refused by name, not measured wrong."""
    import argparse

    from aicd.bench import calibrate as cal

    parser = argparse.ArgumentParser()
    cal.add_arguments(parser)
    with pytest.raises(SystemExit, match=r"'ecp220-spring' has a load spring.*expected a preset"):
        cal.run(parser.parse_args(["--preset", "ecp220-spring", "--reduced"]))
