"""End to end, real processes: ``aicd run`` (supervisor + the real-time engine process
+ SimDriver in real time) driven by the ``aicctl`` binary over the real socket.

One daemon for the module, as on a lab PC, and no test depends on another's: each one
gets a running daemon (started again if an earlier test ended it) whose map is trained
or loaded. Move, a 20-reference trajectory at tol 0, recording, 32 concurrent status
clients during a trajectory, SIGHUP, ``kill -9`` of the supervisor in the middle of a
pulse (the output must be zero within the engine's watchdog period and the map on disk
valid, then a restart loads that map instead of training), SIGTERM mid-pulse, and
``kill -9`` of the engine. The output is read where the simulated DAC holds it (its
output latch, drivers.latch), never in the engine's internals.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from aicd.client import AicdClient, ConnectionFailed
from aicd.config import DEFAULT_CONFIG, load_config
from aicd.daemon.mapstore import MapFileError, MapStore, belongs_to
from drivers.latch import OutputLatch

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
AICD = [sys.executable, "-m", "aicd.cli.aicd_main"]
AICCTL = [sys.executable, "-m", "aicd.cli.aicctl_main"]
#: A 100 ms engine watchdog trips on this VM by itself: the engine's own sample lateness
#: reaches 95 ms (once 1 s) in host stalls (engine status lateness_us.max), and the engine
#: then counts its own stall as a missing heartbeat. config/sim.yaml now says 500 ms too;
#: the tests pin it here so that a change there does not change what they measure.
WATCHDOG_MS = 500
TRAJECTORY = [2000, 0, 500, -1500, 3000, 2900, 100, -4000, -3990, 0,
              1200, 1210, 6000, 5000, -800, 1, 0, 2500, -2500, 0]  # fmt: skip


class Daemon:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.socket = str(root / "aicd.sock")
        self.state_dir = root / "state"
        self.config = root / "sim-e2e.yaml"
        raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
        raw["engine"]["watchdog_ms"] = WATCHDOG_MS
        # the simulated DAC's output in shared memory: it outlives the engine process
        self.latch_key = f"e2e-{os.getpid()}-{root.name[-8:]}"
        raw["driver"]["params"]["output_latch"] = self.latch_key
        self.config.write_text(yaml.safe_dump(raw))
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = root / "aicd.log"
        # systemd's side of sd_notify: a datagram socket the daemon reports to
        self.notify_path = str(root / "notify")
        self.notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.notify.bind(self.notify_path)
        self.notify.settimeout(0.2)
        self.notes: list[dict[str, str]] = []
        self._listening = True
        # read it continuously, as systemd does (a full datagram queue drops messages)
        self._listener = threading.Thread(target=self._listen, daemon=True)
        self._listener.start()

    def _listen(self) -> None:
        while self._listening:
            try:
                data = self.notify.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            self.notes.append(dict(x.split("=", 1) for x in data.decode().splitlines()))

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def start(self) -> None:
        self.notes = []  # this run's sd_notify messages only (READY once per start)
        self.proc = subprocess.Popen(
            [
                *AICD,
                "run",
                "--config",
                str(self.config),
                "--socket",
                self.socket,
                "--state-dir",
                str(self.state_dir),
            ],
            stdout=open(self.log, "ab"),  # noqa: SIM115
            stderr=subprocess.STDOUT,
            env={**os.environ, "NOTIFY_SOCKET": self.notify_path, "WATCHDOG_USEC": "1000000"},
        )
        deadline = time.monotonic() + 120
        while True:
            assert self.proc.poll() is None, f"aicd exited: {self.log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, "aicd never became ready"
            try:
                with AicdClient(self.socket, timeout_s=5) as c:
                    st = c.call("status")
                if st["state"] == "ready" and st["motion"] is None:
                    # a cold start trains first; it must have worked
                    assert st["map"]["source"] in ("disk", "trained"), (
                        f"no map after start-up: map {st['map']}, fault {st['fault']}, "
                        f"last done {st['last_done']}"
                    )
                    return
            except ConnectionFailed:
                pass
            time.sleep(0.2)

    def notifications(
        self, until: Callable[[dict[str, str]], bool] | None = None
    ) -> list[dict[str, str]]:
        """What the daemon sent to sd_notify; with ``until``, wait (10 s at most) for a
        message that satisfies it first (the listener thread may not have read it yet)."""
        deadline = time.monotonic() + 10
        while until is not None and not any(until(m) for m in list(self.notes)):
            assert time.monotonic() < deadline, "the expected sd_notify message never came"
            time.sleep(0.01)
        return list(self.notes)

    def status(self) -> dict[str, Any]:
        with AicdClient(self.socket, timeout_s=10) as c:
            result: dict[str, Any] = c.call("status")
            return result

    def stop(self) -> None:
        self._listening = False
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def aicctl(sock: str, *args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*AICCTL, "--socket", sock, *args], input=stdin, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip


@pytest.fixture(scope="module")
def module_daemon() -> Iterator[Daemon]:
    import shutil
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="aicd-e2e-"))
    d = Daemon(root)
    try:
        yield d
    finally:
        d.stop()
        with contextlib.suppress(FileNotFoundError):
            OutputLatch(d.latch_key).unlink()
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture
def daemon(module_daemon: Daemon) -> Daemon:
    """The module's daemon, running and ready with a map (started again if a test
    before this one ended it: each test stands alone, in any order)."""
    if not module_daemon.running:
        module_daemon.start()
    return module_daemon


def wait_for_saved_map(d: Daemon, loaded: Any) -> dict[str, Any]:
    """Wait until ``map.json`` holds a valid map of this config (the first save after a
    training comes from the pump, a moment after the training ended); return it."""
    store = MapStore(d.state_dir, belongs_to(loaded))
    deadline = time.monotonic() + 30
    while True:
        try:
            return store.read(store.path)
        except MapFileError as exc:
            assert time.monotonic() < deadline, f"no valid map.json: {exc}"
            time.sleep(0.05)


def test_e2e_move(daemon: Daemon) -> None:
    r = aicctl(daemon.socket, "move", "2000", "--tol", "0")
    assert r.returncode == 0, r.stderr + r.stdout
    assert r.stdout.startswith("met: y=2000 r=2000")
    r = aicctl(daemon.socket, "--json", "move", "-300")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["y"] == -300


def test_e2e_sd_notify(daemon: Daemon) -> None:
    """READY once, after the engine came up; STATUS follows the motion; WATCHDOG pings
    (WATCHDOG_USEC=1 s: every 0.5 s) because the real engine's counter advances."""
    r = aicctl(daemon.socket, "move", "-1000")
    assert r.returncode == 0, r.stderr
    deadline = time.monotonic() + 10
    while sum(1 for n in daemon.notifications() if n.get("WATCHDOG") == "1") < 2:
        assert time.monotonic() < deadline, daemon.notes
    notes = daemon.notifications()
    ready = [i for i, n in enumerate(notes) if n.get("READY") == "1"]
    assert len(ready) == 1
    first_ping = next(i for i, n in enumerate(notes) if n.get("WATCHDOG"))
    assert first_ping > ready[0]
    log = daemon.log.read_text()
    assert log.index('"engine started"') < log.index('"ready"')
    assert any(n.get("STATUS", "").startswith("moving to -1000") for n in notes), notes


