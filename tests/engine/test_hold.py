"""The hold (HoldingLaw): an effort the kernel outputs whenever no pulse is on, clamped
to ``engine.hold_max`` (0 = off), kept after a met reference while the law is the
engine's, and dropped to zero by stop, disable, a change of method, a fault, reset and
the process's exit paths (a real engine process, SIGTERM and SIGKILL, on the simulated
ECP 220's output latch, which outlives the process as a DAC does)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from enginekit import HoldLaw, sim_link

from aicd.control.protocols import HoldingLaw, ImpulseLaw
from aicd.engine.link import LocalEngineLink
from drivers.latch import OutputLatch

HOLD = 0.02
HERE = Path(__file__).resolve().parent


def _held_link(fast: bool, hold: float = HOLD, **engine: Any) -> tuple[LocalEngineLink, HoldLaw]:
    """The hold law is the engine's; one met move (one pulse) leaves its hold on."""
    law = HoldLaw([5000.0], hold)
    link = sim_link({"hold": law}, fast, **{"hold_max": 0.05, **engine})
    link.post({"cmd": "method.set", "id": "ms", "method": "hold"})
    link.post({"cmd": "move", "id": "m", "reference": 100, "tolerance": 99, "method": "hold"})
    link.run()
    return link, law


def test_the_test_law_is_a_holding_impulse_law() -> None:
    law = HoldLaw([], HOLD)
    assert isinstance(law, HoldingLaw) and isinstance(law, ImpulseLaw)


def test_the_hold_stays_after_a_met_reference(fast: bool) -> None:
    link, law = _held_link(fast)
    link.run(seconds=0.5, until_idle=False)
    evs = link.poll_events(100_000)
    (done,) = [e for e in evs if e["ev"] == "done"]
    assert done["met"] and done["pulses"] == 1
    # asked at both decisions: before the pulse, and when the reference was met
    assert len(law.asked) == 2 and law.asked[1].pulses_this_reference == 1
    st = link.status()
    assert st["hold_effort"] == HOLD and st["effort"] == HOLD
    assert st["hold"] == {"effort": HOLD, "asked": HOLD, "hold_max": 0.05, "state": "on"}
    samples = link.read_samples(10_000_000)
    # the pulse is full voltage; every other commanded sample is the hold
    assert set(np.unique(samples[:, 4])) == {HOLD, 1.0}
    assert (samples[-1000:, 4] == HOLD).all(), "the hold is still on 0.1 s after the move"
    link.stop()


def test_hold_max_zero_ignores_the_hold_and_says_so(fast: bool) -> None:
    link, law = _held_link(fast, hold_max=0.0)
    assert law.asked, "the law was asked"
    st = link.status()
    assert st["hold_effort"] == 0.0 and st["effort"] == 0.0
    assert st["hold"]["asked"] == HOLD and "off (engine.hold_max = 0)" in st["hold"]["state"]
    assert set(np.unique(link.read_samples(10_000_000)[:, 4])) == {0.0, 1.0}
    link.stop()


def test_the_hold_is_clamped_to_hold_max(fast: bool) -> None:
    link, _law = _held_link(fast, hold=-0.5, hold_max=0.01)
    st = link.status()
    assert st["hold_effort"] == -0.01 and st["effort"] == -0.01
    assert st["hold"]["asked"] == -0.5 and st["hold"]["state"].startswith("clamped")
    link.stop()


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_hold_is_refused_and_drops_the_hold(fast: bool, bad: float) -> None:
    link, law = _held_link(fast)
    assert link.status()["hold_effort"] == HOLD
    law.hold = bad
    law.pulses = [5000.0]
    link.post({"cmd": "move", "id": "m2", "reference": 300, "tolerance": 99, "method": "hold"})
    link.run()
    link.run(seconds=0.01, until_idle=False)
    errs = [e for e in link.poll_events(100_000) if e["ev"] == "error"]
    assert errs and all("hold_effort returned" in e["message"] for e in errs)
    assert errs[0]["cmd_id"] == "m2" and "expected a finite effort" in errs[0]["message"]
    st = link.status()
    assert st["hold_effort"] == 0.0 and st["effort"] == 0.0
    link.stop()


