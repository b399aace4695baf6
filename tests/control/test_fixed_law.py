"""Fixed law t_p = sqrt(|d|/b) and its output-STR initialisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aicd.control import FixedLaw, fixed_b_from_output_str
from aicd.control.protocols import LawContext


def test_fixed_law_pulses() -> None:
    law = FixedLaw(9.8e-7)
    assert law.next_pulse(LawContext.at_error(2000.0)) == pytest.approx(math.sqrt(2000.0 / 9.8e-7))
    assert law.next_pulse(LawContext.at_error(-1.0)) == pytest.approx(-math.sqrt(1.0 / 9.8e-7))
    assert law.next_pulse(LawContext.at_error(0.0)) == 0.0
    law.observe(LawContext.at_error(2000.0), 45175.0, 3.0)
    assert law.status() == {
        "name": "fixed",
        "b": 9.8e-7,
        "b_source": "config",
        "steps": 1,
        "last": {"e_i": 2000.0, "p_us": 45175.0, "e_f": 3.0},
    }
    assert law.b == 9.8e-7  # it never learns


def test_init_from_observations() -> None:
    rng = np.random.default_rng(3)
    b = 9.8e-7
    us = rng.uniform(1e6, 4e9, 1000) * rng.choice([-1, 1], 1000)
    pairs = [(float(u), float(b * u + rng.normal(0, 2))) for u in us]
    init = fixed_b_from_output_str(pairs)
    assert len(init.history) == 1000
    assert init.b == pytest.approx(float(np.mean(init.history[-100:])))
    assert init.b == pytest.approx(b, rel=0.01)


def test_init_from_a_callable_plant() -> None:
    rng = np.random.default_rng(4)
    calls: list[float] = []

    def move(p_us: float) -> float:
        calls.append(p_us)
        return 1.2e-6 * p_us * abs(p_us)

    errors = rng.uniform(-4000, 4000, 2000)
    init = fixed_b_from_output_str(move, errors=errors, n_iter=300, n_last=50)
    assert len(calls) == 300
    assert init.b == pytest.approx(1.2e-6, rel=1e-6)


def test_bad_input() -> None:
    for b in (0.0, -1e-7, math.nan, math.inf):
        with pytest.raises(ValueError, match="b must be"):
            FixedLaw(b)
    with pytest.raises(ValueError, match="need 1000 iterations"):
        fixed_b_from_output_str([(1e6, 1.0)] * 10)
    with pytest.raises(ValueError, match="n_last"):
        fixed_b_from_output_str([(1e6, 1.0)] * 10, n_iter=10, n_last=11)
    with pytest.raises(ValueError, match="needs errors"):
        fixed_b_from_output_str(lambda p: 1.0)
    with pytest.raises(ValueError, match="pair"):
        fixed_b_from_output_str([(1e6, 1.0, 2.0)], n_iter=1, n_last=1)  # type: ignore[list-item]
    with pytest.raises(ValueError, match="must be finite"):
        fixed_b_from_output_str([(math.nan, 1.0)], n_iter=1, n_last=1)
    law = FixedLaw(1e-6)
    with pytest.raises(ValueError, match="e_i must be finite"):
        law.observe(LawContext.at_error(math.nan), 1.0, 1.0)
    assert law.status()["steps"] == 0


class _SquareLawMap:
    """A map whose lookup is p = sqrt(|d|/b_true) (b differs by direction)."""

    def __init__(self, b_pos: float, b_neg: float) -> None:
        self.b_pos, self.b_neg = b_pos, b_neg

    def lookup(self, e: float) -> float:
        b = self.b_pos if e > 0 else self.b_neg
        return math.copysign(math.sqrt(abs(e) / b), e)


def test_fixed_b_from_map_is_the_mean_of_both_directions_at_2000() -> None:
    from aicd.control.fixed_law import fixed_b_from_map

    # closed form: |d|/p(d)^2 = b in each direction, so b = mean(b_pos, b_neg)
    assert fixed_b_from_map(_SquareLawMap(8e-7, 1.2e-6)) == pytest.approx(1e-6)


def test_fixed_b_from_map_with_a_real_aic_map() -> None:
    from aicd.control.aicmap import AICMap
    from aicd.control.fixed_law import fixed_b_from_map

    d = [-1e4, -1e3, -100.0, 0.0, 100.0, 1e3, 1e4]
    p = [-1e5, -3e4, -1e4, 0.0, 1e4, 3e4, 1e5]
    m = AICMap(d, p)
    # log-log between (1000, 3e4) and (1e4, 1e5) at 2000: p = 3e4 * (2)^(log(10/3)/log(10))
    p2000 = 3e4 * 2 ** (math.log10(1e5 / 3e4))
    assert fixed_b_from_map(m) == pytest.approx(2000 / p2000**2, rel=1e-9)


def test_fixed_b_from_map_refuses_no_map() -> None:
    from aicd.control.fixed_law import fixed_b_from_map

    with pytest.raises(ValueError, match="no AIC map"):
        fixed_b_from_map(None)
