"""``aicbench loop --load web``: the engine's late fraction with a browser on the web view,
against the same run without one, in one command.

Unlike the other ``--load`` kinds (the bare engine, see aicd.bench.loop) this needs the
whole daemon, since the web view is a client of its socket. One daemon (sim, real time;
a cold start trains the map before the first window), then ``ROUNDS`` rounds of two
windows of ``--seconds`` each, interleaved so that a change of the host's load between
them weighs on both alike::

    window "none": moves only
    window "web":  aicd web started, headless Chromium on the page (scope at 1000 bins/s),
                   moves; then the browser and the view are stopped again

Moves: the bench's own socket client alternates the reference between the start
position + 2000 and - 2000 counts, tolerance 1, ``wait: true``, for the whole window.
Per window, the differences of the engine's counters in ``status.engine`` between its
start and end (so start-up, training and the view's start are not counted); per
condition their sums, and::

    late_fraction = sum Δlate_samples / sum Δsamples   (samples more than one period late)

A "web" window adds the page's frames per second, bins per second and JS time per frame
(its own counters), the view's fan-out counters and the CPU seconds of ``aicd web``; each
window the 1-minute load average (this is a shared machine). ``aicd run`` always asks
for real time (SCHED_FIFO, pinning, mlockall as configured): ``--realtime`` is implied.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from aicd.client import AicdClient
from aicd.web import browser
from aicd.web.processes import DaemonProcess, WebProcess

COUNTERS = ("samples", "late_samples", "missed", "overruns", "pulses", "late_pulses")
STEP_COUNTS = 2000
ROUNDS = 2


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _config(args: argparse.Namespace, root: Path) -> Path:
    raw = yaml.safe_load(Path(args.config).read_text())
    if raw.get("driver", {}).get("name") != "sim":
        raise SystemExit("aicbench loop --load web: the config must use the sim driver")
    raw["driver"].setdefault("params", {})["clock"] = "realtime"
    engine = raw.setdefault("engine", {})
    if args.spin_us is not None:
        engine.setdefault("realtime", {})["spin_us"] = args.spin_us
    path = root / "bench.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _moves(socket: str, seconds: float) -> int:
    moves = 0
    with AicdClient(socket, timeout_s=60) as c:
        home = int(c.call("status")["position_counts"])
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            ref = home + (STEP_COUNTS if moves % 2 == 0 else -STEP_COUNTS)
            c.call("move", {"reference": ref, "tolerance": 1})
            moves += 1
    return moves


def _window(daemon: DaemonProcess, root: Path, seconds: float, with_web: bool) -> dict[str, Any]:
    """One window of moves, with or without a view and a browser (started and stopped here)."""
    web: WebProcess | None = None
    driver: Any = None
    try:
        if with_web:
            web = WebProcess(daemon.socket, root)
            driver = browser.headless_chromium()
            driver.get(web.url)
            deadline = time.monotonic() + 60
            while browser.stats(driver)["chunks"] < 5:
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"the page got no samples: {browser.stats(driver)}; "
                        f"the view's log: {web.log()[-3000:]}"
                    )
                time.sleep(0.2)
        e0 = daemon.call("status")["engine"]
        cpu0 = _cpu_s(web.proc.pid) if web is not None else None
        page0 = browser.stats(driver) if driver is not None else None
        t0 = time.monotonic()
        moves = _moves(daemon.socket, seconds)
        wall_s = time.monotonic() - t0
        e1 = daemon.call("status")["engine"]
        res: dict[str, Any] = {k: int(e1[k]) - int(e0[k]) for k in COUNTERS}
        res["moves"] = moves
        res["loadavg"] = round(os.getloadavg()[0], 2)
        if web is not None and driver is not None and page0 is not None:
            page1 = browser.stats(driver)
            cpu1 = _cpu_s(web.proc.pid)
            res["page_fps"] = round((page1["frames"] - page0["frames"]) / wall_s, 1)
            res["page_bins_per_s"] = round((page1["bins"] - page0["bins"]) / wall_s, 1)
            res["page_ms_per_frame"] = round(float(page1.get("renderMs") or 0.0), 1)
            res["console_errors"] = len(browser.console_errors(driver))
            res["web_cpu_s"] = None if cpu0 is None or cpu1 is None else round(cpu1 - cpu0, 2)
            res["viewers"] = web.get_json("/api/status")[1].get("web", {}).get("viewers")
        return res
    finally:
        if driver is not None:
            driver.quit()
        if web is not None:
            web.stop()


def _total(windows: list[dict[str, Any]]) -> dict[str, Any]:
    tot = {k: sum(int(w[k]) for w in windows) for k in COUNTERS}
    return {
        "late_fraction": tot["late_samples"] / tot["samples"] if tot["samples"] else None,
        **tot,
    }


def run(args: argparse.Namespace) -> int:
    reason = browser.missing()
    if reason is not None:
        print(f"aicbench loop --load web: needs a headless browser: {reason}", file=sys.stderr)
        return 2
    root = Path(tempfile.mkdtemp(prefix="aicbench-web-"))
    windows: dict[str, list[dict[str, Any]]] = {"none": [], "web": []}
    daemon = DaemonProcess(root, watchdog_ms=args.watchdog_ms, config=_config(args, root))
    try:
        daemon.start()
        sched = daemon.call("status")["engine"].get("sched")
        for _ in range(ROUNDS):
            for label in ("none", "web"):
                windows[label].append(_window(daemon, root, args.seconds, label == "web"))
        p99 = daemon.call("status")["engine"]["lateness_us"]["p99"]
    finally:
        daemon.stop()
        shutil.rmtree(root, ignore_errors=True)
    out = {
        "seconds": args.seconds,
        "load": "web",
        "sched": sched,
        "lateness_p99_us_since_start": p99,
        "none": _total(windows["none"]),
        "web": _total(windows["web"]),
        "windows": windows,
    }
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))
    if not args.json:
        a, b = out["none"], out["web"]
        fps = [w["page_fps"] for w in windows["web"]]
        cpu = [w["web_cpu_s"] for w in windows["web"]]
        print(
            f"late fraction without a browser {a['late_fraction']:.5f}, with one "
            f"{b['late_fraction']:.5f} ({ROUNDS} interleaved windows of {args.seconds} s each; "
            f"missed {a['missed']} / {b['missed']}, late pulses {a['late_pulses']}/{a['pulses']}"
            f" / {b['late_pulses']}/{b['pulses']}); page fps {fps}; aicd web CPU s {cpu}"
        )
    return 0
