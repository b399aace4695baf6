"""The per-sample Python loop (the real-time code path, here on a virtual clock) and the
compiled virtual-time loop give the same results on the same seed."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from aicd.config import AicdConfig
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


def _session(fast: bool) -> tuple[list[dict[str, Any]], np.ndarray, Any]:
    link = LocalEngineLink(_sim_config(), fast=fast)
    link.start()
    link.post({"cmd": "map.train", "id": "train"})
    link.post({"cmd": "run", "id": "r", "references": [2000, 0, 137, -450], "tolerance": 1})
    link.post({"cmd": "move", "id": "pid", "reference": 800, "tolerance": 5, "method": "pid"})
    link.run()
    evs = [e for e in link.poll_events(100_000) if e["ev"] in ("pulse", "done", "fault", "error")]
    samples = link.read_samples(10_000_000)
    state = link.driver.compiled_plant()[2].copy()  # type: ignore[attr-defined]
    link.stop()
    return evs, samples, state


@pytest.mark.slow
def test_python_and_compiled_paths_agree() -> None:
    ev_py, s_py, st_py = _session(fast=False)
    ev_c, s_c, st_c = _session(fast=True)
    assert any(e["ev"] == "pulse" and not e["training"] for e in ev_c)
    assert [e for e in ev_c if e["ev"] == "fault"] == []
    assert ev_py == ev_c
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
