"""The AIC controller: cold start by training, learning loop on a synthetic plant, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aicd.control import AICController, AICMap, MapUpdateError
from aicd.control.protocols import LawContext

from .conftest import D25, P25, TRAIN_DISPL, TRAIN_PULSES


def test_cold_start_needs_training() -> None:
    c = AICController()
    assert c.needs_training()
    assert c.training_pulses() == [-100, 100, 1e3, -1e3, 1e4, -1e4, 1e5, -1e5, 1e6, -1e6]
    with pytest.raises(RuntimeError, match="train it"):
        c.next_pulse(LawContext.at_error(100.0))
    c.train(TRAIN_PULSES, TRAIN_DISPL)
    assert not c.needs_training()
    assert np.round(c.map.p).tolist() == P25  # type: ignore[union-attr]
    assert c.next_pulse(LawContext.at_error(10.0)) == 280.0


def _plant(p_us: float, k: float = 1.3e-6) -> float:
    """A frictional toy axis: no motion below 150 µs, then δ = k·(|p|-150)²·sgn(p)."""
    t = max(abs(p_us) - 150.0, 0.0)
    return float(round(math.copysign(k * t * t, p_us)))


def test_learning_reduces_pulses_per_move() -> None:
    c = AICController(lam=0.1)
    c.train(c.training_pulses(), [_plant(p) for p in c.training_pulses()])
    rng = np.random.default_rng(7)
    counts = []
    y = 0.0
    for _ in range(120):
        r = float(np.round(rng.uniform(-8000, 8000)))
        n = 0
        while abs(r - y) > 1 and n < 50:
            e_i = r - y
            p = c.next_pulse(LawContext.at_error(e_i))
            y += _plant(p)
            c.observe(LawContext.at_error(e_i), p, r - y)
            n += 1
        counts.append(n)
    assert np.mean(counts[-40:]) < np.mean(counts[:40])
    st = c.status()
    assert st["pulses"] == sum(counts)
    assert st["map"]["counters"]["applied"] + st["map"]["counters"]["limited"] > 0
    assert np.all(np.diff(c.map.p) > 0)  # type: ignore[union-attr]


def test_observe_rules_and_guard() -> None:
    c = AICController(AICMap(D25, P25), lam=0.1, update_guard="raise")
    c.observe(LawContext.at_error(0.0), 0.0, 0.0)  # nothing to learn at e_i = 0
    assert c.map is not None and c.map.last_update is None
    before = c.status()
    with pytest.raises(MapUpdateError):
        c.observe(LawContext.at_error(10.0), 280.0, -50.0)
    assert c.status() == before
    for args in ((1.0, float("nan"), 0.0), (float("inf"), 1.0, 0.0)):
        with pytest.raises(ValueError, match="must be finite"):
            c.observe(LawContext.at_error(args[0]), *args[1:])
    assert c.status() == before
    lam0 = AICController(AICMap(D25, P25), lam=0.0)
    lam0.observe(LawContext.at_error(50.0), 900.0, 10.0)
    assert lam0.map is not None and lam0.map.p.tolist() == P25


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"lam": 1.01}, ValueError, "lam"),
        ({"distribution": "three-point"}, ValueError, "distribution"),
        ({"interp": "spline"}, ValueError, "interp"),
        ({"alpha": -0.1}, ValueError, "alpha"),
        ({"stability_b": -1.0}, ValueError, "stability_b"),
        ({"update_guard": "clip"}, ValueError, "update_guard"),
        ({"d_grid": [0, 2, 1]}, ValueError, "d_grid"),
        ({"training_pulses_us": [100, 0]}, ValueError, "nonzero"),
        ({"aic_map": {"d": []}}, TypeError, "AICMap"),
    ],
)
def test_bad_construction(kwargs: dict[str, object], exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        AICController(**kwargs)  # type: ignore[arg-type]
