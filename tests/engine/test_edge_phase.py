"""The phase map of late pulse ends: its arithmetic, its calibration on a scripted clock,
its choice of start delay, and the engine placing a pulse with it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from enginekit import toy_link

from aicd.engine.edge_phase import EdgePhaseMap

T = 4_000_000  # ns
W = 50_000


def fresh() -> EdgePhaseMap:
    return EdgePhaseMap(T, W)


@pytest.mark.parametrize(
    ("start", "end"),
    [(10_000, 30_000), (40_000, 160_000), (3_990_000, 4_020_000), (123, 123 + 9_876_543)],
)
def test_fold_puts_all_of_an_interval_somewhere(start: int, end: int) -> None:
    out = fresh().fold(start, end)
    assert out.sum() == pytest.approx(end - start)
    assert (out >= 0).all() and (out <= (end - start) // T * W + W + 1e-9).all()


def test_fold_splits_at_bins_and_wraps() -> None:
    m = fresh()
    out = m.fold(3_990_000, 4_020_000)  # 10 µs before the period's end, 20 µs after
    assert out[79] == pytest.approx(10_000) and out[0] == pytest.approx(20_000)
    assert out[1:79].sum() == 0
    assert m.fold(5, 5).sum() == 0 and m.fold(9, 5).sum() == 0


def test_trace_risk_is_the_share_of_time_an_edge_would_be_late() -> None:
    m = fresh()
    # ten periods of spin; in each, the clock jumps 25 µs at phase 1.000 ms
    gaps = [(k * T + 1_000_000, k * T + 1_025_000) for k in range(10)]
    m.add_trace(0, 10 * T, gaps)
    b = 1_000_000 // W
    # an edge due in [1.000, 1.020) ms of the phase would be >= 5 µs late: 20 of 50 µs
    assert m.risk[b] == pytest.approx(20_000 / 50_000)
    assert m.risk.sum() == pytest.approx(m.risk[b])
    assert m.gaps == 10 and m.stalls == 0 and m.calibrated_ns == 10 * T


def test_long_stalls_are_counted_not_mapped() -> None:
    m = fresh()
    m.add_trace(0, 10 * T, [(1_000_000, 1_000_000 + 3_000_000)])
    assert m.stalls == 1 and m.gaps == 0 and m.risk.max() == 0.0
    m.observe_edge(2_000_000, 900_000)  # a 900 µs late end: a stall too
    assert m.stalls == 2 and m.edges_observed == 0


def test_observe_edge_moves_the_bin_by_alpha() -> None:
    m = fresh()
    m.observe_edge(T + 120_000, 7_000)  # bin 2, late
    assert m.risk[2] == pytest.approx(0.05) and m.cost(120_000) == pytest.approx(0.05)
    m.observe_edge(120_000, 1_000)  # on time
    assert m.risk[2] == pytest.approx(0.05 * 0.95)
    assert m.edges_observed == 2


def test_choose_delay_steps_out_of_a_bad_window_and_not_further() -> None:
    m = fresh()
    risk = np.zeros(m.nbins)
    risk[20:24] = 0.08  # 1.00-1.20 ms: bad
    m.load_risk(risk)
    t0 = 7 * T + 500_000
    # a 600 µs pulse from t0 would end at 1.1 ms; the guard (25 µs) needs the end at
    # >= 1.225 ms, i.e. 2 steps of 100 µs (1.3 ms); 1 step ends at 1.2 ms + guard: bad
    assert m.choose_delay(t0, 600_000, 100_000, 10) == 2
    assert m.choose_delay(t0, 200_000, 100_000, 10) == 0  # ends at 0.7 ms: fine
    assert m.choose_delay(t0, 600_000, 100_000, 0) == 0  # 0 = off
    assert m.choose_delay(t0, 600_000, 100_000, 1) == 0  # nothing better within reach
    st = m.status()
    assert st["pulses_placed"] == 3 and st["pulses_delayed"] == 1
    assert st["delay_steps_total"] == 2 and st["bins_over_1pc"] == 4


def test_calibrate_on_a_scripted_clock_finds_the_jump() -> None:
    """A fake clock: 100 ns per reading, 30 µs lost at every phase 2.0 ms; the fake sleep
    moves it on. The recorded windows see the jump wherever they cover that phase."""

    class Clock:
        t = 0

        def now(self) -> int:
            nxt = self.t + 100
            if self.t % T < 2_000_000 <= nxt % T:
                nxt += 30_000
            self.t = nxt
            return nxt

        def sleep(self, s: float) -> None:
            self.t += int(s * 1e9)

    c = Clock()
    m = fresh()
    m.calibrate(c.now, 400_000_000, c.sleep)
    b = 2_000_000 // W
    assert m.gaps > 0 and m.stalls == 0
    assert m.risk[b] > 0.2
    others = np.delete(m.risk, [b - 1, b])  # the jump starts just before 2.0 ms
    assert others.max() == 0.0
    assert m.calibrated_ns > 0


@pytest.mark.parametrize(
    ("period", "bin_", "guard"), [(4_000_000, 30_000, 0), (4_000_000, 50_000, 60_000)]
)
def test_bad_geometry_is_refused(period: int, bin_: int, guard: int) -> None:
    with pytest.raises(ValueError, match="edge phase map"):
        EdgePhaseMap(period, bin_, guard_ns=guard)


def test_load_risk_checks_its_input() -> None:
    m = fresh()
    with pytest.raises(ValueError, match=r"80 values in 0\.\.1"):
        m.load_risk([0.1] * 79)
    with pytest.raises(ValueError, match=r"80 values in 0\.\.1"):
        m.load_risk([float("nan")] * 80)
    assert m.risk.max() == 0.0  # a refused map changes nothing


def _one_pulse(fast: bool, edge_phase: EdgePhaseMap | None) -> tuple[dict[str, Any], int, int]:
    link, drv = toy_link(fast=fast, max_jump_counts=0)
    link.engine.edge_phase = edge_phase  # (real time only in service; virtual here)
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [450.0]})
    link.run(seconds=0.2, until_idle=False)
    rec = next(e for e in link.poll_events(10_000) if e["ev"] == "pulse")
    (t_on, _), (t_off, _) = drv.plant_log()[0], drv.plant_log()[1]
    return rec, t_on, t_off


def test_engine_delays_a_pulse_so_that_its_end_misses_a_bad_window(fast: bool) -> None:
    rec0, on0, off0 = _one_pulse(fast, None)  # virtual time: the same run, unplaced
    assert rec0["start_delay_us"] == 0.0
    m = fresh()
    risk = np.zeros(m.nbins)
    b = m.bin_of(off0)
    risk[[(b - 1) % m.nbins, b, (b + 1) % m.nbins]] = 0.1  # the unplaced end: bad
    m.load_risk(risk)
    rec, on, off = _one_pulse(fast, m)
    assert rec["start_delay_us"] > 0
    assert on - on0 == round(rec["start_delay_us"] * 1000)  # started that much later
    assert off - on == 450_000  # the pulse itself is exact
    assert m.cost(off) == 0.0  # and it ended where the map says it is safe
    assert m.delayed == 1 and m.edges_observed == 1


def test_pulses_with_edge_phase_off_start_at_once_and_bad_values_are_refused() -> None:
    link, drv = toy_link(max_jump_counts=0)
    m = fresh()
    m.load_risk(np.full(m.nbins, 0.5))  # everywhere equally bad: nothing to gain anyway
    link.engine.edge_phase = m
    link.post({"cmd": "pulses", "id": "bad", "pulses_us": [100.0], "edge_phase": "yes"})
    link.post({"cmd": "pulses", "id": "off", "pulses_us": [100.0], "edge_phase": False})
    link.run(seconds=0.1, until_idle=False)
    evs = link.poll_events(10_000)
    err = next(e for e in evs if e["ev"] == "error")
    assert err["cmd_id"] == "bad" and "edge_phase must be true or false" in err["message"]
    rec = next(e for e in evs if e["ev"] == "pulse")
    assert rec["cmd_id"] == "off" and rec["start_delay_us"] == 0.0
    assert m.choices == 0  # the map was not consulted
    assert len(drv.plant_log()) == 2  # one pulse: the refused command applied nothing
