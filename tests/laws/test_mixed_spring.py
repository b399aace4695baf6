"""aic-mixed against a steady load: on ``ecp220-spring`` (a return spring that beats the
brake beyond about 3300 counts, docs/plant.md) plain AIC cannot stay on a far target and
aic-mixed, holding its learned effort between pulses, can. Both laws start from the map
their own cold start learned on ``ecp220`` (AIC's training is refused on the spring
preset: its long pulses slide back), moved into an engine on the spring preset through
``law.set_state``; virtual time, so the outcome is deterministic. ``pytest -s`` prints
the figures."""

from __future__ import annotations

from typing import Any

from aicd.config import AicdConfig
from aicd.engine.link import LocalEngineLink

TRAJECTORY = (2000, 0, 4000, 0, 6000, 0, -6000, 0)  # docs/plant.md's spring trajectory
HOLD_MAX = 0.8


def _link(preset: str, method: str, hold_max: float) -> LocalEngineLink:
    cfg = AicdConfig.model_validate(
        {
            "driver": {"name": "sim", "params": {"preset": preset, "seed": 1, "clock": "virtual"}},
            "engine": {"watchdog_ms": 0, "hold_max": hold_max},
            "controller": {"method": method, "n_max": 200},
        }
    )
    link = LocalEngineLink(cfg, samples=False)
    link.start()
    return link


def _trajectory(method: str, hold_max: float) -> list[dict[str, Any]]:
    return _run(method, hold_max)[0]


def _run(method: str, hold_max: float) -> tuple[list[dict[str, Any]], Any]:
    """The trajectory's ``done`` results and the law's state at its end."""
    rig = _link("ecp220", method, 0.0)
    try:
        rig.post({"cmd": "law.train", "id": "t", "method": method})
        rig.run()
        states = [e for e in rig.poll_events(1_000_000) if e.get("ev") == "law_state"]
        learned = [e for e in states if e["method"] == method][-1]
    finally:
        rig.stop()
    sprung = _link("ecp220-spring", method, hold_max)
    try:
        sprung.post({"cmd": "law.set_state", "id": "s", "method": method,
                     "fingerprint": learned["fingerprint"], "state": learned["state"]})  # fmt: skip
        sprung.run()
        assert not [e for e in sprung.poll_events(1_000_000) if e.get("ev") == "error"]
        done, states = [], []
        for r in TRAJECTORY:
            done.append(sprung.move(r, 1, method))
            evs = sprung.poll_events(1_000_000)
            states += [e["state"] for e in evs if e.get("ev") == "law_state"]
        return done, states[-1]
    finally:
        sprung.stop()


def test_aic_mixed_stays_on_targets_the_spring_pulls_plain_aic_off() -> None:
    aic = _trajectory("aic", 0.0)
    mixed = _trajectory("aic-mixed", HOLD_MAX)
    for name, done in (("aic", aic), ("aic-mixed", mixed)):
        print(
            f"{name}: met {sum(d['met'] for d in done)} of {len(done)}, "
            f"pulses {sum(d['pulses'] for d in done)}, "
            f"rests {[d['y'] for d in done]}"
        )
    assert [d["met"] for d in mixed] == [True] * len(TRAJECTORY)
    assert all(abs(d["y"] - r) <= 1 for d, r in zip(mixed, TRAJECTORY, strict=True))
    missed = [r for d, r in zip(aic, TRAJECTORY, strict=True) if not d["met"]]
    assert 6000 in missed and -6000 in missed  # beyond the brake: it slides back
    assert sum(d["pulses"] for d in mixed) < sum(d["pulses"] for d in aic) / 2


def test_with_engine_hold_max_0_aic_mixed_moves_as_aic_while_its_table_integrates() -> None:
    """engine.hold_max 0 is the engine's "holding off" (not an unlimited clamp): the
    hold aic-mixed asks for is not output, so its pulses, rests and map are AIC's; the
    law does not see the engine's setting, so its table still integrates the resting
    errors (the header's rule)."""
    aic = _trajectory("aic", 0.0)
    mixed, state = _run("aic-mixed", 0.0)
    assert [(d["met"], d["pulses"], d["y"]) for d in mixed] == [
        (d["met"], d["pulses"], d["y"]) for d in aic
    ]
    assert state["hold_updates"] > 0 and any(h != 0.0 for _, h in state["holds"]), state
