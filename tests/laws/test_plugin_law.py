"""A law installed from outside aicd (a dist-info entry point, tests/laws/pluginkit.py)
runs in ``aicd laws``, ``aicd demo``, ``aicbench study`` and the daemon (``aicd run`` +
``aicctl move``), with its params from ``controller.laws.halfstep``; bad params are refused
at their file line and key."""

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
from aicd.config import DEFAULT_CONFIG

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pluginkit.install(tmp_path_factory.mktemp("site"))


def _config(root: Path, clock: str, laws: dict[str, Any] | None = None) -> Path:
    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    raw["driver"]["params"]["clock"] = clock
    # the law is what is tested here: a watchdog slack that a loaded 2-vCPU guest does not
    # trip by itself (1 s was seen tripped under a loaded suite; tests/daemon test the dog)
    raw["engine"]["watchdog_ms"] = 5000
    raw["controller"] = {"method": pluginkit.NAME, "n_max": 200}
    if laws is not None:
        raw["controller"]["laws"] = {pluginkit.NAME: laws}
    path = root / f"halfstep-{clock}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _run(site: Path, *cmd: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        list(cmd), capture_output=True, text=True, timeout=timeout, env=pluginkit.env(site)
    )


def test_aicd_laws_lists_the_plugin_with_its_distribution(site: Path) -> None:
    r = _run(site, *pluginkit.AICD, "laws", "--json")
    assert r.returncode == 0, r.stderr
    laws = {x["name"]: x for x in json.loads(r.stdout)["laws"]}
    law = laws[pluginkit.NAME]
    assert (law["distribution"], law["version"]) == (pluginkit.DIST, pluginkit.VERSION)
    assert law["entry_point"] == "aicd_testlaw:PLUGIN" and law["kind"] == "impulse"
    assert law["section"] == "controller.laws.halfstep"
    assert law["params"]["gain"]["default"] == 0.6
    # without the site directory the law is not there, and a config naming it is refused
    plain = subprocess.run(
        [*pluginkit.AICD, "laws", "--json"], capture_output=True, text=True, timeout=300
    )
    assert pluginkit.NAME not in {x["name"] for x in json.loads(plain.stdout)["laws"]}


def test_bad_plugin_params_are_refused_at_their_line_and_key(site: Path, tmp_path: Path) -> None:
    cfg = _config(tmp_path, "virtual", {"gian": 0.5})
    r = _run(site, *pluginkit.AICD, "check", "--config", str(cfg))
    assert r.returncode == 1, r.stdout + r.stderr  # aicd check: 1 = invalid
    line = next(i for i, t in enumerate(cfg.read_text().splitlines(), 1) if "gian" in t)
    assert f"{cfg}:{line}: controller.laws.halfstep.gian: unknown key" in r.stdout + r.stderr
    cfg = _config(tmp_path, "virtual", {"gain": 2.0})
    r = _run(site, *pluginkit.AICD, "check", "--config", str(cfg))
    assert r.returncode == 1 and "controller.laws.halfstep.gain: " in r.stdout + r.stderr


def test_the_plugin_runs_in_aicd_demo(site: Path, tmp_path: Path) -> None:
    cfg = _config(tmp_path, "virtual", {"gain": 0.6})
    r = _run(
        site, *pluginkit.AICD, "demo", "--config", str(cfg),
        "--references", "2000,-450", "--tolerance", "10", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    events = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    done = [e for e in events if e["ev"] == "done" and "reference" in e]
    assert [(e["reference"], e["met"]) for e in done] == [(2000, True), (-450, True)]
    assert all(abs(e["y"] - e["reference"]) <= 10 for e in done)
    pulses = [e for e in events if e["ev"] == "pulse"]
    assert pulses and not any(e.get("training") for e in pulses)  # no training: not trainable


def test_the_plugin_runs_in_aicbench_study(site: Path, tmp_path: Path) -> None:
    out = tmp_path / "study"
    r = _run(
        site, *pluginkit.AICBENCH, "study", "--methods", pluginkit.NAME, "--settles", "3",
        "--tolerances", "10", "--jobs", "1", "--no-plots", "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    (res,) = json.loads((out / "summary.json").read_text())["results"]
    assert (res["method"], res["tol"], res["settles"]) == (pluginkit.NAME, 10, 3)
    rows = (out / "raw" / f"{pluginkit.NAME}_tol10.csv").read_text().splitlines()
    assert len(rows) == 4 and all(row.startswith(f"{pluginkit.NAME},10,") for row in rows[1:])


@pytest.fixture
def daemon(site: Path, tmp_path: Path) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    sock = str(tmp_path / "aicd.sock")
    raw = yaml.safe_load(_config(tmp_path, "realtime", {"gain": 0.6}).read_text())
    raw["driver"]["params"]["output_latch"] = f"laws-{os.getpid()}-{tmp_path.name[-8:]}"
    cfg = tmp_path / "daemon.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    log = tmp_path / "aicd.log"
    proc = subprocess.Popen(
        [*pluginkit.AICD, "run", "--config", str(cfg), "--socket", sock,
         "--state-dir", str(tmp_path / "state")],
        stdout=open(log, "ab"), stderr=subprocess.STDOUT, env=pluginkit.env(site),  # noqa: SIM115
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 300  # start-up compiles; slow at high load
        while True:
            assert proc.poll() is None, f"aicd exited: {log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, "aicd never became ready"
            try:
                with AicdClient(sock, timeout_s=5) as c:
                    if c.call("status")["state"] == "ready":
                        break
            except ConnectionFailed:
                pass
            time.sleep(0.2)
        yield sock, proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_the_plugin_runs_in_the_daemon(
    site: Path, daemon: tuple[str, subprocess.Popen[bytes]]
) -> None:
    sock, proc = daemon
    r = _run(site, *pluginkit.AICCTL, "--socket", sock, "--json", "move", "2000", "--tol", "10")
    assert r.returncode == 0, r.stdout + r.stderr
    done = json.loads(r.stdout.splitlines()[-1])
    assert done["met"] and abs(done["y"] - 2000) <= 10 and done["pulses"] >= 1
    with AicdClient(sock, timeout_s=10) as c:
        st = c.call("status")
    assert st["method"] == pluginkit.NAME
    # and it stops cleanly with the plug-in law in use
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 0
