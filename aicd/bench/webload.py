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

A "web" window adds the page's own counters (static/scope.js) over the window::

    page_fps           = Δframes / wall_s    frames drawn (the page draws at most 30/s, on
                                              requestAnimationFrame, whatever the data rate)
    page_raf_per_s     = Δrafs / wall_s      animation frames the browser gave the page
    page_frame_ms      = script ms per frame, fold + uPlot drawing (moving average)
    frames_per_message = Δframes / Δmessages (> 1: frames are drawn between messages)

the CPU seconds of ``aicd web`` and of the whole browser (chromedriver and every chromium
process under it) and the browser's CPU ms per frame drawn, the view's fan-out counters;
each window the 1-minute load average (this is a shared machine). With both vCPUs shared
(the engine's SCHED_FIFO thread holds one), the frame rate is at most the CPU the browser
gets divided by its CPU per frame: the printed summary gives both. ``aicd run`` always asks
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


def _tree_cpu_s(root_pid: int) -> float:
    """CPU seconds (user + system) of root_pid and every process under it, now."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    total, todo = 0.0, [root_pid]
    while todo:
        pid = todo.pop()
        total += _cpu_s(pid) or 0.0
        todo.extend(children.get(pid, ()))
    return total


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
        browser_pid = int(driver.service.process.pid) if driver is not None else 0
        browser_cpu0 = _tree_cpu_s(browser_pid) if driver is not None else 0.0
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
            browser_cpu_s = _tree_cpu_s(browser_pid) - browser_cpu0
            frames = page1["frames"] - page0["frames"]
            res["page_fps"] = round(frames / wall_s, 1)
            res["page_raf_per_s"] = round((page1["rafs"] - page0["rafs"]) / wall_s, 1)
            res["page_frame_ms"] = round(float(page1["frameMs"]), 1)
            res["frames_per_message"] = round(
                frames / max(1, page1["messages"] - page0["messages"]), 2
            )
            res["page_bins_per_s"] = round((page1["bins"] - page0["bins"]) / wall_s, 1)
            res["browser_cpu_s"] = round(browser_cpu_s, 2)
            res["browser_cpu_ms_per_frame"] = round(1000 * browser_cpu_s / max(1, frames), 1)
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
        print(_summary(out, args.seconds))
    return 0


def _summary(out: dict[str, Any], seconds: float) -> str:
    a, b = out["none"], out["web"]
    lines = [
        f"late fraction without a browser {a['late_fraction']:.5f}, with one "
        f"{b['late_fraction']:.5f} ({ROUNDS} interleaved windows of {seconds} s each; "
        f"missed {a['missed']} / {b['missed']}, late pulses {a['late_pulses']}/{a['pulses']}"
        f" / {b['late_pulses']}/{b['pulses']}; load average per window "
        f"{[w['loadavg'] for w in out['windows']['none']]} / "
        f"{[w['loadavg'] for w in out['windows']['web']]})"
    ]
    for i, w in enumerate(out["windows"]["web"], 1):
        lines.append(
            f"web window {i}: page {w['page_fps']} frames/s (target >= 20, cap 30) of "
            f"{w['page_raf_per_s']} animation frames/s the browser gave; "
            f"{w['frames_per_message']} frames per data message; "
            f"{w['page_frame_ms']} ms script per frame; browser {w['browser_cpu_s']} CPU s "
            f"= {w['browser_cpu_ms_per_frame']} ms CPU per frame; aicd web {w['web_cpu_s']} "
            f"CPU s; {w['page_bins_per_s']} bins/s; load average {w['loadavg']}"
        )
    return "\n".join(lines)
