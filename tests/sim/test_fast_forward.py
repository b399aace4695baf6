"""The rest fast-forward of ``plant_advance`` changes no reading (virtual time only).

Each check runs the same seeded plant twice, fast-forward on (the preset's bounds) and
off (bounds 0), sampled at 10 kHz like the engine: a pulse that starts on a sample and
ends between samples, then a wait at 0 V long enough for the fast-forward to engage.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pydantic
import pytest
import yaml

from drivers.sim import plant as pl
from drivers.sim.plant import Ecp220Plant
from drivers.sim.presets import PRESET_DIR, IntegratorParams, Preset, load_preset

SAMPLE_S = 1e-4
#: (pulse µs, effort, start position counts): 50 µs ... 5 ms, both signs, over a revolution
PULSES = [
    (50.0, 1.0, 0.0),
    (50.0, -1.0, 4130.0),
    (230.0, 1.0, 11720.0),
    (230.0, -1.0, -3000.0),
    (1170.0, 1.0, 8000.0),
    (1170.0, -1.0, 15000.0),
    (4990.0, 1.0, 2000.0),
    (4990.0, -1.0, -7777.0),
]
#: the preset's wait after each pulse: long enough that the ring-down reaches the bounds
#: (freezes come 23-79 ms after the pulse on ecp220; the light brake coasts far longer)
WAIT_S = {"ecp220": 0.12, "ecp220-light": 0.3}


def rest_off(name: str) -> Preset:
    """The preset with the fast-forward off (all three bounds 0)."""
    d = yaml.safe_load((PRESET_DIR / f"{name}.yaml").read_text())
    for key in ("rest_speed_rad_s", "rest_current_a", "rest_torque_nm"):
        d["integrator"][key] = 0.0
    return Preset.model_validate(d)


def pair(name: str, seed: int = 5) -> tuple[Ecp220Plant, Ecp220Plant]:
    on = Ecp220Plant(name, seed=seed)
    off = Ecp220Plant(rest_off(name), seed=seed)
    assert on.params[pl.P_REST_W] > 0.0 and off.params[pl.P_REST_W] == 0.0
    return on, off


def samples(plant: Ecp220Plant, pulse_us: float, effort: float, wait_s: float) -> Iterator[float]:
    """Drive one pulse (sub-sample end) then ``wait_s`` at 0 V; yield the effort after
    each 100 µs sample (the plant is then at the sample instant)."""
    pulse_s = pulse_us * 1e-6
    whole = math.floor(pulse_s / SAMPLE_S)
    for _ in range(whole):
        plant.advance(SAMPLE_S, effort)
        yield effort
    plant.advance(pulse_s - whole * SAMPLE_S, effort)
    plant.advance((whole + 1) * SAMPLE_S - pulse_s, 0.0)
    yield effort
    for _ in range(round(wait_s / SAMPLE_S)):
        plant.advance(SAMPLE_S, 0.0)
        yield 0.0


def counts_exact(plant: Ecp220Plant) -> tuple[float, float]:
    return plant.load_counts(), plant.motor_counts()


NOISE_AND_CLOCK = [pl.S_T, pl.S_NOISE, pl.S_NOISE_T, pl.S_RNG]


@pytest.mark.parametrize("name", ["ecp220", "ecp220-light"])
def test_fast_forward_keeps_every_reading(name: str) -> None:
    """Counts and ADC identical at every sample; clock and noise bit for bit; the
    continuous positions within 1e-5 counts (measured: 9.5e-7 on ecp220 over 9732
    samples, 0.57 s of 0.97 s frozen; 3.3e-7 on ecp220-light, 0.72 s of 2.41 s)."""
    on, off = pair(name)
    worst = 0.0
    n = 0
    frozen_s = 0.0
    for pulse_us, effort, start in PULSES:
        on.reset(start)
        off.reset(start)
        for _ in zip(
            samples(on, pulse_us, effort, WAIT_S[name]),
            samples(off, pulse_us, effort, WAIT_S[name]),
            strict=True,
        ):
            n += 1
            assert on.read() == off.read(), (name, pulse_us, effort, start, n)
            assert np.array_equal(on.state[NOISE_AND_CLOCK], off.state[NOISE_AND_CLOCK])
            d = np.subtract(counts_exact(on), counts_exact(off))
            worst = max(worst, float(np.max(np.abs(d))))
        assert off.state[pl.S_FF] == 0.0
        frozen_s += on.state[pl.S_FF] * on.params[pl.P_HMAX]
    assert worst < 1e-5, f"{name}: positions differ by {worst:.3g} counts"
    # the fast-forward did engage (else this test proves nothing)
    assert frozen_s > 0.01, f"{name}: only {frozen_s:.3g} s fast-forwarded"


def test_fast_forward_never_while_driven_or_moving() -> None:
    """One substep per call (10 µs): a frozen substep starts at 0 V inside every bound,
    changes no position, speed, current or bristle, and no count changes in it."""
    plant = Ecp220Plant("ecp220", seed=2)
    p = plant.params
    rest_w, rest_i = p[pl.P_REST_W], p[pl.P_REST_I]
    frozen = driven_steps = moving_steps = 0
    for pulse_us, effort, start in PULSES[::2]:
        plant.reset(start)
        n_pulse = round(pulse_us * 1e-6 / p[pl.P_HMAX])
        for k in range(n_pulse + 10_000):
            e = effort if k < n_pulse else 0.0
            before = plant.state.copy()
            reading = plant.read()[:2]
            plant.advance(p[pl.P_HMAX], e)
            skipped = plant.state[pl.S_FF] > before[pl.S_FF]
            moving = (
                abs(before[pl.S_WM]) > rest_w
                or abs(before[pl.S_WW]) > rest_w
                or plant.read()[:2] != reading
            )
            driven_steps += e != 0.0
            moving_steps += moving
            if skipped:
                frozen += 1
                assert e == 0.0
                assert not moving
                assert abs(before[pl.S_I]) <= rest_i
                physical = slice(pl.S_THM, pl.S_ZW + 1)
                assert np.array_equal(plant.state[physical], before[physical])
    assert frozen > 1000 and driven_steps > 500 and moving_steps > 1000


def test_noise_after_fast_forward_matches_stepped() -> None:
    """A long rest in one call: the noise process, its RNG and the clock end bit for bit
    where the stepped plant's do, so the next pulse meets the same friction."""
    on, off = pair("ecp220", seed=9)
    for plant in (on, off):
        plant.reset(300.0)
        plant.advance(0.002, 1.0)
        plant.advance(0.4567, 0.0)  # 45670 substeps, most of them fast-forwarded
    assert on.state[pl.S_FF] > 30_000
    assert np.array_equal(on.state[NOISE_AND_CLOCK], off.state[NOISE_AND_CLOCK])
    assert on.state[pl.S_NOISE] != 0.0
    for plant in (on, off):
        plant.advance(0.003, -1.0)
        plant.advance(0.2, 0.0)
    assert np.array_equal(on.state[NOISE_AND_CLOCK], off.state[NOISE_AND_CLOCK])
    assert on.read() == off.read()
    assert on.load_counts() == pytest.approx(off.load_counts(), abs=1e-5)


