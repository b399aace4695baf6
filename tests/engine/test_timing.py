"""Sub-sample pulse timing and the sample schedule, in virtual time, both engine paths."""

from __future__ import annotations

import numpy as np
import pytest
from enginekit import toy_link

from aicd.control.protocols import LawContext
from aicd.engine import kernels as K

PERIOD_NS = 100_000


def _pulse(link, p_us: float) -> dict:
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [p_us]})
    link.run()
    evs = link.poll_events(10_000)
    pulses = [e for e in evs if e["ev"] == "pulse"]
    assert len(pulses) == 1, evs
    return pulses[0]


@pytest.mark.parametrize("p_us", [111.0, 50.0, 200.0, 100.0, 1.0, 0.5, 12345.678, -111.0])
def test_pulse_edges_exact(fast: bool, p_us: float) -> None:
    link, drv = toy_link(fast=fast)
    link.run(seconds=0.001, until_idle=False)  # a few samples first
    rec = _pulse(link, p_us)
    log = [(t, u) for t, u in drv.plant_log()]
    # the plant saw exactly one on-edge and one off-edge
    assert [u for _t, u in log] == [1.0 if p_us > 0 else -1.0, 0.0]
    t_on, t_off = log[0][0], log[1][0]
    assert t_on % PERIOD_NS == 0, "a pulse starts at a sample"
    assert t_off - t_on == round(abs(p_us) * 1000), "the pulse lasts |p| to the ns"
    assert rec["edge_error_us"] == 0.0
    assert rec["late"] is False
    assert link.driver.effort == 0.0


def test_111_us_ends_11_us_after_the_next_sample(fast: bool) -> None:
    link, drv = toy_link(fast=fast)
    _pulse(link, 111.0)
    t_on, t_off = drv.plant_log()[0][0], drv.plant_log()[1][0]
    assert t_off == t_on + PERIOD_NS + 11_000


def test_sampling_never_skews(fast: bool) -> None:
    link, _drv = toy_link(fast=fast)
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [111.0, 50.0, 200.0, 37.5, 1234.5]})
    link.run()
    s = link.read_samples(1_000_000)
    assert len(s) > 1000
    t_ns = np.round(s[:, 0] * 1e9).astype(np.int64)
    assert np.all(t_ns % PERIOD_NS == 0), "every sample sits on the grid"
    assert np.all(np.diff(t_ns) == PERIOD_NS), "no sample is skipped or doubled"
    st = link.status()
    assert st["missed"] == 0 and st["late_samples"] == 0


def test_effort_column_shows_the_pulse(fast: bool) -> None:
    link, _drv = toy_link(fast=fast)
    link.run(seconds=0.0005, until_idle=False)
    link.read_samples()
    _pulse(link, 250.0)
    s = link.read_samples(1_000_000)
    on = s[s[:, 4] != 0.0]
    # sampled during the pulse: the samples at t_on, t_on+100 µs and t_on+200 µs
    assert len(on) == 3
    assert set(on[:, 5]) == {float(K.M_PULSE)}


def test_schedule_skips_and_counts_missed_deadlines() -> None:
    si, _sf = K.new_state(PERIOD_NS)
    K.schedule_next(si, 0, 50_000)
    assert si[K.I_T_NEXT] == PERIOD_NS and si[K.I_MISSED] == 0
    K.schedule_next(si, 0, 150_000)  # late for the next one: run it now, late
    assert si[K.I_T_NEXT] == PERIOD_NS and si[K.I_MISSED] == 0
    K.schedule_next(si, 0, 5_030_000)  # a 5 ms stall: skip to the last passed deadline
    assert si[K.I_T_NEXT] == 5_000_000 and si[K.I_MISSED] == 49


def test_lateness_statistics() -> None:
    si, sf = K.new_state(PERIOD_NS)
    ring = np.zeros((16, K.SAMPLE_WIDTH))
    d = np.zeros(16)
    si[K.I_MODE] = K.M_IDLE
    si[K.I_HOLD_DEADLINE] = K.NEVER
    for late in (0, 1_000, 250_000):
        t_s = int(si[K.I_T_NEXT])
        K.tick(si, sf, ring, d, d, t_s + late, 0, 0, 0.0)
        K.schedule_next(si, t_s, t_s + late)
    assert si[K.I_SAMPLES] == 3
    assert si[K.I_LATE_SAMPLES] == 1  # only the one more than a period late
    assert si[K.I_MAX_LATE] == 250_000
    assert K.percentile_from_hist(K.lateness_hist(si), 0.5) == pytest.approx(1.1)


def test_state_layout_is_consistent() -> None:
    assert len(K.SI_NAMES) == K.SI_SCALARS <= K.I_LAT_HIST
    for i, name in enumerate(K.SI_NAMES):
        assert getattr(K, "I_" + name) == i
    assert K.I_EDGE_HIST + K.EDGE_BINS == K.SI_SIZE


def test_slow_decision_is_an_overrun_and_the_pulse_still_starts_on_time() -> None:
    """A law that takes 250 µs to decide (virtual clock moved inside next_pulse): the
    deadlines it eats are counted (overruns, missed, never caught up), and the pulse
    still lasts exactly |p| from the moment it could be written."""
    from enginekit import FixedLaw

    link, drv = toy_link(fast=False)

    class SlowLaw(FixedLaw):
        def next_pulse(self, ctx: LawContext) -> float:
            clock = link.engine.clock
            clock.wait_until(clock.now_ns() + 250_000)
            return super().next_pulse(ctx)

    law = SlowLaw([500.0])
    link.engine.set_law("aic", law)
    link.post({"cmd": "move", "id": "m", "reference": 10_000, "tolerance": 0})
    link.run(seconds=0.01, until_idle=False)
    st = link.status()
    assert st["overruns"] >= 1 and st["missed"] >= 1
    assert st["overrun_late_samples"] <= st["late_samples"]
    (t_on, u_on), (t_off, u_off) = drv.plant_log()[:2]
    assert (u_on, u_off) == (1.0, 0.0)
    assert t_on == 250_000, "written as soon as the decision returned"
    assert t_off - t_on == 500_000
    s = link.read_samples(10_000)
    t_ns = np.round(s[:, 0] * 1e9).astype(np.int64)
    assert np.all(np.diff(t_ns) >= 0) and t_ns[-1] % PERIOD_NS == 0, "back on the grid"
