"""Exit paths of a real engine process: SIGTERM and an exception mid-pulse leave the
actuator at zero (the driver's own log of commanded effort says so), and the real-time
set-up degrades cleanly when refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

from aicd.config import load_config_text
from aicd.engine import kernels as K
from aicd.engine.link import ProcessEngineLink

HERE = Path(__file__).resolve().parent

SCRIPT = """
import os, signal, sys
sys.path.insert(0, {here!r})
from toyplant import ToyDriver
from aicd.config import AicdConfig
from aicd.engine.channels import Channels, sizes_from_config
from aicd.engine.clock import MonotonicClock
from aicd.engine.engine import Engine, ListChannel

LOG = {log!r}

class LoggingToy(ToyDriver):
    def _write(self, effort):
        super()._write(effort)
        os.write(self.fd, b"%r\\n" % effort)
        if effort != 0.0:
            print("PULSE_ON", flush=True)
    def _zero_output(self):
        super()._zero_output()
        os.write(self.fd, b"0.0\\n")

def boom(signum, frame):
    raise RuntimeError("boom from the middle of the loop")
signal.signal(signal.SIGUSR1, boom)

cfg = AicdConfig.model_validate({{"driver": {{"name": "toy"}},
    "engine": {{"max_jump_counts": 0, "runaway_counts": 0, "max_pulse_us": 5e6}}}})
