"""Physics sanity of the simulated ECP 220 plant (virtual time only; no wall clock)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from aicd.configfile import ConfigError
from drivers.sim import layout as lay
from drivers.sim import plant as pl
from drivers.sim.lugre import stick_slip
from drivers.sim.plant import Ecp220Plant
from drivers.sim.presets import PRESET_DIR, Preset, load_preset


def quiet_preset(**changes: float) -> Preset:
    """ecp220 without run-to-run noise (and optional load-friction overrides)."""
    d = yaml.safe_load((PRESET_DIR / "ecp220.yaml").read_text())
    lf = d["load_friction"]
    lf["noise_std"] = 0.0
    lf["texture_std"] = 0.0
    d["belt"]["pretension_std"] = 0.0
    for k, v in changes.items():
        lf[k] = v
    return Preset.model_validate(d)


def pulse_move(plant: Ecp220Plant, pulse_s: float, effort: float = 1.0) -> float:
    x0 = plant.load_counts()
    plant.advance(pulse_s, effort)
    plant.advance(0.4, 0.0)
    return plant.load_counts() - x0


@pytest.mark.parametrize("name", ["ecp220", "ecp220-light", "ecp220-spring"])
def test_presets_load(name: str) -> None:
    p = load_preset(name)
    assert p.name == name
    assert 0 < p.motor_referred_inertia_kgm2() < 1e-2


def test_preset_errors_name_file_and_line(tmp_path: Path) -> None:
    d = yaml.safe_load((PRESET_DIR / "ecp220.yaml").read_text())
    d["motor"]["jm_kg"] = 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d, sort_keys=False))
    with pytest.raises(ConfigError, match=r"bad.yaml:\d+: motor.jm_kg"):
        load_preset(bad)


def test_no_motion_without_effort() -> None:
    plant = Ecp220Plant("ecp220", seed=3, position_counts=123)
    before = plant.read()
    plant.advance(2.0, 0.0)
    assert plant.read() == before
    assert abs(plant.load_counts() - 123.5) < 1e-9


def test_friction_never_injects_energy() -> None:
    """Coasting with 0 V: stored energy (kinetic+belt+bristles+winding) never rises."""
    plant = Ecp220Plant(quiet_preset(), seed=1)
    s = plant.state
    s[lay.S_WW] = 5.0
    s[lay.S_WM] = 20.0
    e_prev = plant.energy_j()
    e0 = e_prev
    for _ in range(600):
        plant.advance(5e-4, 0.0)
        e = plant.energy_j()
        assert e <= e_prev + 1e-9 * e0
        e_prev = e
    # what is left is belt wind-up held by the bristles (stick), a tiny fraction
    assert e_prev < 1e-3 * e0
    # and it came to rest: velocities zero to numerical precision
    assert abs(s[lay.S_WW]) < 1e-6


def test_stick_under_sub_breakaway_torque() -> None:
    plant = Ecp220Plant(quiet_preset(), seed=1, position_counts=10)
    from aicd.bench.calibrate import breakaway_torque

    tau_b = breakaway_torque(plant, 10.0)
    plant.reset(10.0)
    p = plant.params
    # effort whose stall current gives half the break-away torque
    effort = 0.5 * tau_b / p[lay.P_KT] * p[lay.P_R] / p[lay.P_VSAT]
    x0 = plant.load_counts()
    # applied slowly (a torque step would overshoot through the compliant belt)
    for k in range(1, 201):
        plant.advance(1e-3, effort * k / 200)
    x1 = plant.load_counts()
    plant.advance(1.0, effort)
    assert abs(plant.load_counts() - x0) < 0.5
    assert abs(plant.load_counts() - x1) < 0.05
    assert abs(plant.state[lay.S_WW]) < 1e-5


def test_symmetric_without_asymmetry() -> None:
    pre = quiet_preset(a1=0.0, a2=0.0, negative_scale=1.0)
    d = copy.deepcopy(pre.model_dump())
    d["motor_friction"]["negative_scale"] = 1.0
    pre = Preset.model_validate(d)
    plant = Ecp220Plant(pre, seed=1)
    up = pulse_move(plant, 0.02, 1.0)
    plant.reset(0.0)
    down = pulse_move(plant, 0.02, -1.0)
    assert up > 100
    assert down == pytest.approx(-up, rel=1e-6)


def test_asymmetry_as_stated() -> None:
    pre = quiet_preset(a1=0.0, a2=0.0)
    s = pre.load_friction.negative_scale
    plant = Ecp220Plant(pre, seed=1)
    up = pulse_move(plant, 0.02, 1.0)
    plant.reset(0.0)
    down = -pulse_move(plant, 0.02, -1.0)
    ratio = down / up
    # less friction in one direction moves further that way, never beyond 1/s^2
    lo, hi = sorted((1.0, 1.0 / (s * s)))
    assert lo * 0.98 <= ratio <= hi * 1.02


def test_deterministic_per_seed() -> None:
    a = Ecp220Plant("ecp220", seed=7)
    b = Ecp220Plant("ecp220", seed=7)
    c = Ecp220Plant("ecp220", seed=8)
    for plant in (a, b, c):
        for k in range(20):
            plant.advance(0.0123, 1.0 if k % 2 else -1.0)
            plant.advance(0.05, 0.0)
    assert np.array_equal(a.state, b.state)
    assert not np.array_equal(a.state, c.state)
    a.reset(0.0)
    b.reset(0.0)
    assert np.array_equal(a.state, b.state)


def test_sub_sample_boundaries_are_exact() -> None:
    plant = Ecp220Plant(quiet_preset(), seed=1)
    plant.advance(1.23e-5, 1.0)
    plant.advance(3.7e-6, 1.0)
    assert plant.t_s == pytest.approx(1.23e-5 + 3.7e-6, abs=1e-18)
    # displacement grows strictly with the pulse at 10 us resolution inside one sample
    disp = []
    for p_us in np.arange(3000.0, 3100.0, 10.0):
        plant.reset(0.0)
        disp.append(pulse_move(plant, p_us * 1e-6))
    assert np.all(np.diff(disp) > 0)
    # one advance == the same interval cut at an arbitrary instant (same effort)
    plant.reset(0.0)
    plant.advance(0.003, 1.0)
    one = plant.state.copy()
    plant.reset(0.0)
    plant.advance(0.0012345, 1.0)
    plant.advance(0.003 - 0.0012345, 1.0)
    assert plant.state[lay.S_THW] == pytest.approx(one[lay.S_THW], rel=1e-3)


def test_step_halving_converges() -> None:
    results = []
    for h in (4e-5, 2e-5, 1e-5, 5e-6):
        plant = Ecp220Plant(quiet_preset(), seed=1)
        plant.params[lay.P_HMAX] = h
        x = [pulse_move(plant, 0.0047, 1.0), pulse_move(plant, 0.0213, -1.0)]
        results.append(np.array(x))
    diffs = [float(np.max(np.abs(results[i] - results[i + 1]))) for i in range(3)]
    assert diffs[2] < diffs[1] < diffs[0]
    assert diffs[2] < 0.2  # counts, at the preset's 10 us vs 5 us


def test_dac_mapping() -> None:
    p = Ecp220Plant("ecp220").params
    assert pl.effort_to_motor_volts(p, 1.0) == 10.0
    assert pl.effort_to_motor_volts(p, -1.0) == -10.0
    assert pl.effort_to_motor_volts(p, 0.0) == 0.0
    lsb_motor = 5.08 * 10.0 / 4096
    assert abs(pl.effort_to_motor_volts(p, 0.5) - 5.0) <= lsb_motor


def test_counters_wrap_at_24_bits() -> None:
    plant = Ecp220Plant("ecp220", position_counts=-3)
    load, motor, adc = plant.read()
    assert load == 2**24 - 3
    assert motor == 2**24 - 3
    assert adc == 2048


def test_bad_input_changes_nothing() -> None:
    plant = Ecp220Plant("ecp220")
    before = plant.state.copy()
    for args in ((0.01, 1.5), (-1.0, 0.0), (math.nan, 0.0), (0.01, math.nan)):
        with pytest.raises(ValueError):
            plant.advance(*args)
    with pytest.raises(ValueError):
        plant.reset(math.inf)
    assert np.array_equal(plant.state, before)


def test_lugre_stick_slip_canudas() -> None:
    rows = stick_slip(20.0)
    f, v = rows[:, 3], rows[:, 2]
    assert 1.3 < f.max() <= 1.5 + 1e-9
    moving = np.abs(v) > 1e-3
    slips = int(np.count_nonzero(~moving[:-1] & moving[1:]))
    assert slips >= 2
    assert np.mean(~moving) > 0.3  # it sticks most of the time


def test_lugre_rejects_bad_seconds() -> None:
    with pytest.raises(ValueError, match="seconds"):
        stick_slip(0.0)


def _amp_preset(k0: float, hold: bool = False) -> Preset:
    d = yaml.safe_load((PRESET_DIR / "ecp220.yaml").read_text())
    d["amplifier"]["zero_command_current_gain_v_per_a"] = k0
    d["amplifier"]["hold_after_cut"] = hold
    for key in ("noise_std", "texture_std"):
        d["load_friction"][key] = 0.0
    return Preset.model_validate(d)


@pytest.mark.parametrize("k0", [0.0, 2.0, 50.0])
def test_after_a_pulse_the_amplifier_holds_0_v_or_drives_the_current_to_zero(k0: float) -> None:
    """k0 = 0: 0 V, the current decays at L/R and back-EMF brakes the motor; k0 > 0: the
    drive forces the current to zero (the rail, then v = -k0 i), so there is no braking
    current beyond -Ke w / (R + k0)."""
    plant = Ecp220Plant(_amp_preset(k0), seed=1)
    plant.advance(0.004, 1.0)
    s, p = plant.state, plant.params
    i_end = float(s[lay.S_I])
    assert i_end > 3.0
    tau_s = p[lay.P_L] / p[lay.P_R]
    plant.advance(tau_s, 0.0)
    i_after = float(s[lay.S_I])
    if k0 == 0.0:  # decays only at the L/R rate: more than e^-1 of it is left or braking
        assert i_after > 0.3 * i_end or i_after < 0.0
    else:  # the rail drives it down to the linear band within one L/R
        assert abs(p[lay.P_AMP_K0] * i_after) < p[lay.P_VSAT]
        plant.advance(5 * p[lay.P_L] / (p[lay.P_R] + k0), 0.0)
        bound = p[lay.P_KE] * abs(s[lay.S_WM]) / (p[lay.P_R] + k0)
        assert abs(s[lay.S_I]) <= 1.05 * bound + 1e-3


def test_current_cut_never_injects_energy() -> None:
    plant = Ecp220Plant(_amp_preset(20.0), seed=1)
    plant.advance(0.01, 1.0)
    e_prev = plant.energy_j()
    for _ in range(400):
        plant.advance(2e-4, 0.0)
        e = plant.energy_j()
        assert e <= e_prev + 1e-12
        e_prev = e


def test_after_the_cut_the_amplifier_holds_0_v_and_the_motor_brakes() -> None:
    """hold_after_cut: the pulse's current is driven to zero (the rail, then -k0 i) and,
    from its first zero crossing on, the output holds 0 V: the back-EMF drives a braking
    current -Ke w / R (dynamic braking, source ch. 4), R/(R + k0) larger than with the
    current loop on; the next pulse arms the cut again."""
    k0 = 5.0
    plain, held = Ecp220Plant(_amp_preset(k0), seed=1), Ecp220Plant(_amp_preset(k0, True), seed=1)
    for plant in (plain, held):
        plant.advance(0.03, 1.0)  # a long pulse: the motor spins
        plant.advance(8e-3, 0.0)  # the cut (< 1 ms) and > 4 L/R of 0 V after it
    p, s = held.params, held.state
    assert s[lay.S_CUT] == 0.0  # cut done: holding 0 V
    braking = -p[lay.P_KE] * s[lay.S_WM] / p[lay.P_R]
    assert s[lay.S_WM] > 10.0
    assert s[lay.S_I] == pytest.approx(braking, rel=0.1)
    bounded = p[lay.P_KE] * plain.state[lay.S_WM] / (p[lay.P_R] + k0)
    assert abs(plain.state[lay.S_I]) <= 1.05 * bounded
    # the braking stops the long move sooner than the current loop does
    for plant in (plain, held):
        plant.advance(0.5, 0.0)
    assert held.load_counts() < plain.load_counts()
    held.advance(0.004, -1.0)  # a pulse arms the cut again, for its own sign
    assert s[lay.S_CUT] == -1.0
    held.advance(0.001, 0.0)
    assert abs(s[lay.S_I]) < 0.5 * 4.0  # being cut: the rail drives it down, not L/R
