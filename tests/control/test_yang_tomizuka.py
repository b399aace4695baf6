"""Yang & Tomizuka laws (eq. 137–153): one step by hand, convergence with noise, bad input."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicd.control import MRAC, InputSTR, OutputSTR
from aicd.control.protocols import LawContext
from aicd.control.yang_tomizuka import pulse_from_u

at_error = LawContext.at_error

LAWS = [OutputSTR, InputSTR, MRAC]


def test_cold_start_pulse() -> None:
    # b0 = 1e-7 counts/µs²: u = e/b, p = sgn(u)·sqrt|u|
    for cls in LAWS:
        law = cls()
        assert law.b == pytest.approx(1e-7)
        assert law.next_pulse(at_error(1000.0)) == pytest.approx(math.sqrt(1000.0 / 1e-7))
        assert law.next_pulse(at_error(-10.0)) == pytest.approx(-1e4)
        assert law.next_pulse(at_error(0.0)) == 0.0
    assert pulse_from_u(-4.0) == -2.0


def test_output_str_step_by_hand() -> None:
    law = OutputSTR(b0=1e-7, lambda1=0.9, lambda2=1.0, f_inv0=1e16)
    p = 2000.0  # u = 4e6 µs²
    law.observe(at_error(600.0), p, 200.0)  # δ = 400 counts
    u = 4e6
    eps = 400.0 - 1e-7 * u  # eq. 137
    f_inv = 0.9 * 1e16 + u * u  # eq. 138
    b = 1e-7 + u * eps / f_inv  # eq. 139
    st = law.status()
    assert (st["eps"], st["f_inv"], st["b"]) == (
        pytest.approx(eps),
        pytest.approx(f_inv),
        pytest.approx(b),
    )
    assert law.next_pulse(at_error(300.0)) == pytest.approx(math.sqrt(300.0 / b))  # eq. 140, 142


def test_output_str_no_prior_is_one_shot() -> None:
    law = OutputSTR(f_inv0=0.0, lambda2=1.0)
    law.observe(at_error(500.0), -3000.0, 500.0 + 9e6 * 1.1e-6)  # δ = b·u with u = -9e6
    assert law.b == pytest.approx(1.1e-6)


def test_input_str_step_by_hand() -> None:
    law = InputSTR(b0=1e-6, lambda1=1.0, lambda2=1.0, f_inv0=0.0)
    law.observe(at_error(100.0), 1000.0, 20.0)  # u = 1e6, δ = 80
    assert law.status()["a"] == pytest.approx(1e6 / 80)  # eq. 145–147 with F⁻¹ = δ²
    assert law.next_pulse(at_error(40.0)) == pytest.approx(math.sqrt(1e6 / 80 * 40))  # eq. 148


def test_mrac_step_by_hand() -> None:
    law = MRAC(b0=1e-6, kc=1.0, f_gain=2e5, k_gain=0.5)
    law.observe(at_error(10.0), math.sqrt(1e7), 4.0)  # δ = 6, δ* = 10
    eps0 = 10.0 - 6.0  # eq. 149
    eps = eps0 / (1 + 0.5 * 100)  # eq. 150
    a = 1e6 + 2e5 * 10 * eps  # eq. 151
    st = law.status()
    assert (st["eps0"], st["eps"], st["a"]) == (eps0, pytest.approx(eps), pytest.approx(a))
    assert st["margin_152"] == pytest.approx((0.5 - 2e5 / (2 * a)) * 100 + 1)


@pytest.mark.parametrize("cls", LAWS)
@settings(max_examples=60, deadline=None)
@given(b_true=st.floats(2e-7, 3e-6), seed=st.integers(0, 2**16))
def test_estimate_converges_on_a_noisy_plant(cls: Any, b_true: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    law = cls()
    for _ in range(150):
        e = float(rng.choice([-1, 1]) * rng.uniform(200, 4000))
        p = law.next_pulse(at_error(e))
        delta = b_true * p * abs(p) * (1 + rng.normal(0, 0.02)) + rng.normal(0, 1.0)
        law.observe(at_error(e), p, e - delta)
    assert law.b == pytest.approx(b_true, rel=0.05)


def test_steps_without_information_are_skipped() -> None:
    out = OutputSTR()
    out.observe(at_error(5.0), 0.0, 5.0)
    assert out.status()["skipped"] == 1 and out.b == 1e-7
    inp = InputSTR()
    inp.observe(at_error(5.0), 300.0, 5.0)  # stuck: δ = 0
    assert inp.status()["skipped"] == 1 and inp.b == pytest.approx(1e-7)


def test_non_positive_estimates_are_rejected() -> None:
    law = OutputSTR(f_inv0=0.0)
    law.observe(at_error(100.0), 1000.0, 300.0)  # moved backwards 200 counts: b would be < 0
    assert law.b == 1e-7 and law.status()["rejected"] == 1


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (OutputSTR, {"b0": 0.0}, "b0 must be > 0"),
        (OutputSTR, {"b0": math.nan}, "b0 must be finite"),
        (OutputSTR, {"kc": -1.0}, "kc must be > 0"),
        (OutputSTR, {"lambda1": 0.0}, r"lambda1 must be in \(0, 1\]"),
        (InputSTR, {"lambda1": 1.1}, "lambda1"),
        (InputSTR, {"lambda2": 2.0}, r"lambda2 must be in \[0, 2\)"),
        (InputSTR, {"f_inv0": -1.0}, "f_inv0"),
        (OutputSTR, {"lambda2": 0.0}, "needs f_inv0 > 0"),
        (MRAC, {"f_gain": 0.0}, "f_gain must be > 0"),
        (MRAC, {"k_gain": -1.0}, "k_gain must be >= 0"),
    ],
)
def test_bad_parameters(cls: Any, kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


@pytest.mark.parametrize("cls", LAWS)
def test_bad_observations_change_nothing(cls: Any) -> None:
    law = cls()
    law.observe(at_error(100.0), 1000.0, 50.0)
    before = law.status()
    for args in ((math.nan, 1.0, 1.0), (1.0, math.inf, 1.0), (1.0, 1.0, -math.inf)):
        with pytest.raises(ValueError, match="must be finite"):
            law.observe(at_error(args[0]), *args[1:])
    with pytest.raises(ValueError, match="e_i must be finite"):
        law.next_pulse(at_error(math.nan))
    assert law.status() == before