def test_remaining_motion_after_a_freeze_is_far_below_a_count() -> None:
    """From the first frozen state after each pulse, the stepped plant moves on by less
    than 1e-5 counts (load and motor encoders; measured: 5.9e-7 here, <= 2.1e-6 over 150
    random pulses of 50 µs - 5 ms, see docs/plant.md)."""
    plant = Ecp220Plant("ecp220", seed=3)
    stepped = rest_off("ecp220")
    load_cpr, motor_cpr = plant.params[pl.P_LOAD_CPR], plant.params[pl.P_MOTOR_CPR]
    worst = 0.0
    for pulse_us, effort, start in PULSES:
        plant.reset(start)
        for _ in samples(plant, pulse_us, effort, 0.0):
            pass
        for _ in range(1500):
            ff = plant.state[pl.S_FF]
            plant.advance(SAMPLE_S, 0.0)
            if plant.state[pl.S_FF] > ff:
                break
        else:
            pytest.fail(f"no freeze within 150 ms after the {pulse_us} µs pulse")
        cont = Ecp220Plant(stepped, seed=3)
        cont.state[:] = plant.state
        for _ in range(200):
            cont.advance(1e-3, 0.0)
            d_load = abs(cont.state[pl.S_THW] - plant.state[pl.S_THW]) * load_cpr / pl.TWO_PI
            d_motor = abs(cont.state[pl.S_THM] - plant.state[pl.S_THM]) * motor_cpr / pl.TWO_PI
            worst = max(worst, d_load, d_motor)
    assert worst < 1e-5, f"the plant still moves {worst:.3g} counts after a freeze"


def test_zero_bounds_turn_it_off() -> None:
    plant = Ecp220Plant(rest_off("ecp220"), seed=1)
    plant.advance(0.003, 1.0)
    plant.advance(1.0, 0.0)
    assert plant.state[pl.S_FF] == 0.0
    assert plant.status()["fast_forward_substeps"] == 0.0


def test_presets_turn_it_on() -> None:
    for name in ("ecp220", "ecp220-light"):
        it = load_preset(name).integrator
        assert min(it.rest_speed_rad_s, it.rest_current_a, it.rest_torque_nm) > 0.0


def test_partial_bounds_are_refused() -> None:
    """(In a preset file: tests/sim/test_plant.py::test_preset_errors_name_file_and_line.)"""
    with pytest.raises(pydantic.ValidationError, match=r"all three > 0 \(on\) or all three 0"):
        IntegratorParams(rest_speed_rad_s=1e-7)
    with pytest.raises(pydantic.ValidationError, match="rest_torque_nm"):
        IntegratorParams(rest_torque_nm=-1.0)