def _disable(link: LocalEngineLink) -> None:
    link.post({"cmd": "disable", "id": "x"})


def _stop(link: LocalEngineLink) -> None:
    link.post({"cmd": "stop", "id": "x"})


def _method(link: LocalEngineLink) -> None:
    link.post({"cmd": "method.set", "id": "x", "method": "pid"})


def _reset(link: LocalEngineLink) -> None:
    link.post({"cmd": "reset", "id": "x"})


def _other_law(link: LocalEngineLink) -> None:
    link.post({"cmd": "pulses", "id": "x", "pulses_us": [0.0]})


@pytest.mark.parametrize("action", [_stop, _disable, _method, _reset, _other_law])
def test_a_command_drops_the_hold_to_zero(fast: bool, action: Any) -> None:
    link, _law = _held_link(fast)
    assert link.status()["effort"] == HOLD
    action(link)
    link.run(seconds=0.01, until_idle=False)
    st = link.status()
    assert st["hold_effort"] == 0.0 and st["effort"] == 0.0, action.__name__
    assert st["kernel_f"]["out"] == 0.0 and st["kernel_f"]["edge_out"] == 0.0
    assert (link.read_samples(10_000_000)[-50:, 4] == 0.0).all()
    link.stop()


def test_a_fault_drops_the_hold_to_zero(fast: bool) -> None:
    link, _law = _held_link(fast, watchdog_ms=2000)  # the move ends well inside it
    assert link.status()["effort"] == HOLD
    link.run(seconds=3.0, until_idle=False)  # no heartbeat: the watchdog trips
    evs = link.poll_events(100_000)
    assert [e["reason"] for e in evs if e["ev"] == "fault"] == ["watchdog"]
    st = link.status()
    assert st["state"] == "fault" and st["hold_effort"] == 0.0 and st["effort"] == 0.0
    samples = link.read_samples(10_000_000)
    tripped = int(np.argmax(samples[:, 5] == 6))  # Mode.FAULT
    assert samples[tripped - 1, 4] == HOLD and (samples[tripped:, 4] == 0.0).all()
    link.stop()


def _strong_hold_in_idle(fast: bool, **engine: Any) -> tuple[LocalEngineLink, int]:
    """A met reference that needs no pulse asks the law for a hold that drives the load:
    the engine is idle with that effort on."""
    link, law = _held_link(fast, hold_max=0.5, **engine)
    y = int(link.status()["position_counts"])
    law.hold = 0.5
    link.post({"cmd": "move", "id": "m2", "reference": y, "tolerance": 10, "method": "hold"})
    link.run()
    assert link.status()["hold_effort"] == 0.5
    return link, y


def test_a_hold_that_drives_the_load_away_trips_the_runaway_check(fast: bool) -> None:
    # idle with a hold on drives the axis: the runaway check watches from idle's start
    # (it used to arm only after settle_samples still samples, following the load)
    link, y = _strong_hold_in_idle(fast)
    link.run(seconds=2.0, until_idle=False)
    faults = [e for e in link.poll_events(100_000) if e["ev"] == "fault"]
    assert [f["reason"] for f in faults] == ["runaway"], faults
    st = link.status()
    assert st["effort"] == 0.0 and st["hold_effort"] == 0.0
    assert abs(faults[0]["y"] - y) <= 60, (faults[0], y)  # runaway_counts 50, one sample
    link.stop()


def test_a_hold_that_drives_the_load_past_a_soft_limit_trips_there(fast: bool) -> None:
    link, _y = _strong_hold_in_idle(
        fast, runaway_counts=0, soft_limit_min_counts=-3000, soft_limit_max_counts=3000
    )
    link.run(seconds=3.0, until_idle=False)
    faults = [e for e in link.poll_events(100_000) if e["ev"] == "fault"]
    assert [f["reason"] for f in faults] == ["soft_limit"], faults
    assert 3000 < abs(faults[0]["y"]) <= 3100 and link.status()["effort"] == 0.0
    link.stop()


