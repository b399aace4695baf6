"""The four new laws under ``aicd run`` on config/sim.yaml (the real engine process, the
simulated ECP 220 in real time): each moves, and each one's learned state is saved and
comes back from disk after a restart; the daemon's exit leaves aic-mixed's hold at zero
in the sim driver's output latch (what a DAC would keep).

Each law's cold start is run first in virtual time on the same preset (``law.train`` in a
LocalEngineLink) and written as the daemon's own state file (``MapStore.save``, the
config's ``belongs_to``), as a saved state from an earlier run: this test is about the
store. The daemon's own training of these laws is tests/laws/test_law_train_daemon.py."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pluginkit
import pytest
import yaml

from aicd.client import AicdClient, ConnectionFailed
from aicd.config import DEFAULT_CONFIG, AicdConfig, load_config
from aicd.daemon.lawdoc import belongs_to
from aicd.daemon.lawstates import key_for
from aicd.daemon.mapstore import MapStore
from aicd.engine.link import LocalEngineLink
from drivers.latch import OutputLatch

LAWS = ("hybrid", "aic-pos", "aic-brake", "aic-mixed")  # aic-mixed last: its hold stays on
MOVES = {"hybrid": 2000, "aic-pos": -1500, "aic-brake": 2500, "aic-mixed": 800}
HOLD_MAX = 0.3


def _config(tmp_path: Path, latch_key: str) -> Path:
    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    raw["driver"]["params"]["output_latch"] = latch_key
    raw["engine"]["watchdog_ms"] = 5000  # as tests/laws/test_plugin_law.py: a loaded guest
    raw["engine"]["hold_max"] = HOLD_MAX
    raw["controller"]["method"] = "aic-mixed"
    raw["daemon"]["train_on_cold_start"] = False
    path = tmp_path / "daemon.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _trained_states(cfg_path: Path) -> dict[str, tuple[str, dict[str, Any]]]:
    """Each law's (fingerprint, state) after its cold start, in virtual time."""
    raw = yaml.safe_load(cfg_path.read_text())
    raw["driver"]["params"] = {**raw["driver"]["params"], "clock": "virtual"}
    raw["driver"]["params"].pop("output_latch")
    raw["engine"] = {"watchdog_ms": 0}
    raw.pop("daemon")
    link = LocalEngineLink(AicdConfig.model_validate(raw), samples=False)
    link.start()
    out: dict[str, tuple[str, dict[str, Any]]] = {}
    try:
        for method in LAWS:
            link.post({"cmd": "law.train", "id": method, "method": method})
            link.run()
            evs = link.poll_events(1_000_000)
            (done,) = [e for e in evs if e.get("ev") == "done" and e["cmd_id"] == method]
            assert done["met"], done
            last = [e for e in evs if e.get("ev") == "law_state" and e["method"] == method][-1]
            out[method] = (last["fingerprint"], last["state"])
    finally:
        link.stop()
    return out


def _stored(state_dir: Path, method: str) -> dict[str, Any]:
    record: dict[str, Any] = json.loads((state_dir / f"law-{method}.json").read_text())["record"]
    return record


@pytest.fixture
def latch() -> Iterator[OutputLatch]:
    key = f"laws2-{os.getpid()}-{time.monotonic_ns() % 10**9}"
    latch = OutputLatch(key)
    try:
        yield latch
    finally:
        latch.unlink()


class Daemon:
    def __init__(self, cfg: Path, tmp_path: Path) -> None:
        self.sock = str(tmp_path / "aicd.sock")
        self.state_dir = tmp_path / "state"
        self.log = tmp_path / "aicd.log"
        self.cmd = [*pluginkit.AICD, "run", "--config", str(cfg), "--socket", self.sock,
                    "--state-dir", str(self.state_dir)]  # fmt: skip
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        self.proc = subprocess.Popen(
            self.cmd,
            stdout=open(self.log, "ab"),  # noqa: SIM115
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + 300  # start-up compiles; slow at high load
        while True:
            assert self.proc.poll() is None, f"aicd exited: {self.log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, "aicd never became ready"
            try:
                if self.call("status")["state"] == "ready":
                    return
            except ConnectionFailed:
                time.sleep(0.2)

    def call(self, method: str, params: dict[str, Any] | None = None) -> Any:
        with AicdClient(self.sock, timeout_s=60) as c:
            return c.call(method, params or {})

    def ctl(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*pluginkit.AICCTL, "--socket", self.sock, "--json", *args],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip

    def stop(self) -> int:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(60)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def test_the_new_laws_move_under_aicd_run_and_keep_their_state_across_a_restart(
    tmp_path: Path, latch: OutputLatch
) -> None:
    cfg = _config(tmp_path, latch.key)
    loaded = load_config(cfg)
    d = Daemon(cfg, tmp_path)
    for method, (fingerprint, state) in _trained_states(cfg).items():
        if method == "aic-mixed":  # a hold learned earlier, so that one is surely on
            state = {**state, "holds": [[0, 0.1], [1, 0.1]]}
        store = MapStore(d.state_dir, belongs_to(loaded), key=key_for(method, fingerprint))
        store.save(state)
    try:
        d.start()
        for method in LAWS:
            got = d.call("law.get", {"method": method})
            assert got["source"] == "disk", (method, got)
            r = d.ctl("move", str(MOVES[method]), "--tol", "0", "--method", method)
            assert r.returncode == 0, (method, r.stdout, r.stderr)
            done = json.loads(r.stdout.splitlines()[-1])
            assert done["met"] and done["y"] == MOVES[method], done
            # (the hybrid's PID may land on the target itself: then no pulse follows)
            assert done["pulses"] >= 1 or method == "hybrid", done
        learned = {m: d.call("law.get", {"method": m})["state"] for m in LAWS}
        assert learned["aic-mixed"]["hold_updates"] >= 1, "aic-mixed learned nothing"
        deadline = time.monotonic() + 30
        while latch.get() == 0.0 and time.monotonic() < deadline:
            time.sleep(0.01)  # the positive signal: aic-mixed's hold is in the latch
        assert latch.get() != 0.0 and abs(latch.get()) <= HOLD_MAX
        assert d.stop() == 0
        assert latch.get() == 0.0, "the daemon's exit left the hold on"
        saved = {m: _stored(d.state_dir, m) for m in LAWS}
        for m in LAWS:
            assert saved[m]["state"] == learned[m], m  # the final save is what it learned
            assert saved[m]["fingerprint"].startswith(f"{m}/state-v")

        d.start()  # the restart: every state back from disk
        for m in LAWS:
            deadline = time.monotonic() + 60
            got = d.call("law.get", {"method": m})
            while got["state"] is None and time.monotonic() < deadline:
                time.sleep(0.05)  # the engine reports a state once it has taken it
                got = d.call("law.get", {"method": m})
            assert got["source"] == "disk" and got["state"] == saved[m]["state"], m
        r = d.ctl("move", "0", "--tol", "10", "--method", "aic-pos")
        assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["met"], r.stdout
        assert d.stop() == 0
    finally:
        d.kill()
