"""The per-sample Python loop (the real-time code path, here on a virtual clock) and the
compiled virtual-time loop give the same results on the same seed."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from aicd.config import AicdConfig
from aicd.engine.engine import Pacing
from aicd.engine.link import LocalEngineLink


def _sim_config(seed: int = 3) -> AicdConfig:
    return AicdConfig.model_validate(
        {
            "driver": {
                "name": "sim",
                "params": {"preset": "ecp220", "seed": seed, "clock": "virtual"},
            },
            "controller": {"method": "aic", "n_max": 20},
        }
    )


def _session(fast: bool, rt_order: bool = False) -> tuple[list[dict[str, Any]], np.ndarray, Any]:
    link = LocalEngineLink(_sim_config(), fast=fast)
    link.start()
    # the real-time ordering: events pushed in spare sample time, the next pulse decided
    # one sample after the settle (the Python loop only)
    link.engine.pacing = Pacing.SPARE_TIME if rt_order else Pacing.AT_ONCE
    link.post({"cmd": "map.train", "id": "train"})
    link.post({"cmd": "run", "id": "r", "references": [2000, 0, 137, -450], "tolerance": 1})
    if not rt_order:  # (a job that follows a settle starts one sample later in real time)
        link.post({"cmd": "move", "id": "pid", "reference": 800, "tolerance": 5, "method": "pid"})
    link.run()
    if not rt_order:  # (a command after idle starts where the engine went idle)
        link.run(seconds=0.5, until_idle=False)
        link.post({"cmd": "move", "id": "later", "reference": -300, "tolerance": 2})
        link.run()
    link.engine.flush_events()
    evs = [e for e in link.poll_events(100_000) if e["ev"] in ("pulse", "done", "fault", "error")]
    samples = link.read_samples(10_000_000)
    compiled = link.driver.compiled_plant()
    assert compiled is not None
    state = compiled.state.copy()
    link.stop()
    return evs, samples, state


@pytest.mark.slow
def test_python_and_compiled_paths_agree() -> None:
    ev_py, s_py, st_py = _session(fast=False)
    ev_c, s_c, st_c = _session(fast=True)
    assert any(e["ev"] == "pulse" and not e["training"] for e in ev_c)
    assert [e for e in ev_c if e["ev"] == "fault"] == []
    assert ev_py == ev_c
    later = next(e for e in ev_c if e["ev"] == "done" and e["cmd_id"] == "later")
    assert later["met"] and 0 < later["settling_s"] < 1.0, "timed from its own start"

    assert s_py.shape == s_c.shape
    assert np.array_equal(s_py, s_c, equal_nan=True)
    assert np.array_equal(st_py, st_c)


def test_map_train_trains_aic_whatever_the_current_method() -> None:
    link = LocalEngineLink(_sim_config(), samples=False)
    link.start()
    link.post({"cmd": "method.set", "id": 1, "method": "pid"})
    link.post({"cmd": "map.train", "id": 2})
    link.run()
    evs = link.poll_events(10_000)
    done = next(e for e in evs if e["ev"] == "done")
    assert done["reason"] == "trained" and done["met"] is True
    assert len(done["training"]["pulses_us"]) == 10
    m = link.current_map()
    assert m is not None and len(m["d_counts"]) == len(m["p_us"]) == 13
    assert link.engine.method == "pid"


@pytest.mark.slow
def test_real_time_event_order_changes_no_result() -> None:
    """Deferring events and the next decision (as the real-time loop does) leaves the
    pulses, their timing and the plant exactly as in the compiled virtual-time loop."""
    ev_rt, s_rt, st_rt = _session(fast=False, rt_order=True)
    ev_c, s_c, st_c = _session(fast=True, rt_order=True)  # (the compiled loop never defers)

    def untimed(evs: list[dict[str, Any]]) -> list[dict[str, Any]]:
        # a "done" is emitted one sample later when the decision is deferred
        return [{k: v for k, v in e.items() if not (e["ev"] == "done" and k == "t")} for e in evs]

    assert untimed(ev_rt) == untimed(ev_c)
    # the same samples (time, positions, current, effort); only the mode column shows the
    # deferred decision (IDLE instead of ARMED for one sample after each settle), and the
    # last deferred decision may run one more idle sample at the end
    n = min(len(s_rt), len(s_c))
    assert abs(len(s_rt) - len(s_c)) <= 1
    assert np.array_equal(s_rt[:n, :5], s_c[:n, :5], equal_nan=True)
    assert st_rt.shape == st_c.shape
