"""Figure 17 in the engine: pulses until |e| <= tol or n_max, settle detection, what is
learned and what is not, and commands that are refused without changing anything."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
from enginekit import FixedLaw, toy_link

from aicd.engine.clock import VirtualClock

PERIOD_NS = 100_000


def _events(link: Any, kind: str | None = None) -> list[dict[str, Any]]:
    evs = link.poll_events(100_000)
    return [e for e in evs if kind is None or e["ev"] == kind]


def test_settle_is_200_identical_samples(fast: bool) -> None:
    link, _drv = toy_link(fast=fast)
    link.read_samples()
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [3000.0]})
    link.run()
    rec = _events(link, "pulse")[0]
    assert rec["delta"] > 5
    s = link.read_samples(1_000_000)
    y = s[:, 1]
    last_change = int(np.nonzero(np.diff(y))[0][-1]) + 1  # first sample of the still run
    t_still = s[last_change, 0]
    assert rec["t_s"] == pytest.approx(t_still + 199 * 1e-4, abs=1e-9)
    assert np.all(y[last_change:] == y[last_change])
    assert rec["settle_timeout"] is False


def test_settle_timeout_when_the_axis_never_stops(fast: bool) -> None:
    law = FixedLaw([500.0])
    link, _drv = toy_link(
        fast=fast,
        laws={"aic": law},
        driver_params={"friction": 0.0},
        settle_timeout_s=0.05,
        runaway_counts=0,
        max_jump_counts=0,
    )
    link.post({"cmd": "move", "id": "m", "reference": 100_000, "tolerance": 0})
    link.run(seconds=0.2, until_idle=False)
    rec = _events(link, "pulse")[0]
    assert rec["settle_timeout"] is True
    assert law.observed == [], "a pulse that did not settle is not learned"


def test_inner_loop_until_met(fast: bool) -> None:
    law = FixedLaw([3000.0, 3000.0, 3000.0, 3000.0, 3000.0])
    link, _drv = toy_link(fast=fast, laws={"aic": law})
    link.post({"cmd": "pulses", "id": "probe", "pulses_us": [3000.0]})
    link.run()
    step = _events(link, "pulse")[0]["delta"]
    y0 = link.status()["position_counts"]
    ref = y0 + 3 * step
    link.post({"cmd": "move", "id": "m", "reference": ref, "tolerance": 2})
    link.run()
    evs = _events(link)
    pulses = [e for e in evs if e["ev"] == "pulse"]
    done = next(e for e in evs if e["ev"] == "done")
    assert done["met"] is True and done["reason"] == "met"
    assert done["pulses"] == len(pulses) == 3
    assert next(p["e_i"] for p in pulses) == ref - y0
    for a, b in itertools.pairwise(pulses):
        assert b["y_i"] == a["y_f"] and b["e_i"] == a["e_f"]
    assert [o[1] for o in law.observed] == [3000.0] * 3
    assert done["settling_s"] is not None and 0 < done["settling_s"] < 1.0


def test_inner_loop_gives_up_after_n_max(fast: bool) -> None:
    law = FixedLaw([0.0] * 100)  # a law that never moves the axis
    link, _drv = toy_link(fast=fast, laws={"aic": law})
    link.post({"cmd": "move", "id": "m", "reference": 500, "tolerance": 0})
    link.run()
    done = _events(link, "done")[0]
    assert done["met"] is False and done["reason"] == "n_max" and done["pulses"] == 50


def test_already_within_tolerance_needs_no_pulse(fast: bool) -> None:
    law = FixedLaw([1000.0])
    link, _drv = toy_link(fast=fast, laws={"aic": law})
    y = link.status()["position_counts"]
    link.post({"cmd": "move", "id": "m", "reference": y + 1, "tolerance": 1})
    link.run()
    done = _events(link, "done")[0]
    assert done["met"] and done["pulses"] == 0 and done["settling_s"] == 0.0


class _LateEdgeClock(VirtualClock):
    """A virtual clock whose waits for a pulse end overshoot by 30 µs (a stall)."""

    def wait_until(self, t_ns: int) -> None:
        if t_ns % PERIOD_NS:
            t_ns += 30_000
        super().wait_until(t_ns)


def test_late_pulse_is_marked_and_not_learned() -> None:
    law = FixedLaw([1234.0, 1234.0])
    link, drv = toy_link(fast=False, laws={"aic": law}, late_pulse_bound_us=20.0)
    clock = _LateEdgeClock(link.clock.now_ns())
    link.clock = link.engine.clock = drv.clock = clock
    link.post({"cmd": "move", "id": "m", "reference": 10_000, "tolerance": 0})
    link.run(seconds=0.1, until_idle=False)
    recs = _events(link, "pulse")
    assert recs and recs[0]["late"] is True
    assert recs[0]["edge_error_us"] == pytest.approx(30.0)
    late = [r["p_us"] for r in recs if r["late"]]
    assert late == [1234.0, 1234.0]
    assert [o[1] for o in law.observed if o[1] != 0.0] == [], "late pulses are not learned"
    assert link.status()["late_pulses"] == 2


@pytest.mark.parametrize(
    "cmd",
    [
        {"cmd": "warp", "id": 1},
        {"cmd": "move", "id": 1, "reference": "100", "tolerance": 0},
        {"cmd": "move", "id": 1, "reference": float("nan"), "tolerance": 0},
        {"cmd": "move", "id": 1, "reference": 10.5, "tolerance": 0},
        {"cmd": "move", "id": 1, "reference": 9_000_000, "tolerance": 0},
        {"cmd": "move", "id": 1, "reference": 10, "tolerance": -1},
        {"cmd": "move", "id": 1, "reference": 10, "tolerance": float("inf")},
        {"cmd": "move", "id": 1, "reference": 10, "tolerance": 0, "method": "magic"},
        {"cmd": "run", "id": 1, "references": [], "tolerance": 0},
        {"cmd": "run", "id": 1, "references": [1, "x"], "tolerance": 0},
        {"cmd": "pulses", "id": 1, "pulses_us": [1e9]},
        {"cmd": "pulses", "id": 1, "pulses_us": "100"},
        {"cmd": "method.set", "id": 1, "method": "nope"},
        {"cmd": "map.set", "id": 1, "map": [1, 2]},
    ],
)
def test_bad_commands_are_refused_and_change_nothing(cmd: dict[str, Any]) -> None:
    law = FixedLaw([])
    link, drv = toy_link(fast=True, laws={"aic": law})
    before = link.status()
    writes = list(drv.writes)
    link.post(cmd)
    link.run()
    evs = link.poll_events()
    errors = [e for e in evs if e["ev"] == "error"]
    assert len(errors) == 1 and errors[0]["cmd_id"] == 1, evs
    assert errors[0]["message"]
    assert not [e for e in evs if e["ev"] in ("pulse", "done")]
    after = link.status()
    assert after["pulses"] == before["pulses"]
    assert after["state"] == before["state"] == "idle"
    assert drv.writes == writes
    assert link.engine.method == "aic"


def test_method_set_refused_while_busy() -> None:
    law = FixedLaw([20_000.0])
    link, _drv = toy_link(fast=True, laws={"aic": law})
    link.post({"cmd": "move", "id": "m", "reference": 50_000, "tolerance": 0})
    link.post({"cmd": "method.set", "id": "x", "method": "pid"})
    link.run(seconds=0.001, until_idle=False)
    errs = _events(link, "error")
    assert errs and errs[0]["cmd_id"] == "x" and "busy" in errs[0]["message"]
    assert link.engine.method == "aic"


def test_stop_zeroes_at_once_and_aborts(fast: bool) -> None:
    law = FixedLaw([500_000.0])
    link, drv = toy_link(fast=fast, laws={"aic": law}, soft_limit_max_counts=8_000_000)
    link.post({"cmd": "move", "id": "m", "reference": 1_000_000, "tolerance": 0})
    link.run(seconds=0.01, until_idle=False)
    assert link.status()["effort"] == 1.0
    link.post({"cmd": "stop", "id": "s"})
    link.run(seconds=0.0001, until_idle=False)
    evs = _events(link)
    done = next(e for e in evs if e["ev"] == "done")
    assert done["reason"] == "stopped" and done["met"] is False
    assert drv.plant_log()[-1][1] == 0.0
    assert link.status()["effort"] == 0.0 and drv.effort == 0.0
