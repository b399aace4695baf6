"""``reset`` leaves FAULT through the driver's own way out (``driver.reset()``: FAULT →
INACTIVE → configure) and re-seeds the position from a fresh reading.

The test driver fails like a real device can: its deactivate raises when the engine
trips (the driver lands in FAULT), its first re-configure raises too, and a successful
re-configure restarts its counters at zero (as a re-initialised counter card does).
The engine runs its compiled loop on the toy plant, which goes on sampling the plant
while the driver is in FAULT; in the per-sample Python loop a driver in FAULT refuses
the next read and the engine ends (exit 3, tests/engine/test_safety.py)."""

from __future__ import annotations

from typing import Any

from enginekit import toy_link
from toyplant import ToyDriver

from aicd.engine.link import LocalEngineLink
from drivers.base import DriverState


class FlakyToy(ToyDriver):
    """A toy driver whose deactivate fails, whose re-configure fails ``configure_failures``
    times, and whose counters restart at 0 on every re-configure that succeeds."""

    configure_failures = 1

    def __init__(self, params: Any, clock: Any) -> None:
        super().__init__(params, clock)
        self.configured = 0

    def _on_deactivate(self) -> None:
        raise OSError("toy: bus lost on deactivate")

    def _on_configure(self) -> None:
        super()._on_configure()
        self.configured += 1
        if self.configured == 1:
            return  # the first configure, at the engine's start
        if self.configure_failures > 0:
            self.configure_failures -= 1
            raise OSError("toy: card did not answer")
        self._unw = [0, 0]  # a re-initialised card counts from zero


def _run_with_heartbeat(link: LocalEngineLink, seconds: float) -> None:
    for _ in range(round(seconds / 0.01)):
        link.heartbeat()
        link.run(seconds=0.01, until_idle=False)


def _tripped() -> tuple[LocalEngineLink, FlakyToy]:
    link, drv = toy_link(
        fast=True,  # a driver in FAULT cannot be read: the Python loop would end (exit 3)
        watchdog=True,
        driver_cls=FlakyToy,
        driver_params={"x0": 10_000.5},
        watchdog_ms=50,
    )
    assert isinstance(drv, FlakyToy)
    link.run(seconds=0.2, until_idle=False)  # no heartbeat: the watchdog trips
    evs = link.poll_events(100_000)
    assert [e["reason"] for e in evs if e["ev"] == "fault"] == ["watchdog"]
    assert drv.state is DriverState.FAULT, "the failing deactivate left the driver in FAULT"
    assert link.status()["position_counts"] == 10_000
    return link, drv


def test_reset_goes_through_the_drivers_reset_and_reseeds_the_position() -> None:
    link, drv = _tripped()
    drv.configure_failures = 0
    link.post({"cmd": "reset", "id": "r"})
    _run_with_heartbeat(link, 0.3)
    evs = link.poll_events(100_000)
    (ack,) = [e for e in evs if e["ev"] == "ack"]
    assert ack["was_fault"] is True
    assert (ack["position_counts"], ack["was_counts"]) == (0, 10_000)
    assert not [e for e in evs if e["ev"] in ("fault", "error")], "no jump, no error"
    assert drv.state is DriverState.ACTIVE and drv.resets == 1
    st = link.status()
    assert st["state"] == "idle" and st["fault"] is None and st["position_counts"] == 0
    # and it moves again
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [1000.0]})
    _run_with_heartbeat(link, 0.5)
    (done,) = [e for e in link.poll_events(100_000) if e["ev"] == "done"]
    assert done["met"] and done["reason"] == "applied"
    assert link.status()["position_counts"] > 0
    link.stop()


def test_a_driver_that_does_not_come_back_leaves_the_engine_in_fault() -> None:
    link, drv = _tripped()
    before = link.status()["kernel"]
    link.post({"cmd": "reset", "id": "r1"})
    link.run(seconds=0.01, until_idle=False)
    (err,) = [e for e in link.poll_events(100_000) if e["ev"] == "error"]
    assert err["cmd_id"] == "r1"
    assert "card did not answer" in err["message"] and "still in fault" in err["message"]
    st = link.status()
    assert st["state"] == "fault" and st["fault"] == "watchdog" and st["effort"] == 0.0
    assert st["kernel"]["fault"] == before["fault"] and drv.state is DriverState.FAULT
    # the device answers the second time
    link.post({"cmd": "reset", "id": "r2"})
    _run_with_heartbeat(link, 0.05)
    (ack,) = [e for e in link.poll_events(100_000) if e["ev"] == "ack"]
    assert ack["cmd_id"] == "r2" and ack["was_fault"] is True and ack["position_counts"] == 0
    assert link.status()["state"] == "idle" and drv.state is DriverState.ACTIVE
    link.stop()
