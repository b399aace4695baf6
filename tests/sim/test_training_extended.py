"""The extended cold start (``controller.aic.training: extended``,
aicd.control.training_plan, module doc 4.): longer pulses until each map point is
bracketed by what moved, instead of extrapolating below break-away. Virtual time only."""

from __future__ import annotations

import math

import pytest

from aicd.bench.evolution import TEN_POINT_GRID, with_aic_training
from aicd.bench.study_job import study_config, train_cold
from aicd.config import load_config_text
from aicd.configfile import ConfigError
from aicd.control.config import DEFAULT_TRAINING_PULSES_US
from aicd.control.factory import make_controller
from aicd.control.training import training_table
from aicd.control.training_plan import MAX_EXTENSION, TrainingPlan
from aicd.engine.link import LocalEngineLink


def dead_time_axis(p_us: float) -> float:
    """A brake with break-away: nothing moves below 1150 µs, then d = 1.6e-6 (p - 1150)²."""
    m = abs(p_us)
    return 0.0 if m <= 1150.0 else math.copysign(math.floor(1.6e-6 * (m - 1150.0) ** 2), p_us)


def walk(plan: TrainingPlan, move=dead_time_axis) -> list[tuple[float, float]]:  # type: ignore[no-untyped-def]
    y = 0.0
    while (p := plan.next_pulse(y)) is not None:
        d = move(p)
        plan.record(p, d)
        y += d
    return plan.measured


def test_the_source_vector_alone_without_a_grid() -> None:
    plan = TrainingPlan(DEFAULT_TRAINING_PULSES_US)
    assert [p for p, _ in walk(plan)] == list(DEFAULT_TRAINING_PULSES_US)
    assert plan.extension_us == []


def test_every_point_the_moves_reach_is_bracketed() -> None:
    plan = TrainingPlan(DEFAULT_TRAINING_PULSES_US, extend_grid_counts=TEN_POINT_GRID)
    pairs = walk(plan)
    assert [p for p, _ in pairs[:10]] == list(DEFAULT_TRAINING_PULSES_US)  # the source's first
    assert 0 < len(plan.extension_us) <= MAX_EXTENSION
    assert plan.unbracketed(1.0) == [] and plan.unbracketed(-1.0) == []
    # the d = +-1 and +-10 points now come from pulses that moved about that much
    grid, p0 = training_table([p for p, _ in pairs], [d for _, d in pairs], TEN_POINT_GRID)
    table = dict(zip(grid.tolist(), p0.tolist(), strict=True))
    for g in (1.0, 10.0, -1.0, -10.0):
        assert abs(dead_time_axis(table[g]) - g) <= max(1.0, 0.6 * abs(g)), (g, table[g])
    # the source's vector alone extrapolates them from (0, 0): pulses that move nothing
    src = pairs[:10]
    grid, p_src = training_table([p for p, _ in src], [d for _, d in src], TEN_POINT_GRID)
    assert dead_time_axis(dict(zip(grid.tolist(), p_src.tolist(), strict=True))[10.0]) == 0.0


def test_a_longer_pulse_that_moved_less_stays_out_of_the_table() -> None:
    """The brake's position dependence near break-away: an extension pair that would make
    the table non-monotone is left out (and listed); the source's pairs always stay."""
    plan = TrainingPlan([1e3, 1e4, -1e4], extend_grid_counts=(1.0, 10.0, -10.0))
    pulses = [1e3, 1e4, -1e4, 3162.0, 1778.0, 2371.0]
    moves = [0.0, 170.0, -160.0, 20.0, 25.0, 12.0]  # 1778 µs moved more than 3162 µs
    plan.extension_us = [3162.0, 1778.0, 2371.0]
    kept_p, kept_d = plan.table_pairs(pulses, moves)
    assert kept_p == [1e3, 1e4, -1e4, 3162.0, 2371.0]
    assert kept_d == [0.0, 170.0, -160.0, 20.0, 12.0]
    assert plan.inconsistent_us == [1778.0]
    assert plan.status()["inconsistent_us"] == [1778.0]
    with pytest.raises(ValueError, match="not monotone"):
        training_table(pulses, moves, (1.0, 10.0, -10.0))
    training_table(kept_p, kept_d, (1.0, 10.0, -10.0))  # monotone: no ValueError
    # without an extension, every measured pair is passed on
    plain = TrainingPlan([1e3, 1e4, -1e4])
    assert plain.table_pairs(pulses, moves) == (pulses, moves)


def test_the_option_is_validated_by_file_line_and_key() -> None:
    text = "driver:\n  name: sim\ncontroller:\n  method: aic\n  aic:\n    training: longer\n"
    with pytest.raises(ConfigError, match=r"cfg.yaml:6: controller.aic.training.*'extended'"):
        load_config_text(text, "cfg.yaml")
    ok = load_config_text(text.replace("longer", "extended"), "cfg.yaml")
    assert ok.config.controller.aic.training == "extended"
    plain = text.replace("  aic:\n    training: longer\n", "")
    assert load_config_text(plain).config.controller.aic.training == "source"


def _trained_map(training: str) -> tuple[dict[float, float], dict[str, object]]:
    law = make_controller("aic", d_grid=TEN_POINT_GRID)
    cfg = with_aic_training(study_config("ecp220", "aic", 1), training)
    link = LocalEngineLink(cfg, laws={"aic": law}, samples=False)
    link.start()
    try:
        done = train_cold(link, "aic")
    finally:
        link.stop()
    m = law.map  # type: ignore[attr-defined]
    return dict(zip(m.d.tolist(), m.p.tolist(), strict=True)), dict(done["training"])


def test_on_the_chapter_5_brake_the_small_points_come_from_moves() -> None:
    """The source's +-100 and +-1000 µs pulses move nothing on ecp220: its d = +-1, +-10
    points are extrapolated below the 1000 µs that did not move; extended, they are not."""
    src, _ = _trained_map("source")
    ext, training = _trained_map("extended")
    assert training["extension_us"]
    for g in (1.0, -1.0, 10.0, -10.0):
        assert abs(src[g]) < 1000.0  # below a pulse measured to move nothing
        assert abs(ext[g]) > 1000.0, (g, ext[g])
