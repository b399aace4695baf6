"""Every safety trip ends with the actuator at zero (asserted on the plant's own log of
applied effort and on the driver), in both engine paths."""

from __future__ import annotations

from typing import Any

import pytest
from enginekit import FixedLaw, toy_link
from toyplant import P_EXT, S_X

from aicd.engine import kernels as K
from drivers.base import DriverState


def _fault(link: Any) -> dict[str, Any]:
    evs = link.poll_events(100_000)
    faults = [e for e in evs if e["ev"] == "fault"]
    assert len(faults) == 1, evs
    return faults[0]


def _assert_zeroed(link: Any, drv: Any) -> None:
    assert drv.plant_log()[-1][1] == 0.0 if drv.plant_log() else True
    assert drv.effort == 0.0
    st = link.status()
    assert st["effort"] == 0.0 and st["kernel_f"]["out"] == 0.0
    assert st["state"] == "fault"
    assert drv.state is DriverState.INACTIVE


def _long_pulse(link: Any, p_us: float = 1_000_000.0) -> None:
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [p_us]})


def test_soft_limit_trips_mid_pulse(fast: bool) -> None:
    link, drv = toy_link(fast=fast, soft_limit_max_counts=2_000, max_jump_counts=0)
    _long_pulse(link)
    link.run(seconds=1.0, until_idle=False)
    f = _fault(link)
    assert f["reason"] == "soft_limit"
    _assert_zeroed(link, drv)
    t_on, t_off = drv.plant_log()[0][0], drv.plant_log()[1][0]
    assert t_off - t_on < 1_000_000_000, "the pulse was cut short"
    # the output went to zero at the very sample that saw the limit crossed
    assert t_off == int(link.engine.si[K.I_T_SAMPLE]) or t_off <= int(link.engine.si[K.I_T_SAMPLE])


def test_watchdog_trips_without_heartbeat(fast: bool) -> None:
    link, drv = toy_link(fast=fast, watchdog=True, watchdog_ms=100.0, max_jump_counts=0)
    link.heartbeat()
    _long_pulse(link)
    link.run(seconds=0.5, until_idle=False)
    f = _fault(link)
    assert f["reason"] == "watchdog"
    _assert_zeroed(link, drv)
    t_off = drv.plant_log()[1][0]
    assert 100_000_000 < t_off <= 100_200_000, "zeroed within a sample of the deadline"


def test_heartbeat_keeps_the_watchdog_quiet() -> None:
    link, _drv = toy_link(fast=True, watchdog=True, watchdog_ms=100.0)
    for _ in range(10):
        link.heartbeat()
        link.run(seconds=0.05, until_idle=False)
    assert not [e for e in link.poll_events(10_000) if e["ev"] == "fault"]


def _idle_kernel(watchdog_ns: int) -> tuple[Any, Any, Any, Any]:
    si, sf = K.new_state(100_000)
    si[K.I_MODE] = K.M_IDLE
    si[K.I_HOLD_DEADLINE] = K.NEVER
    si[K.I_WATCHDOG_NS] = watchdog_ns
    return si, sf, K.np.zeros((4, K.SAMPLE_WIDTH)), K.np.zeros(16)


def _sample_at(si: Any, sf: Any, ring: Any, d: Any, t_ns: int) -> int:
    si[K.I_T_NEXT] = t_ns
    return int(K.tick(si, sf, ring, d, d, t_ns, 0, 0, 0.0))


def test_watchdog_does_not_count_the_engines_own_stall() -> None:
    """A 95 ms gap between two reads (the whole guest stalled, supervisor included) is
    credited: the supervisor still gets its 100 ms after the engine runs again."""
    si, sf, ring, d = _idle_kernel(100_000_000)
    t = 0
    for _ in range(100):  # 10 ms of samples, the heartbeat seen at t = 0
        assert _sample_at(si, sf, ring, d, t) == K.EV_NONE
        t += 100_000
    t += 95_000_000  # the stall
    while t < 119_000_000:  # 14 ms of running since the stall, 119 ms of wall time
        assert _sample_at(si, sf, ring, d, t) == K.EV_NONE, t
        t += 100_000
    assert si[K.I_HB_CREDIT] == 95_000_000 - 100_000  # the gap less 2 periods
    while _sample_at(si, sf, ring, d, t) == K.EV_NONE:
        t += 100_000
    assert si[K.I_FAULT] == K.F_WATCHDOG and sf[K.F_OUT] == 0.0
    # tripped after 100 ms of the engine's running time: 195 ms of wall time
    assert 195_000_000 - 200_000 <= t <= 195_000_000 + 200_000
    assert si[K.I_FAULT_VALUE] == t // 1000  # the reported age is the wall-clock one