def test_a_law_that_fails_its_decision_leaves_no_hold(fast: bool) -> None:
    link, law = _held_link(fast)
    assert link.status()["hold_effort"] == HOLD
    law.pulses = [math.nan]
    link.post({"cmd": "move", "id": "m2", "reference": 300, "tolerance": 0, "method": "hold"})
    link.run()
    link.run(seconds=0.01, until_idle=False)
    evs = link.poll_events(100_000)
    (err,) = [e for e in evs if e["ev"] == "error" and e["cmd_id"] == "m2"]
    assert "non-finite pulse" in err["message"]
    (done,) = [e for e in evs if e["ev"] == "done" and e["cmd_id"] == "m2"]
    assert done["met"] is False and "non-finite" in done["reason"]
    st = link.status()
    assert st["hold_effort"] == 0.0 and st["effort"] == 0.0
    link.stop()


def test_closing_the_engine_zeroes_the_hold(fast: bool) -> None:
    link, _law = _held_link(fast)
    link.stop()
    st = link.status()
    assert st["hold_effort"] == 0.0 and st["effort"] == 0.0 and st["state"] == "stopped"


# ---- a real engine process, killed with its hold on ------------------------------------

SCRIPT = """
import sys
sys.path.insert(0, {here!r})
from enginekit import HoldLaw
from aicd.config import AicdConfig
from aicd.engine.channels import Channels, sizes_from_config
from aicd.engine.clock import MonotonicClock
from aicd.engine.engine import Engine, ListChannel
from drivers.sim.driver import SimDriver

params = {{"preset": "ecp220", "seed": 1, "clock": "realtime", "output_latch": {key!r}}}
cfg = AicdConfig.model_validate({{"driver": {{"name": "sim", "params": params}},
    "engine": {{"hold_max": 0.05}}}})
clock = MonotonicClock()
cmds, evs = ListChannel(), ListChannel()
eng = Engine(cfg, SimDriver(params, clock), clock,
             Channels.local(sizes_from_config(cfg.engine)), commands=cmds, events=evs,
             laws={{"hold": HoldLaw([], {hold!r})}}, watchdog=False)
eng.start()
cmds.q.append({{"cmd": "method.set", "id": "ms", "method": "hold"}})
cmds.q.append({{"cmd": "move", "id": "m", "reference": 0, "tolerance": 0, "method": "hold"}})
sys.exit(eng.run_realtime())
"""


@pytest.fixture
def latch() -> Iterator[OutputLatch]:
    la = OutputLatch(f"test-{uuid.uuid4().hex[:12]}")
    yield la
    la.unlink()


def _engine_with_hold_on(latch: OutputLatch) -> subprocess.Popen[str]:
    script = SCRIPT.format(here=str(HERE), key=latch.key, hold=HOLD)
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while latch.get() != HOLD and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # waiting for the positive signal: the hold is in the latch
    if latch.get() != HOLD:
        proc.kill()
        out, err = proc.communicate(timeout=30)
        raise AssertionError(f"the hold never reached the latch: {out}{err}")
    return proc


def test_an_engine_process_terminated_with_a_hold_on_zeroes_it(latch: OutputLatch) -> None:
    proc = _engine_with_hold_on(latch)
    os.kill(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, out + err
    assert latch.get() == 0.0, "the hold was left on"


def test_an_engine_process_killed_with_a_hold_on_is_zeroed_by_the_safe_stop(
    latch: OutputLatch,
) -> None:
    """SIGKILL leaves the hold in the latch, as it would in a DAC; the safe stop that
    follows an engine's death (``aicd safe-stop``, the supervisor's) zeroes it."""
    from aicd.safestop import safe_stop_driver

    proc = _engine_with_hold_on(latch)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert latch.get() == HOLD, "a killed process cannot zero its own output"
    report = safe_stop_driver("sim", {"preset": "ecp220", "output_latch": latch.key})
    assert latch.get() == 0.0, report.message