clock = MonotonicClock()
drv = LoggingToy({{"friction": 1.9e6}}, clock)
drv.fd = os.open(LOG, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
cmds, evs = ListChannel(), ListChannel()
eng = Engine(cfg, drv, clock, Channels.local(sizes_from_config(cfg.engine)),
             commands=cmds, events=evs, watchdog=False)
eng.start()
cmds.q.append({{"cmd": "pulses", "id": "p", "pulses_us": [4e6]}})
rc = eng.run_realtime()
print("EXIT", rc, eng.exit_reason, flush=True)
sys.exit(rc)
"""


def _run(tmp_path: Path, sig: int) -> tuple[int, str, list[str]]:
    log = tmp_path / "effort.log"
    script = SCRIPT.format(here=str(HERE), log=str(log))
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.strip() == "PULSE_ON", (line, proc.stderr.read() if proc.stderr else "")
    os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out + err, log.read_text().split()


def test_sigterm_mid_pulse_zeroes(tmp_path: Path) -> None:
    rc, out, efforts = _run(tmp_path, signal.SIGTERM)
    assert rc == 0, out
    assert "EXIT 0 signal SIGTERM" in out
    assert "1.0" in efforts, "the pulse was on"
    assert efforts[-1] == "0.0", "the last commanded effort is zero"
    assert efforts.index("1.0") < len(efforts) - 1


def test_exception_mid_pulse_zeroes(tmp_path: Path) -> None:
    rc, out, efforts = _run(tmp_path, signal.SIGUSR1)
    assert rc != 0
    assert "boom from the middle of the loop" in out
    assert "1.0" in efforts
    assert efforts[-1] == "0.0"


def _sim_loaded(realtime: bool = False) -> object:
    text = json.dumps(
        {
            "driver": {
                "name": "sim",
                "params": {"preset": "ecp220", "seed": 1, "clock": "realtime"},
            },
            "engine": {"watchdog_ms": 2000, "max_jump_counts": 0},
        }
    )
    return load_config_text(text)


def test_events_of_the_final_flush_are_readable_after_stop() -> None:
    link = ProcessEngineLink(_sim_loaded(), realtime=False)  # type: ignore[arg-type]
    link.start(timeout_s=60)
    link.post({"cmd": "pulses", "id": "p", "pulses_us": [1_500_000.0]})
    link.stop()
    link.stop()  # idempotent
    evs = link.poll_events(100_000)
    stopped = [e for e in evs if e["ev"] == "state" and e["state"] == "stopped"]
    assert stopped, evs
    assert link.poll_events() == []  # drained once, then empty, never an error


@pytest.mark.slow
def test_engine_process_sigterm_zeroes_and_reports() -> None:
    link = ProcessEngineLink(_sim_loaded(), realtime=False)  # type: ignore[arg-type]
    link.start(timeout_s=60)
    try:
        link.post({"cmd": "pulses", "id": "p", "pulses_us": [1_500_000.0]})
        deadline = time.monotonic() + 30
        while link.channels.sf[K.F_OUT_W] != 1.0 and time.monotonic() < deadline:
            link.heartbeat()
            time.sleep(0.001)
        assert link.channels.sf[K.F_OUT_W] == 1.0
        pid = link.pid
        assert pid is not None
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + 30
        while link.exit_status() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # waiting for the positive signal: the process has ended
        assert link.exit_status() == 0 and link.exitcode == 0
        assert link.channels.sf[K.F_OUT_W] == 0.0
        assert int(link.channels.si[K.I_MODE]) == K.M_STOPPED
        evs = link.poll_events(100_000)
        stopped = [e for e in evs if e["ev"] == "state" and e["state"] == "stopped"]
        assert stopped and stopped[-1]["reason"] == "signal SIGTERM"
        st = link.status()
        assert st["rt_degraded"] is True and st["sched"] == "SCHED_OTHER"
    finally:
        link.stop()


def test_realtime_setup_degrades_cleanly_when_refused() -> None:
    """Without CAP_SYS_NICE / CAP_IPC_LOCK and with zero rlimits, SCHED_FIFO and mlockall
    are refused: the set-up warns, carries on and the status says so."""
    import shutil

    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("needs setpriv (util-linux) to drop capabilities")
    code = textwrap.dedent(
        """
        import json, os, resource
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))
        from aicd.engine.config import RealtimeConfig
        from aicd.engine.rt import setup_realtime
        from aicd.engine.engine import status_from
        from aicd.engine import kernels as K
        rep = setup_realtime(RealtimeConfig(cpu=0))
        si, sf = K.new_state(100_000)
        st = status_from(si, sf, {"rt": rep}, 0)
        print(json.dumps({"rep": rep, "status": {k: st[k] for k in ("sched", "rt_degraded")}}))
        """
    )
    drop = ["--bounding-set", "-sys_nice,-ipc_lock,-sys_resource", "--inh-caps", "-all", "--"]
    out = subprocess.run(
        [setpriv, *drop, sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    rep = doc["rep"]
    assert rep["sched"] == "SCHED_OTHER" and rep["degraded"] is True
    assert rep["mlockall"] is False
    text = " ".join(rep["warnings"])
    assert "SCHED_FIFO" in text and "mlockall" in text
    assert doc["status"] == {"sched": "SCHED_OTHER", "rt_degraded": True}


def test_realtime_setup_not_requested_is_reported() -> None:
    from aicd.engine.config import RealtimeConfig
    from aicd.engine.rt import setup_realtime

    rep = setup_realtime(RealtimeConfig(), realtime=False)
    assert rep["degraded"] is True and rep["sched"] == "SCHED_OTHER" and rep["warnings"]


@pytest.mark.slow
def test_engine_process_end_to_end_move_with_an_imported_map() -> None:
    """Train in virtual time, import the map into a real-time engine process, move."""
    from aicd.engine.link import LocalEngineLink

    loaded: Any = _sim_loaded()
    local = LocalEngineLink(loaded, samples=False)
    local.start()
    local.post({"cmd": "map.train", "id": "t"})
    local.run()
    trained = local.current_map()
    local.stop()
    assert trained is not None

    link = ProcessEngineLink(loaded, realtime=False)
    link.start(timeout_s=60)
    try:
        link.post({"cmd": "map.set", "id": "ms", "map": trained})
        link.post({"cmd": "move", "id": "m", "reference": 400, "tolerance": 3})
        link.post({"cmd": "bogus", "id": "b"})
        events: list[dict[str, Any]] = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            link.heartbeat()
            events += link.poll_events()
            if any(e["ev"] == "done" for e in events):
                break
            time.sleep(0.005)
        kinds = [e["ev"] for e in events]
        assert "ack" in kinds and "pulse" in kinds, events
        assert [e["cmd_id"] for e in events if e["ev"] == "error"] == ["b"]
        done = next(e for e in events if e["ev"] == "done")
        assert done["met"] is True, done
        samples = link.read_samples(1_000_000)
        assert samples.shape[1] == 6 and len(samples) > 100
        assert (samples[1:, 0] > samples[:-1, 0]).all(), "real-time stamps only grow"
        st = link.status()
        assert st["state"] == "idle" and st["samples"] > 0 and st["engine_alive"]
        assert abs(st["position_counts"] - 400) <= 3
        m = link.current_map()
        assert m is not None and m["d_counts"] == trained["d_counts"]
    finally:
        link.stop()
    assert link.exitcode == 0


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return any(line.startswith("State:") and "Z" in line for line in f)
    except FileNotFoundError:
        return True


@pytest.mark.slow
def test_supervisor_death_zeroes_the_engine() -> None:
    """kill -9 of the supervisor: the engine notices it was re-parented, zeroes, ends."""
    from aicd.engine.channels import SharedChannels, sizes_from_config

    sup = textwrap.dedent(
        """
        import json, os, sys, time
        from aicd.config import load_config_text
        from aicd.engine import kernels as K
        from aicd.engine.link import ProcessEngineLink
        loaded = load_config_text(sys.stdin.read())
        link = ProcessEngineLink(loaded, realtime=False)
        link.start(timeout_s=60)
        link.post({"cmd": "pulses", "id": "p", "pulses_us": [1_500_000.0]})
        while link.channels.sf[K.F_OUT_W] != 1.0:
            link.heartbeat(); time.sleep(0.001)
        print(link._sc.name, link.pid, flush=True)
        time.sleep(60)
        """
    )
    loaded: Any = _sim_loaded()
    proc = subprocess.Popen(
        [sys.executable, "-c", sup], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps(loaded.raw))
    proc.stdin.close()
    name, pid_s = proc.stdout.readline().split()
    sc = SharedChannels.attach(name, sizes_from_config(loaded.config.engine))
    try:
        ch = sc.channels
        assert ch is not None and ch.sf[K.F_OUT_W] == 1.0
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 30
        while not _gone(int(pid_s)) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _gone(int(pid_s)), "the engine outlived its supervisor"
        assert ch.sf[K.F_OUT_W] == 0.0
        assert int(ch.si[K.I_MODE]) == K.M_STOPPED
    finally:
        sc.owner = True  # the dead supervisor cannot unlink it any more
        sc.close()
