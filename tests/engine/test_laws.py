"""Laws reach the engine through the protocols and the law registry: any non-empty name
for a given law, a refusal that names the known laws, and the generic law state of a
StatefulLaw (published, set with a matching fingerprint, refused otherwise)."""

from __future__ import annotations

from typing import Any

import pytest
from enginekit import FixedLaw, toy_link

from aicd.control.protocols import LawContext
from aicd.control.registry import law_names


class StatefulFixed(FixedLaw):
    """A test law with a learned state: a gain, one number."""

    name = "stateful-test"

    def __init__(self) -> None:
        super().__init__([])
        self.gain = 1.0

    def next_pulse(self, ctx: LawContext) -> float:
        return 2000.0 * self.gain if ctx.e_i_counts > 0 else -2000.0 * self.gain

    def state_dict(self) -> dict[str, Any] | None:
        return {"gain": self.gain}

    def load_state(self, state: dict[str, Any] | None) -> None:
        if state is None:
            self.gain = 1.0
            return
        gain = state.get("gain")
        if not isinstance(gain, float) or not gain > 0:
            raise ValueError(f"gain must be a number > 0, got {gain!r}")
        self.gain = gain

    def state_fingerprint(self) -> str:
        return "stateful-test/v1"


def _answers(evs: list[dict[str, Any]], cid: str) -> list[dict[str, Any]]:
    return [e for e in evs if e.get("cmd_id") == cid and e["ev"] in ("ack", "error", "done")]


def test_a_law_given_under_its_own_name_runs_a_move(fast: bool) -> None:
    law = FixedLaw([3000.0, 3000.0, 3000.0])
    link, _drv = toy_link(fast=fast, laws={"my-variant": law})
    link.post(
        {"cmd": "move", "id": "m", "reference": 50, "tolerance": 1000, "method": "my-variant"}
    )
    link.run()
    done = _answers(link.poll_events(100_000), "m")[-1]
    assert done["ev"] == "done" and done["method"] == "my-variant"


def test_an_unknown_method_is_refused_naming_the_known_laws() -> None:
    link, _drv = toy_link(laws={"my-variant": FixedLaw([])})
    link.post({"cmd": "move", "id": "m", "reference": 50, "tolerance": 1, "method": "magic"})
    link.post({"cmd": "method.set", "id": "s", "method": 7})
    link.run()
    evs = link.poll_events(100_000)
    (err,) = _answers(evs, "m")
    assert err["ev"] == "error" and "unknown method 'magic'" in err["message"]
    assert all(name in err["message"] for name in (*law_names(), "my-variant"))
    (err,) = _answers(evs, "s")
    assert err["message"] == "method must be a law's name (a non-empty string), got 7"
    assert link.engine.method == "aic" and link.engine.idle()


def test_set_law_refuses_what_is_not_a_law() -> None:
    link, _drv = toy_link()
    with pytest.raises(TypeError, match="not a control law"):
        link.engine.set_law("aic", object())
    with pytest.raises(ValueError, match="non-empty"):
        link.engine.set_law("", FixedLaw([]))
    assert type(link.engine.law("aic")).__name__ == "AICController"


def test_a_stateful_law_publishes_and_takes_its_state(fast: bool) -> None:
    law = StatefulFixed()
    link, _drv = toy_link(fast=fast, laws={"st": law})
    link.post({"cmd": "method.set", "id": "ms", "method": "st"})
    link.run()
    evs0 = link.poll_events(100_000)
    states = [e for e in evs0 if e["ev"] == "law_state" and e["method"] == "st"]
    assert states[-1] == {
        "ev": "law_state",
        "method": "st",
        "fingerprint": "stateful-test/v1",
        "state": {"gain": 1.0},
        "t": states[-1]["t"],
    }
    bad = {"cmd": "law.set_state", "method": "st", "state": {"gain": 2.0}}
    link.post({**bad, "id": "fp", "fingerprint": "aic/v3"})
    link.post({**bad, "id": "neg", "state": {"gain": -1.0}, "fingerprint": "stateful-test/v1"})
    link.post({**bad, "id": "nostate", "method": "pid", "fingerprint": "x"})
    link.run()
    evs = link.poll_events(100_000)
    (fp,) = _answers(evs, "fp")
    assert fp["ev"] == "error"
    assert "'aic/v3'" in fp["message"] and "'stateful-test/v1'" in fp["message"]
    (neg,) = _answers(evs, "neg")
    assert neg["ev"] == "error" and "gain must be a number > 0" in neg["message"]
    (nostate,) = _answers(evs, "nostate")
    assert nostate["ev"] == "error" and "keeps no state" in nostate["message"]
    assert law.gain == 1.0, "a refused state changed nothing"
    link.post({**bad, "id": "ok", "fingerprint": "stateful-test/v1"})
    link.run()
    evs = link.poll_events(100_000)
    assert _answers(evs, "ok")[0]["ev"] == "ack" and law.gain == 2.0
    assert [e["state"] for e in evs if e["ev"] == "law_state"][-1] == {"gain": 2.0}


def test_law_train_names_its_law_and_refuses_an_untrainable_one() -> None:
    link, _drv = toy_link(laws={"st": StatefulFixed()})
    link.post({"cmd": "law.train", "id": "none"})
    link.post({"cmd": "law.train", "id": "st", "method": "st"})
    link.run()
    evs = link.poll_events(100_000)
    (none,) = _answers(evs, "none")
    assert none["ev"] == "error" and none["message"].startswith("method must be a law's name")
    assert any(
        e["ev"] == "error" and "has no training" in e["message"] for e in _answers(evs, "st")
    )
    assert link.engine.idle() and link.status()["effort"] == 0.0


def test_law_set_state_for_aic_updates_its_map_channel_and_map_event() -> None:
    from aicd.control.aic import AICController

    link, _ = toy_link()
    try:
        law = link.engine.law("aic")
        assert isinstance(law, AICController) and link.current_map() is None
        trained = AICController()
        trained.train([-1e4, 1e4, -1e3, 1e3], [-300.0, 300.0, -20.0, 20.0])
        state = trained.state_dict()
        link.post({"cmd": "law.set_state", "id": "s", "method": "aic", "state": state,
                   "fingerprint": law.state_fingerprint()})  # fmt: skip
        link.run()
        evs = link.poll_events(10_000)
        assert any(e["ev"] == "ack" and e["cmd_id"] == "s" for e in evs), evs
        maps = [e["map"] for e in evs if e["ev"] == "map"]
        assert maps and maps[-1] is not None and maps[-1]["p_us"] == trained.map.to_dict()["p_us"]
        assert link.current_map() == maps[-1]
        assert any(e["ev"] == "law_state" and e["method"] == "aic" for e in evs)
    finally:
        link.stop()
