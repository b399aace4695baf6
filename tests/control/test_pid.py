"""PID: ZN gains, kernel/wrapper equivalence, anti-windup, dead band, derivative options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aicd.control import pid as pidmod
from aicd.control.pid import PID, make_pid_params, pid_reset, pid_step, ziegler_nichols

DT = 1e-4


def test_ziegler_nichols_gains() -> None:
    k, ti, td = ziegler_nichols(0.040, 0.028)
    assert k == pytest.approx(0.024)
    assert ti == pytest.approx(0.014)
    assert td == pytest.approx(0.0035)
    c = PID.from_ziegler_nichols(0.040, 0.028, volts_full_scale=10.0)
    st = c.status()
    assert st["kp_v_per_count"] == pytest.approx(0.024)
    assert st["ki_v_per_count_s"] == pytest.approx(0.024 / 0.014)
    assert st["kd_v_s_per_count"] == pytest.approx(0.024 * 0.0035)


def test_proportional_only_and_full_scale() -> None:
    c = PID(0.024, 0.0, 0.0, volts_full_scale=10.0)
    assert c.step(100.0, DT) == pytest.approx(0.24)
    c2 = PID(0.024, 0.0, 0.0, volts_full_scale=10.0 / 5.08)
    assert c2.step(10.0, DT) == pytest.approx(0.24 * 5.08 / 10.0)
    # saturates, never beyond ±1
    assert c.step(1e6, DT) == 1.0
    assert c.step(-1e6, DT) == -1.0
    assert c.status()["saturated"] is True


def test_integral_accumulates_in_volts() -> None:
    c = PID(0.01, 0.1, 0.0)
    for _ in range(10):
        c.step(5.0, DT)
    # ki = K/Ti = 0.1 V/(count s); I = 0.1 * 5 * 10 * DT
    assert c.status()["integral_v"] == pytest.approx(0.1 * 5.0 * 10 * DT)


def test_anti_windup_holds_integrator_on_saturation() -> None:
    on = PID(0.024, 0.014, 0.0, anti_windup=True)
    off = PID(0.024, 0.014, 0.0, anti_windup=False)
    for _ in range(2000):  # 0.2 s at e = 2000 counts: P alone is 48 V, saturated
        on.step(2000.0, DT)
        off.step(2000.0, DT)
    assert on.status()["integral_v"] == 0.0
    assert on.status()["windup_held"] is True
    assert off.status()["integral_v"] == pytest.approx(0.024 / 0.014 * 2000 * 0.2, rel=1e-9)
    # when the error reverses sign, the wound-up law stays saturated the wrong way
    assert on.step(-10.0, DT) < 0.0
    assert off.step(-10.0, DT) == 1.0


def test_anti_windup_integrates_when_it_unwinds() -> None:
    c = PID(0.024, 0.014, 0.0, integrator_limit_v=0.0)
    c.kernel_state()[pidmod.S_INTEGRAL] = 20.0  # wound up positive
    c.step(-1.0, DT)  # saturated positive but error negative: integration allowed
    assert c.status()["integral_v"] < 20.0
    assert c.status()["windup_held"] is False


def test_integrator_dead_band_and_limit() -> None:
    c = PID(1.0, 1.0, 0.0, integrator_deadband_counts=2.0, volts_full_scale=1e9)
    c.step(2.0, DT)
    assert c.status()["integral_v"] == 0.0
    c.step(3.0, DT)
    assert c.status()["integral_v"] == pytest.approx(3.0 * DT)
    lim = PID(1.0, 1.0, 0.0, integrator_limit_v=0.5, anti_windup=False)
    for _ in range(100):
        lim.step(1e3, DT)
    assert lim.status()["integral_v"] == 0.5


def test_derivative_on_measurement_no_kick_after_reset() -> None:
    meas = PID(1.0, 0.0, 0.01, derivative_on_measurement=True, volts_full_scale=1e9)
    err = PID(1.0, 0.0, 0.01, derivative_on_measurement=False, volts_full_scale=1e9)
    meas.step(100.0, DT)
    err.step(100.0, DT)
    assert meas.status()["d_v"] == 0.0
    assert err.status()["d_v"] == pytest.approx(0.01 * 100.0 / DT)
    # then both see the true rate of change
    meas.step(101.0, DT)
    assert meas.status()["d_v"] == pytest.approx(0.01 * 1.0 / DT)
    meas.reset()
    assert meas.status()["seeded"] is False
    meas.step(-500.0, DT)
    assert meas.status()["d_v"] == 0.0


def test_derivative_filter_first_order() -> None:
    tau = 1e-3
    c = PID(1.0, 0.0, 1.0, derivative_filter_s=tau, volts_full_scale=1e12)
    c.step(0.0, DT)
    c.step(1.0, DT)  # raw derivative 1e4 count/s
    assert c.status()["dfilt_counts_per_s"] == pytest.approx(DT / (tau + DT) * 1e4)


def test_kernel_is_the_same_math() -> None:
    params = make_pid_params(0.024, 0.014, 0.0038, derivative_filter_s=2e-4)
    state = np.zeros(pidmod.PID_STATE_SIZE)
    c = PID(0.024, 0.014, 0.0038, derivative_filter_s=2e-4)
    np.testing.assert_array_equal(c.kernel_params(), params)
    rng = np.random.default_rng(1)
    for e in rng.normal(0.0, 300.0, 200):
        assert pid_step(state, params, float(e), DT) == c.step(float(e), DT)
    np.testing.assert_array_equal(state, c.kernel_state())
    pid_reset(state)
    assert not state.any()
    assert len(pidmod.STATE_NAMES) == pidmod.PID_STATE_SIZE


def test_status_has_every_state() -> None:
    st = PID().status()
    for key in pidmod.STATE_NAMES:
        assert key in st


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"k_v_per_count": -1.0}, ValueError, "k_v_per_count"),
        ({"k_v_per_count": math.nan}, ValueError, "k_v_per_count"),
        ({"ti_s": math.inf}, ValueError, "ti_s"),
        ({"td_s": "x"}, TypeError, "td_s"),
        ({"volts_full_scale": 0.0}, ValueError, "volts_full_scale"),
        ({"integrator_deadband_counts": -1.0}, ValueError, "integrator_deadband"),
        ({"derivative_filter_s": -1e-3}, ValueError, "derivative_filter_s"),
        ({"anti_windup": 1}, TypeError, "anti_windup"),
    ],
)
def test_bad_construction(kwargs: dict[str, object], exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        PID(**kwargs)  # type: ignore[arg-type]


def test_bad_zn_and_step_inputs_change_nothing() -> None:
    with pytest.raises(ValueError, match="ku"):
        PID.from_ziegler_nichols(0.0, 0.028)
    with pytest.raises(ValueError, match="pu"):
        PID.from_ziegler_nichols(0.04, -1.0)
    c = PID()
    c.step(10.0, DT)
    before = c.kernel_state().copy()
    for e, dt in ((math.nan, DT), (math.inf, DT), (1.0, 0.0), (1.0, -DT), (1.0, math.nan)):
        with pytest.raises(ValueError):
            c.step(e, dt)
    with pytest.raises(TypeError):
        c.step("1", DT)  # type: ignore[arg-type]
    np.testing.assert_array_equal(c.kernel_state(), before)


def test_kernel_runs_inside_a_compiled_loop() -> None:
    from numba import njit

    @njit(cache=False)  # type: ignore[misc]
    def run(state: np.ndarray, params: np.ndarray, n: int) -> float:
        y = 0.0
        u = 0.0
        for _ in range(n):
            u = pid_step(state, params, 100.0 - y, 1e-4)
            y += 1.0 * u  # a toy integrating axis: 1 count per sample at full effort
        return y

    c = PID(0.024, 0.014, 0.0038)
    y = run(c.kernel_state(), c.kernel_params(), 5000)
    assert abs(100.0 - y) < 1.0
    assert c.status()["seeded"] is True  # the wrapper sees the loop's state
