"""Operator commands in the engine, on the simulated ECP 220 in virtual time: bounded
training, recovery moves, jog, enable/disable, position offsets, and commands refused
before they are queued (never a phantom job)."""

from __future__ import annotations

from typing import Any

import pytest

from aicd.config import AicdConfig
from aicd.engine.link import LocalEngineLink
from drivers.base import DriverState


def sim_link(seed: int = 3, **engine: Any) -> LocalEngineLink:
    cfg = AicdConfig.model_validate(
        {
            "driver": {
                "name": "sim",
                "params": {"preset": "ecp220", "seed": seed, "clock": "virtual"},
            },
            "engine": engine,
        }
    )
    link = LocalEngineLink(cfg)
    link.start()
    return link


def events(link: LocalEngineLink) -> list[dict[str, Any]]:
    return link.poll_events(1_000_000)


def answer(evs: list[dict[str, Any]], cid: str, kind: str) -> dict[str, Any]:
    found = [e for e in evs if e.get("cmd_id") == cid and e["ev"] == kind]
    assert found, (kind, cid, [e for e in evs if e["ev"] in ("error", "done", "ack")])
    return found[-1]


def train(link: LocalEngineLink, cid: str = "t") -> list[dict[str, Any]]:
    link.post({"cmd": "map.train", "id": cid})
    link.run()
    return events(link)


def test_training_stays_inside_tight_soft_limits() -> None:
    lo, hi = -5000, 5000
    link = sim_link(soft_limit_min_counts=lo, soft_limit_max_counts=hi)
    evs = train(link)
    assert not [e for e in evs if e["ev"] == "fault"], "training tripped a limit"
    done = answer(evs, "t", "done")
    assert done["met"], done
    t = done["training"]
    assert t["stopped"] and t["skipped_us"], t  # the 1e5 / 1e6 µs pulses never ran
    assert max(abs(p) for p in t["pulses_us"]) < 1e5
    positions = [e["y_f"] for e in evs if e["ev"] == "pulse"]
    assert all(lo <= y <= hi for y in positions), positions
    # the map it made works for a move inside the range
    assert link.move(1500, tolerance=2)["met"]


def test_training_uses_the_source_vector_when_the_limits_do_not_bind() -> None:
    link = sim_link()
    done = answer(train(link), "t", "done")
    assert done["met"] and done["reason"] == "trained"
    from aicd.control.config import DEFAULT_TRAINING_PULSES_US

    assert done["training"]["pulses_us"] == list(DEFAULT_TRAINING_PULSES_US)
    assert done["training"]["stopped"] is None


def _outside_after_a_soft_limit_fault() -> LocalEngineLink:
    link = sim_link(soft_limit_min_counts=-3000, soft_limit_max_counts=3000)
    link.post({"cmd": "pulses", "id": "push", "pulses_us": [150_000.0]})
    link.run(seconds=2.0, until_idle=False)
    evs = events(link)
    assert next(e for e in evs if e["ev"] == "fault")["reason"] == "soft_limit"
    link.run(seconds=1.0, until_idle=False)  # it coasts on, past the limit
    link.post({"cmd": "reset", "id": "r"})
    link.run(seconds=0.01, until_idle=False)
    assert answer(events(link), "r", "ack")["was_fault"] is True
    assert link.status()["position_counts"] > 3000
    return link


def test_after_a_soft_limit_fault_only_a_recovery_move_is_allowed() -> None:
    link = _outside_after_a_soft_limit_fault()
    link.engine.set_law("aic", _aic_trained_elsewhere())
    link.post({"cmd": "map.train", "id": "t2"})
    link.post({"cmd": "pulses", "id": "p2", "pulses_us": [100.0]})
    link.run(seconds=0.01, until_idle=False)
    evs = events(link)
    for cid in ("t2", "p2"):
        assert "recovery move" in answer(evs, cid, "error")["message"]
    done = link.move(0, tolerance=5)
    assert done["met"], done
    assert not [e for e in events(link) if e["ev"] == "fault"]
    # the limits are back in force after the recovery move
    assert link.status()["kernel"]["soft_max"] == 3000


def _aic_trained_elsewhere() -> Any:
    """An AIC law with a map trained on another plant seed (no motion on this one)."""
    other = sim_link(seed=11)
    train(other)
    return other.engine.law("aic")


def test_jog_moves_relative_with_capped_pulses() -> None:
    link = sim_link()
    train(link)
    y0 = link.status()["position_counts"]
    link.post({"cmd": "jog", "id": "j", "counts": 300, "tolerance": 2, "max_pulse_us": 20_000})
    link.run()
    evs = events(link)
    done = answer(evs, "j", "done")
    assert done["met"] and done["reference"] == y0 + 300
    assert all(abs(e["p_us"]) <= 20_000 for e in evs if e["ev"] == "pulse")
    assert abs(link.status()["position_counts"] - (y0 + 300)) <= 2