def test_e2e_trajectory_tol_0_all_met(daemon: Daemon) -> None:
    text = "# a 20-reference trajectory\n" + "\n".join(map(str, TRAJECTORY)) + "\n"
    r = aicctl(daemon.socket, "--json", "run", "--tol", "0", "-", stdin=text)
    assert r.returncode == 0, r.stderr + r.stdout
    res = json.loads(r.stdout)
    assert res["count"] == 20 and res["met_count"] == 20
    assert [x["reference"] for x in res["results"]] == TRAJECTORY
    assert all(x["y"] == x["reference"] for x in res["results"])


def test_e2e_recording_at_10_ks(daemon: Daemon) -> None:
    import h5py

    r = aicctl(daemon.socket, "--json", "record", "start", "--name", "e2e")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert aicctl(daemon.socket, "move", "1500", "--tol", "1").returncode == 0
    r = aicctl(daemon.socket, "--json", "record", "stop")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["samples_dropped"] == 0 and summary["events_dropped"] == 0
    with h5py.File(info["samples_file"]) as f:
        t = f["samples"][:, 0]
        assert len(t) == summary["samples_written"] > 1000
        dt = np.diff(t)
        # t_s is each sample's real read time; the engine skips (and counts) periods it
        # missed in a stall, so the stream is 10 kS/s less those, never more
        rate = (len(t) - 1) / float(t[-1] - t[0])
        assert 8_000 < rate < 10_050  # the 10 kS/s stream ...
        assert bool(np.all(dt > 0))  # ... in order, no block written twice
        assert json.loads(f.attrs["config"])["driver"]["name"] == "sim"
        assert json.loads(f.attrs["map_end"])["format"] == "aicd.aicmap"
    kinds = [json.loads(x)["ev"] for x in Path(info["events_file"]).read_text().splitlines()]
    assert "pulse" in kinds and "done" in kinds


