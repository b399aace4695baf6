"""The hand-over: a HybridLaw's reference starts with its sample phase (PID in the
kernel) and switches to pulses at the first sample its HandOver rule allows, with the
output zero at the switch, in the compiled and the Python loop alike; stop and the
watchdog during the sample phase leave the output at zero.

The test law is PID then the fixed law (the real hybrid comes later). The rule is
checked against an independent reading of the sample stream."""

from __future__ import annotations

from typing import Any

import numpy as np
from enginekit import sim_link

from aicd.control.fixed_law import FixedLaw
from aicd.control.pid import PID
from aicd.control.protocols import HandOver, HybridLaw, ImpulseLaw, SampleLaw
from aicd.engine.link import LocalEngineLink
from aicd.engine.registers import Mode

T_NS = 100_000  # 10 kHz


class PidThenFixed:
    """A test HybridLaw: PID near the reference, then fixed-law pulses."""

    name = "pid-then-fixed"

    def __init__(self, rule: HandOver) -> None:
        self.pid = PID(0.02, 0.0, 0.015)  # PD, damped enough to come to rest in the band
        self.fixed = FixedLaw(9.8e-7)
        self.rule = rule

    def sample_phase(self) -> SampleLaw:
        return self.pid

    def impulse_phase(self) -> ImpulseLaw:
        return self.fixed

    def hand_over(self) -> HandOver:
        return self.rule

    def status(self) -> dict[str, Any]:
        return {"pid": self.pid.status(), "fixed": self.fixed.status()}


def _link(law: PidThenFixed, fast: bool, **engine: Any) -> LocalEngineLink:
    return sim_link({"hybrid": law}, fast, **engine)


def _expected_switch(samples: np.ndarray, r: int, rule: HandOver) -> tuple[int, int]:
    """(first sample of the phase, the sample the rule allows first), read from the
    stream: the rule of protocols.HandOver, written out again here."""
    t_ns = np.round(samples[:, 0] * 1e9).astype(np.int64)
    y = samples[:, 1].astype(np.int64)
    state = samples[:, 5].astype(np.int64)
    k0 = int(np.argmax(state == Mode.PID))
    max_ns = round(rule.max_s * 1e9)
    still = 0
    for k in range(k0, len(samples)):
        still = still + 1 if y[k] == y[k - 1] else 0
        if t_ns[k] - t_ns[k0] >= max_ns:
            return k0, k
        near = rule.band_counts > 0 and abs(r - y[k]) <= rule.band_counts
        if near and (rule.stall_samples == 0 or still >= rule.stall_samples):
            return k0, k
    raise AssertionError("the rule never allowed a hand-over in the stream")


def _run_move(rule: HandOver, fast: bool, r: int = 2000) -> tuple[list[dict[str, Any]], Any]:
    law = PidThenFixed(rule)
    assert isinstance(law, HybridLaw)
    link = _link(law, fast)
    link.post({"cmd": "move", "id": "m", "reference": r, "tolerance": 2, "method": "hybrid"})
    link.run()
    evs = link.poll_events(1_000_000)
    samples = link.read_samples(10_000_000)
    link.stop()
    return evs, samples


def test_the_switch_is_the_first_sample_the_rule_allows_then_pulses(fast: bool) -> None:
    rule = HandOver(band_counts=100.0, stall_samples=30, max_s=2.0)
    evs, samples = _run_move(rule, fast)
    (ho,) = [e for e in evs if e["ev"] == "handover"]
    k0, k = _expected_switch(samples, 2000, rule)
    assert ho["t"] == samples[k, 0] and ho["y"] == samples[k, 1] and ho["method"] == "hybrid"
    assert 0 < samples[k, 0] - samples[k0, 0] < rule.max_s, "the band ended it, not the cap"
    assert (samples[k0:k, 5] == Mode.PID).all() and samples[k - 1, 4] != 0.0
    assert samples[k, 4] == 0.0 and samples[k, 5] == Mode.SETTLE, "zero at the switch"
    after = samples[k:, 4]
    assert set(np.unique(after)) <= {-1.0, 0.0, 1.0}, "only pulses after the switch"
    pulses = [e for e in evs if e["ev"] == "pulse"]
    assert pulses and all(e["t_s"] > ho["t"] and not e["open_loop"] for e in pulses)
    assert [e["method"] for e in pulses] == ["hybrid"] * len(pulses)
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["method"] == "hybrid" and done["pulses"] == len(pulses)
    assert done["met"] and abs(done["y"] - 2000) <= 2


def test_the_time_cap_hands_over_at_its_exact_sample(fast: bool) -> None:
    rule = HandOver(band_counts=0.0, stall_samples=0, max_s=0.05)
    evs, samples = _run_move(rule, fast)
    (ho,) = [e for e in evs if e["ev"] == "handover"]
    k0, k = _expected_switch(samples, 2000, rule)
    assert k - k0 == 0.05 * 1e9 // T_NS and ho["t"] == samples[k, 0]
    assert samples[k, 4] == 0.0


def test_stop_in_the_sample_phase_leaves_the_output_at_zero(fast: bool) -> None:
    link = _link(PidThenFixed(HandOver(band_counts=0.0, max_s=2.0)), fast)
    link.post({"cmd": "move", "id": "m", "reference": 3000, "tolerance": 2, "method": "hybrid"})
    link.run(seconds=0.02, until_idle=False)
    assert link.status()["state"] == "pid" and link.status()["effort"] != 0.0
    link.post({"cmd": "stop", "id": "s"})
    link.run(seconds=0.01, until_idle=False)
    evs = link.poll_events(100_000)
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["reason"] == "stopped" and not [e for e in evs if e["ev"] == "handover"]
    st = link.status()
    assert st["effort"] == 0.0 and st["state"] == "idle"
    assert st["kernel"]["ho_active"] == 0
    link.stop()


def test_the_watchdog_in_the_sample_phase_leaves_the_output_at_zero(fast: bool) -> None:
    link = _link(PidThenFixed(HandOver(band_counts=0.0, max_s=2.0)), fast, watchdog_ms=20)
    link.post({"cmd": "move", "id": "m", "reference": 3000, "tolerance": 2, "method": "hybrid"})
    link.run()  # no heartbeat: the watchdog trips inside the 2 s phase
    evs = link.poll_events(100_000)
    (fault,) = [e for e in evs if e["ev"] == "fault"]
    assert fault["reason"] == "watchdog"
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["reason"] == "fault" and not [e for e in evs if e["ev"] == "handover"]
    samples = link.read_samples(10_000_000)
    tripped = int(np.argmax(samples[:, 5] == Mode.FAULT))
    assert (samples[tripped - 1, 5] == Mode.PID) and (samples[tripped:, 4] == 0.0).all()
    assert link.status()["effort"] == 0.0 and link.status()["state"] == "fault"
    link.stop()