@pytest.mark.parametrize(
    ("cmd", "match"),
    [
        ({"counts": 0}, "nonzero integer"),
        ({"counts": 1.5}, "nonzero integer"),
        ({"counts": True}, "nonzero integer"),
        ({"counts": 10, "tolerance": -1}, "tolerance"),
        ({"counts": 10, "max_pulse_us": -5}, "max_pulse_us"),
        ({"counts": 10_000_000}, "soft limits"),
    ],
)
def test_bad_jog_is_refused_and_changes_nothing(cmd: dict[str, Any], match: str) -> None:
    link = sim_link()
    train(link)
    y0 = link.status()["position_counts"]
    link.post({"cmd": "jog", "id": "j", **cmd})
    link.run()
    evs = events(link)
    assert match in answer(evs, "j", "error")["message"]
    assert not [e for e in evs if e["ev"] == "pulse"]
    assert link.status()["position_counts"] == y0 and link.engine.idle()


def test_disable_zeroes_refuses_motion_and_enable_restores() -> None:
    link = sim_link()
    train(link)
    link.post({"cmd": "pulses", "id": "long", "pulses_us": [500_000.0]})
    link.run(seconds=0.05, until_idle=False)
    assert link.status()["effort"] != 0.0
    link.post({"cmd": "disable", "id": "d"})
    link.run(seconds=0.001, until_idle=False)
    evs = events(link)
    assert answer(evs, "d", "ack")["enabled"] is False
    assert answer(evs, "long", "done")["reason"] == "disabled"
    assert link.status()["effort"] == 0.0
    assert link.driver.state is DriverState.INACTIVE
    assert link.status()["state"] == "disabled" and link.status()["enabled"] is False
    link.run(seconds=1.0, until_idle=False)  # coasting while disabled is no fault
    for cmd in (
        {"cmd": "move", "reference": 10},
        {"cmd": "map.train"},
        {"cmd": "jog", "counts": 5},
    ):
        link.post({**cmd, "id": "m"})
        link.run(seconds=0.001, until_idle=False)
        assert "disabled" in answer(events(link), "m", "error")["message"]
    link.post({"cmd": "enable", "id": "e"})
    link.run(seconds=0.001, until_idle=False)
    assert answer(events(link), "e", "ack")["enabled"] is True
    assert link.driver.state is DriverState.ACTIVE
    assert link.move(link.status()["position_counts"] + 500, tolerance=2)["met"]


def test_position_set_shifts_every_reading_and_keeps_the_checks_quiet() -> None:
    link = sim_link(max_jump_counts=100, runaway_counts=20)
    train(link)
    y0 = link.status()["position_counts"]
    link.post({"cmd": "position.set", "id": "z", "position": 0})
    link.run(seconds=0.05, until_idle=False)
    evs = events(link)
    ack = answer(evs, "z", "ack")
    assert ack["position_counts"] == 0 and ack["offset_counts"] == -y0
    assert not [e for e in evs if e["ev"] == "fault"]  # a 1e4-count "jump" is not a fault
    assert link.status()["position_counts"] == 0
    assert link.move(1000, tolerance=1)["met"]
    assert abs(link.status()["position_counts"] - 1000) <= 1
    # restoring an offset (as the daemon does at start-up)
    link.post({"cmd": "position.set", "id": "o", "offset": 0})
    link.run(seconds=0.01, until_idle=False)
    assert answer(events(link), "o", "ack")["position_counts"] == link.status()["position_counts"]


@pytest.mark.parametrize(
    ("cmd", "match"),
    [
        ({}, "exactly one of"),
        ({"position": 1, "offset": 2}, "exactly one of"),
        ({"position": 1.5}, "integer"),
        ({"offset": "3"}, "integer"),
        ({"position": 2**60}, "out of range"),
    ],
)
def test_bad_position_set_is_refused(cmd: dict[str, Any], match: str) -> None:
    link = sim_link()
    link.post({"cmd": "position.set", "id": "z", **cmd})
    link.run(seconds=0.001, until_idle=False)
    assert match in answer(events(link), "z", "error")["message"]
    assert link.status()["position_offset_counts"] == 0


def test_a_law_that_cannot_be_built_is_refused_before_it_is_queued() -> None:
    link = sim_link()  # no AIC map yet, controller.fixed.b null
    link.post({"cmd": "move", "id": "f", "reference": 100, "method": "fixed"})
    link.post({"cmd": "move", "id": "a", "reference": 100})  # AIC without a map
    link.run()
    evs = events(link)
    assert "no AIC map" in answer(evs, "f", "error")["message"]
    assert link.engine.idle(), "no phantom job"
    # AIC without a map fails its move (next_pulse raises) and leaves nothing behind
    assert answer(evs, "a", "done")["met"] is False
    assert link.engine.idle()


def test_fixed_law_from_the_map_works() -> None:
    link = sim_link()
    train(link)
    done = link.move(2000, tolerance=7, method="fixed")
    assert done["method"] == "fixed"
    fixed = link.engine.law("fixed")
    assert fixed.status()["b_source"] == "aic map"
    assert 1e-7 < fixed.b < 1e-5
    assert link.move(0, tolerance=7, method="fixed")["pulses"] >= 1


def test_reset_without_a_fault_says_so() -> None:
    link = sim_link()
    link.post({"cmd": "reset", "id": "r"})
    link.run(seconds=0.001, until_idle=False)
    assert answer(events(link), "r", "ack")["was_fault"] is False
