"""The fit's loss: free inside a band's core, a share-of-records cost for ZN PID at tol 7."""

from __future__ import annotations

import math

import pytest

from aicd.bench import calibrate as cal
from aicd.bench import fit
from aicd.bench import small_steps as small


def _source_model() -> dict[str, float]:
    src = cal.load_fingerprints()["ecp220"]
    model = {k: float(src[k]) for k in cal.ECP220_NAMES}
    model["pid_hunts"] = 1.0
    model["pid_settled7_fraction"] = 0.0
    return model


def test_the_source_itself_costs_nothing() -> None:
    loss, terms = fit._loss_terms("ecp220", _source_model(), w_closed=1.0, w_hunt=2.0)
    assert loss == 0.0, {k: v for k, v in terms.items() if v}


@pytest.mark.parametrize("fraction", [1 / 3, 2 / 3, 1.0])
def test_pid_at_tol_7_costs_the_share_of_records_that_settle(fraction: float) -> None:
    model = _source_model()
    model["pid_settled7_fraction"] = fraction
    model[small.PID_UNSETTLED] = float(fraction <= 0.5)  # the flag: at most half settle
    loss, terms = fit._loss_terms("ecp220", model, w_closed=1.0, w_hunt=2.0)
    assert terms[small.PID_UNSETTLED] == pytest.approx(2.0 * fraction)
    assert loss == pytest.approx(2.0 * fraction)


def test_without_the_share_the_flag_decides() -> None:
    model = _source_model()
    del model["pid_settled7_fraction"]
    model[small.PID_UNSETTLED] = 0.0
    _loss, terms = fit._loss_terms("ecp220", model, w_closed=1.0, w_hunt=2.0)
    assert terms[small.PID_UNSETTLED] == 2.0


def test_a_closed_loop_figure_inside_its_core_is_free_and_outside_is_not() -> None:
    model = _source_model()
    model["pid_cycle_period_s"] *= 1.4  # |log 1.4| = 0.336 < the margin 0.35
    assert fit._loss_terms("ecp220", model, 1.0, 2.0)[0] == 0.0
    model["pid_cycle_period_s"] *= 1.5 / 1.4
    loss, _ = fit._loss_terms("ecp220", model, 1.0, 2.0)
    assert loss == pytest.approx((math.log(1.5) - fit.CLOSED_MARGIN) ** 2)