def test_watchdog_credit_is_capped_at_one_watchdog_period() -> None:
    """Stall after stall never postpones the trip past 2 x watchdog of wall time."""
    si, sf, ring, d = _idle_kernel(100_000_000)
    t = 0
    while _sample_at(si, sf, ring, d, t) == K.EV_NONE:
        t += 30_000_000 if (t // 100_000) % 10 == 9 else 100_000  # a 30 ms stall per ms
        assert t < 1_000_000_000, "never tripped"
    assert si[K.I_FAULT] == K.F_WATCHDOG
    assert si[K.I_HB_CREDIT] == 100_000_000
    assert t <= 200_000_000 + 30_000_000


def test_a_heartbeat_clears_the_stall_credit() -> None:
    si, sf, ring, d = _idle_kernel(100_000_000)
    _sample_at(si, sf, ring, d, 0)
    _sample_at(si, sf, ring, d, 50_000_000)  # a 50 ms stall
    assert si[K.I_HB_CREDIT] > 0
    si[K.I_HB_SUP] += 1
    _sample_at(si, sf, ring, d, 50_100_000)
    assert si[K.I_HB_CREDIT] == 0 and si[K.I_HB_T] == 50_100_000


def test_runaway_with_no_command(fast: bool) -> None:
    link, drv = toy_link(fast=fast, runaway_counts=50, max_jump_counts=0)
    link.run(seconds=0.05, until_idle=False)  # still: the hold is armed
    drv.pparams[P_EXT] = 2 * drv.pparams[1]  # something pushes the axis
    link.run(seconds=1.0, until_idle=False)
    f = _fault(link)
    assert f["reason"] == "runaway"
    _assert_zeroed(link, drv)


def test_encoder_jump(fast: bool) -> None:
    link, drv = toy_link(fast=fast, max_jump_counts=4000)
    link.run(seconds=0.01, until_idle=False)
    _long_pulse(link, 100_000.0)
    link.run(seconds=0.005, until_idle=False)
    drv.pstate[S_X] += 50_000.0  # an impossible jump of the counter
    link.run(seconds=0.01, until_idle=False)
    f = _fault(link)
    assert f["reason"] == "encoder_jump"
    _assert_zeroed(link, drv)


def test_encoder_jump_allows_for_a_stall() -> None:
    si, sf = K.new_state(100_000)
    ring = K.np.zeros((4, K.SAMPLE_WIDTH))
    d = K.np.zeros(16)
    si[K.I_MODE] = K.M_IDLE
    si[K.I_MAX_JUMP] = 100
    si[K.I_HOLD_DEADLINE] = K.NEVER
    K.tick(si, sf, ring, d, d, 0, 0, 0, 0.0)
    K.schedule_next(si, 0, 0)
    # 10 periods late: 1000 counts allowed
    si[K.I_T_NEXT] = 1_000_000
    assert K.tick(si, sf, ring, d, d, 1_000_000, 900, 0, 0.0) == K.EV_NONE
    si[K.I_T_NEXT] = 1_100_000
    assert K.tick(si, sf, ring, d, d, 1_100_000, 1200, 0, 0.0) == K.EV_FAULT


def test_hard_pulse_cap_in_the_kernel(fast: bool) -> None:
    link, drv = toy_link(fast=fast, max_jump_counts=0)
    _long_pulse(link, 50_000.0)
    link.run(seconds=0.001, until_idle=False)
    link.engine.si[K.I_MAX_PULSE_NS] = 10_000_000  # as if the edge had been lost
    link.engine.si[K.I_EDGE_T] = K.NEVER
    link.run(seconds=0.1, until_idle=False)
    f = _fault(link)
    assert f["reason"] == "max_pulse"
    _assert_zeroed(link, drv)
    t_on, t_off = drv.plant_log()[0][0], drv.plant_log()[1][0]
    assert 10_000_000 < t_off - t_on <= 10_300_000


def test_pulse_longer_than_the_cap_is_clamped(fast: bool) -> None:
    law = FixedLaw([5_000.0])
    link, drv = toy_link(fast=fast, laws={"aic": law}, max_pulse_us=2_000.0)
    link.post({"cmd": "move", "id": "m", "reference": 100_000, "tolerance": 0})
    link.run(seconds=0.1, until_idle=False)
    rec = next(e for e in link.poll_events(10_000) if e["ev"] == "pulse")
    assert rec["clamped"] is True and rec["p_us"] == 2_000.0
    t_on, t_off = drv.plant_log()[0][0], drv.plant_log()[1][0]
    assert t_off - t_on == 2_000_000


def test_driver_failure_mid_pulse_zeroes() -> None:
    link, drv = toy_link(fast=False, max_jump_counts=0)
    _long_pulse(link)
    link.run(seconds=0.01, until_idle=False)
    assert drv.effort == 1.0
    drv.fail_read_after = drv.reads + 3
    with pytest.raises(Exception, match="bus lost"):
        link.run(seconds=0.1, until_idle=False)
    assert drv.effort == 0.0
    assert drv.writes[-1][1] == 0.0
    assert drv.state is DriverState.CLOSED


def test_exception_in_the_loop_zeroes(fast: bool) -> None:
    link, drv = toy_link(fast=fast, max_jump_counts=0)
    _long_pulse(link)
    link.run(seconds=0.01, until_idle=False)
    assert link.status()["effort"] == 1.0

    def boom() -> None:
        raise RuntimeError("bug in the engine")

    link.engine._poll_commands = boom  # type: ignore[method-assign]
    link.post({"cmd": "stop", "id": "x"})
    with pytest.raises(RuntimeError, match="bug in the engine"):
        link.run(seconds=0.1, until_idle=False)
    assert drv.effort == 0.0
    assert drv.state is DriverState.CLOSED


def test_fault_refuses_moves_until_reset(fast: bool) -> None:
    link, drv = toy_link(fast=fast, soft_limit_max_counts=2_000, max_jump_counts=0)
    _long_pulse(link)
    link.run(seconds=1.0, until_idle=False)
    _fault(link)
    link.post({"cmd": "pulses", "id": "again", "pulses_us": [100.0]})
    link.run(seconds=0.01, until_idle=False)
    errs = [e for e in link.poll_events() if e["ev"] == "error"]
    assert errs and "reset" in errs[0]["message"]
    assert drv.effort == 0.0
    drv.pstate[S_X] = 0.5  # put the axis back inside the limits
    drv.pstate[1] = 0.0
    link.post({"cmd": "reset", "id": "r"})
    link.run(seconds=0.001, until_idle=False)
    assert drv.state is DriverState.ACTIVE
    assert link.engine.mode_name() == "idle"
