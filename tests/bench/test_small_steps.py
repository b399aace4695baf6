"""The small-step fingerprints' pieces: the first pulse, the medians, the PID settle rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aicd.bench import calibrate as cal
from aicd.bench import small_steps as small


def test_first_pulse_is_the_fixed_laws_3_19_ms_and_the_window_is_3_to_17_counts() -> None:
    assert small.first_pulse_us() == pytest.approx(3188.0, abs=0.5)  # sqrt(10 / 9.839e-7)
    assert small.first_pulse_in_window(3.0) and small.first_pulse_in_window(17.0)
    assert not small.first_pulse_in_window(2.9)
    assert not small.first_pulse_in_window(17.1)
    assert not small.first_pulse_in_window(math.nan)


def test_median_counts_unmet_runs_as_nan() -> None:
    assert small._median([0.3, math.nan, 0.1]) == pytest.approx(0.3)
    assert math.isnan(small._median([0.3, math.nan, math.nan]))
    assert small._median([0.2, 0.1]) == pytest.approx(0.2)


def test_pid_settles_only_with_a_final_stay_inside_that_starts_in_time() -> None:
    dt = 1e-4
    y = np.full(20000, 2000.0)  # 2 s at 10 kHz
    assert small.pid_settled(y, 2000.0, 7.0, dt, 1.8)
    y[:5000] = 0.0
    y[15000:15100] = 2009.0  # a hunt excursion beyond 7 counts at 1.5 s
    assert small.pid_settled(y, 2000.0, 7.0, dt, 1.8)  # back inside from 1.51 s
    y[18500:18600] = 1992.0  # one more at 1.85 s: the last stay starts too late
    assert not small.pid_settled(y, 2000.0, 7.0, dt, 1.8)
    y[-1] = 2008.0  # outside at the end of the record
    assert not small.pid_settled(y, 2000.0, 7.0, dt, 1.8)
    hunting = 2000.0 + 9.0 * np.sin(np.arange(20000) * dt * 2 * math.pi / 0.4)
    assert not small.pid_settled(hunting, 2000.0, 7.0, dt, 1.8)


@pytest.mark.parametrize(
    ("settled", "share", "flag"),
    [
        ([0, 0, 0, 0, 0, 0], 0.0, 1.0),
        ([1, 1, 0, 0, 0, 0], 1 / 3, 1.0),
        ([1, 1, 1, 0, 0, 0], 0.5, 1.0),  # half settle: the median record does not
        ([1, 1, 1, 1, 0, 0], 2 / 3, 0.0),
        ([1, 1, 1, 1, 1, 1], 1.0, 0.0),
    ],
)
def test_zn_pid_never_settles_when_at_most_half_of_the_records_do(
    settled: list[float], share: float, flag: float
) -> None:
    got_share, got_flag = small.tol7_verdict([float(x) for x in settled])
    assert got_share == pytest.approx(share) and got_flag == flag


def test_no_records_give_no_verdict() -> None:
    assert all(math.isnan(v) for v in small.tol7_verdict([]))


def test_bands_of_the_new_fingerprints() -> None:
    row = {"name": small.FIRST_PULSE, "model": 16.0, "source": 10.0, "ratio": 1.6}
    assert cal.in_band(row)
    assert not cal.in_band({**row, "model": 24.0, "ratio": 2.4})
    flag = {"name": small.PID_UNSETTLED, "model": 1.0, "source": 1.0, "ratio": 1.0}
    assert cal.in_band(flag) and not cal.in_band({**flag, "model": 0.0, "ratio": 0.0})
    settle = {"name": "aic_settle_10_tol7_s", "model": 0.012, "source": 0.024, "ratio": 0.5}
    assert cal.in_band(settle) and not cal.in_band({**settle, "ratio": 0.49})
    assert set(small.NAMES) <= set(cal.load_fingerprints()["ecp220"])


def test_the_rest_begins_199_sample_periods_before_the_move_is_declared_met() -> None:
    # 200 identical samples end the move: the first of them is the rest's first sample
    assert small.rest_s(0.0367, 200, 1e-4) == pytest.approx(0.0168)
    assert small.rest_s(0.5, 2, 1e-4) == pytest.approx(0.4999)
    assert math.isnan(small.rest_s(math.nan, 200, 1e-4))  # an unmet move stays unmet