def _late(st: dict[str, Any]) -> tuple[int, int]:
    eng = st["engine"]
    return int(eng["late_samples"]), int(eng["samples"])


def test_e2e_32_clients_while_a_trajectory_runs(daemon: Daemon) -> None:
    """32 clients call ``status`` in a loop while trajectories run. The engine issue's
    bound is 1.5x the machine's own late fraction (cyclictest's); here the machine's own
    is the same trajectories with the clients paused, interleaved quiet/busy (3 rounds)
    so that the other load on this shared VM drifts into both alike, plus 0.3 % for the
    window-to-window noise measured on it."""
    refs = {"references": [1000, -1000, 1500], "tolerance": 1}
    engine_cpu = load_config(daemon.config).config.engine.realtime.cpu
    others = os.sched_getaffinity(0) - {engine_cpu}
    go = threading.Event()
    stop = threading.Event()
    counts = [0] * 32
    errors: list[str] = []

    def hammer(i: int) -> None:
        # as isolcpus would on a lab PC: the clients stay off the engine's CPU (the
        # daemon keeps itself off it); what is measured is what the daemon adds
        if others:
            os.sched_setaffinity(0, others)
        try:
            with AicdClient(daemon.socket, timeout_s=30) as c:
                while not stop.is_set():
                    if not go.wait(0.05):
                        continue
                    assert c.call("status")["state"] == "ready"
                    counts[i] += 1
        except Exception as exc:
            errors.append(f"{type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=hammer, args=(i,)) for i in range(32)]
    for t in threads:
        t.start()
    late = {"quiet": [0, 0], "busy": [0, 0]}
    try:
        for _round in range(3):
            for phase in ("quiet", "busy"):
                if phase == "busy":
                    go.set()
                a = _late(daemon.status())
                with AicdClient(daemon.socket, timeout_s=300) as c:
                    res = c.call("run", refs)
                b = _late(daemon.status())
                go.clear()
                assert res["count"] == 3
                late[phase][0] += b[0] - a[0]
                late[phase][1] += b[1] - a[1]
    finally:
        stop.set()
        for t in threads:
            t.join(60)
    assert not errors, errors[:3]
    assert min(counts) > 0
    quiet = late["quiet"][0] / max(late["quiet"][1], 1)
    busy = late["busy"][0] / max(late["busy"][1], 1)
    print(f"late fraction: quiet {quiet:.5f}, 32 clients {busy:.5f}, {sum(counts)} calls")
    assert busy <= 1.5 * quiet + 0.003, (quiet, busy)


def test_e2e_sighup_with_a_bad_file_keeps_running(daemon: Daemon) -> None:
    good = daemon.config.read_text()
    assert daemon.proc is not None
    try:
        daemon.config.write_text(good + "\nengine:\n  bogus: 1\n")
        daemon.proc.send_signal(signal.SIGHUP)
        deadline = time.monotonic() + 30
        while daemon.status()["config"]["reload"]["ok"] is not False:
            assert time.monotonic() < deadline, "no reload reported"
            time.sleep(0.1)
        assert f"{daemon.config}:" in daemon.status()["config"]["reload"]["message"]
        r = aicctl(daemon.socket, "move", "700")
        assert r.returncode == 0, r.stderr
    finally:
        daemon.config.write_text(good)
    daemon.proc.send_signal(signal.SIGHUP)
    deadline = time.monotonic() + 30
    while daemon.status()["config"]["reload"]["ok"] is not True:
        assert time.monotonic() < deadline, "the good file was not reloaded"
        time.sleep(0.1)


def test_e2e_kill_9_mid_pulse_then_restart(daemon: Daemon) -> None:
    loaded = load_config(daemon.config)
    wait_for_saved_map(daemon, loaded)  # what the restart must load
    st = daemon.status()
    engine_pid = int(st["engine"]["engine_pid"])
    watchdog_s = loaded.config.engine.watchdog_ms / 1000
    dac = OutputLatch(daemon.latch_key)
    try:
        c = AicdClient(daemon.socket, timeout_s=300)
        c.send("run", {"references": [40000, -40000, 40000, -40000], "tolerance": 0})
        deadline = time.monotonic() + 60
        while dac.get() == 0.0:  # wait until a pulse is on
            assert time.monotonic() < deadline, "no pulse seen"
        assert daemon.proc is not None
        os.kill(daemon.proc.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        while dac.get() != 0.0 and time.monotonic() - t_kill < 5:
            pass
        t_zero = time.monotonic() - t_kill
        daemon.proc.wait(10)
        c.close()
        assert dac.get() == 0.0, "the actuator was left on"
        print(f"output zero {t_zero * 1e3:.1f} ms after kill -9 (watchdog {watchdog_s * 1e3} ms)")
        assert t_zero <= watchdog_s + 0.5
        deadline = time.monotonic() + 10
        while _alive(engine_pid):
            assert time.monotonic() < deadline, "the engine outlived its supervisor"
            time.sleep(0.05)
    finally:
        dac.close()
    store = MapStore(daemon.state_dir, belongs_to(loaded))
    res = store.load()
    assert res.status == "loaded" and res.path == str(daemon.state_dir / "map.json")
    on_disk = res.map
    # restart: the map is loaded from disk, not retrained
    daemon.start()
    st = daemon.status()
    assert st["map"]["source"] == "disk"
    with AicdClient(daemon.socket) as c2:
        assert c2.call("map.get")["map"]["p_us"] == on_disk["p_us"]  # type: ignore[index]
    r = aicctl(daemon.socket, "move", "100")
    assert r.returncode == 0, r.stderr


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (not yet reaped by its dead parent's reaper) is not running
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_e2e_sigterm_mid_pulse_exits_0_output_zero_map_saved(daemon: Daemon) -> None:
    loaded = load_config(daemon.config)
    engine_pid = int(daemon.status()["engine"]["engine_pid"])
    assert daemon.proc is not None
    dac = OutputLatch(daemon.latch_key)
    try:
        c = AicdClient(daemon.socket, timeout_s=300)
        c.send("run", {"references": [-40000, 40000], "tolerance": 0})
        deadline = time.monotonic() + 60
        while dac.get() == 0.0:
            assert time.monotonic() < deadline, "no pulse seen"
        daemon.proc.send_signal(signal.SIGTERM)
        assert daemon.proc.wait(30) == 0
        notes = daemon.notifications(until=lambda n: n.get("STOPPING") == "1")
        assert notes[-1].get("STOPPING") == "1"
        c.close()
        assert dac.get() == 0.0
    finally:
        dac.close()
    assert not _alive(engine_pid)
    assert not Path(daemon.socket).exists()
    doc = json.loads((daemon.state_dir / "map.json").read_text())
    assert doc["saves"] >= 1 and doc["saved_at"]
    assert MapStore(daemon.state_dir, belongs_to(loaded)).load().status == "loaded"


def test_e2e_a_law_other_than_aic_keeps_its_state_across_a_restart(daemon: Daemon) -> None:
    """The real engine: yt-mrac selected with aicctl method, moved, the daemon stopped
    and started again: its state comes back from law-yt-mrac.json, and AIC's map too."""
    assert aicctl(daemon.socket, "method", "yt-mrac").returncode == 0
    try:
        r = aicctl(daemon.socket, "move", "1500", "--tol", "10")
        assert r.returncode in (0, 1), r.stderr  # met or not: the law learned either way
        with AicdClient(daemon.socket, timeout_s=10) as c:
            before = c.call("law.get", {"method": "yt-mrac"})
        assert before["state"] is not None and before["source"] == "learned", before
    finally:
        assert aicctl(daemon.socket, "method", "aic").returncode == 0
    assert daemon.proc is not None
    daemon.proc.send_signal(signal.SIGTERM)
    assert daemon.proc.wait(30) == 0
    record = json.loads((daemon.state_dir / "law-yt-mrac.json").read_text())["record"]
    assert record["method"] == "yt-mrac" and record["state"] == before["state"]
    daemon.start()
    with AicdClient(daemon.socket, timeout_s=10) as c:
        after = c.call("law.get", {"method": "yt-mrac"})
        assert c.call("status")["map"]["source"] == "disk"
    assert after["source"] == "disk" and after["state"] == before["state"]
    assert after["fingerprint"] == before["fingerprint"] == record["fingerprint"]


def test_e2e_kill_9_of_the_engine_mid_pulse(daemon: Daemon) -> None:
    wait_for_saved_map(daemon, load_config(daemon.config))
    engine_pid = int(daemon.status()["engine"]["engine_pid"])
    assert daemon.proc is not None
    dac = OutputLatch(daemon.latch_key)
    try:
        c = AicdClient(daemon.socket, timeout_s=300)
        c.send("run", {"references": [40000, -40000], "tolerance": 0})
        deadline = time.monotonic() + 60
        while dac.get() == 0.0:  # wait until a pulse is on
            assert time.monotonic() < deadline, "no pulse seen"
        os.kill(engine_pid, signal.SIGKILL)
        t_kill = time.monotonic()
        on_at_kill = dac.get()
        # the supervisor sees the engine process gone, zeroes through the driver's own
        # safe stop (reading the latch back) and exits 1; systemd would restart it
        while dac.get() != 0.0 and time.monotonic() - t_kill < 30:
            time.sleep(0.001)
        t_zero = time.monotonic() - t_kill
        assert daemon.proc.wait(60) == 1
        c.close()
        assert on_at_kill != 0.0
        assert dac.get() == 0.0, "the actuator was left on"
        print(f"output zero {t_zero * 1e3:.0f} ms after kill -9 of the engine")
    finally:
        dac.close()
    log = daemon.log.read_text()
    assert "engine process ended" in log
    assert "output zero (read back 0.0)" in log
    loaded = load_config(daemon.config)
    assert MapStore(daemon.state_dir, belongs_to(loaded)).load().status == "loaded"
    r = subprocess.run(
        [*AICD, "safe-stop", "--config", str(daemon.config)], capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "output zero (read back 0.0)" in r.stdout
