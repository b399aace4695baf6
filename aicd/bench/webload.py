"""``aicbench loop --load web``: the engine's late fraction with a browser on the web view,
against the same run without one, in one command.

Unlike the other ``--load`` kinds (the bare engine, see aicd.bench.loop) this needs the
whole daemon, since the web view is a client of its socket. Two runs, one after the other,
on one state dir (the first trains the map from a cold start, before its window)::

    run "none": aicd run (sim, real time) ; moves for --seconds
    run "web":  aicd run ; aicd web ; headless Chromium on the page (scope at 1000 bins/s)
                ; moves for --seconds

Moves: the bench's own socket client alternates the reference between the start
position + 2000 and - 2000 counts, tolerance 1, ``wait: true``, for the whole window.
Figures per run, from the engine's counters in ``status.engine``, as differences between
the window's start and end (so the start-up and training are not counted)::

    late_fraction = Δlate_samples / Δsamples      (samples more than one period late)
    missed, overruns, pulses, late_pulses: Δ of the counters of the same names
    lateness_p99_us: the engine's p99 since its start (the status gives no window figure)

The web run adds the page's frames per second and bins received (its own counters), the
view's fan-out counters and the CPU seconds of the ``aicd web`` process. ``aicd run``
always asks for real time (SCHED_FIFO, pinning, mlockall as configured): ``--realtime`` is
implied here.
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


def _one_run(args: argparse.Namespace, root: Path, config: Path, with_web: bool) -> dict[str, Any]:
    daemon = DaemonProcess(root, watchdog_ms=args.watchdog_ms, config=config)
    daemon.start()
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
                    raise RuntimeError(f"the page got no samples: {browser.stats(driver)}")
                time.sleep(0.2)
        e0 = daemon.call("status")["engine"]
        cpu0 = _cpu_s(web.proc.pid) if web is not None else None
        page0 = browser.stats(driver) if driver is not None else None
        t0 = time.monotonic()
        moves = _moves(daemon.socket, args.seconds)
        wall_s = time.monotonic() - t0
        e1 = daemon.call("status")["engine"]
        d = {k: int(e1[k]) - int(e0[k]) for k in COUNTERS}
        res: dict[str, Any] = {
            "sched": e1.get("sched"),
            "late_fraction": d["late_samples"] / d["samples"] if d["samples"] else None,
            "moves": moves,
            **{k: d[k] for k in ("samples", "missed", "overruns", "pulses", "late_pulses")},
            "lateness_p99_us": e1["lateness_us"]["p99"],
            "sample_drops": e1.get("sample_drops"),
        }
        if web is not None and driver is not None and page0 is not None:
            page1 = browser.stats(driver)
            frames = page1["frames"] - page0["frames"]
            cpu1 = _cpu_s(web.proc.pid)
            res["page"] = {
                "fps": round(frames / wall_s, 1),
                "bins_per_s": round((page1["bins"] - page0["bins"]) / wall_s, 1),
                "console_errors": len(browser.console_errors(driver)),
            }
            res["web_cpu_s"] = None if cpu0 is None or cpu1 is None else round(cpu1 - cpu0, 2)
            res["web"] = web.get_json("/api/status")[1].get("web", {}).get("viewers")
        return res
    finally:
        if driver is not None:
            driver.quit()
        if web is not None:
            web.stop()
        daemon.stop()


def run(args: argparse.Namespace) -> int:
    reason = browser.missing()
    if reason is not None:
        print(f"aicbench loop --load web: needs a headless browser: {reason}", file=sys.stderr)
        return 2
    root = Path(tempfile.mkdtemp(prefix="aicbench-web-"))
    try:
        config = _config(args, root)
        runs = {
            "none": _one_run(args, root, config, with_web=False),
            "web": _one_run(args, root, config, with_web=True),
        }
    finally:
        shutil.rmtree(root, ignore_errors=True)
    out = {"seconds": args.seconds, "load": "web", "runs": runs}
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))
    if not args.json:
        a, b = runs["none"], runs["web"]
        print(
            f"late fraction without a browser {a['late_fraction']:.5f}, with one "
            f"{b['late_fraction']:.5f} (samples {a['samples']} / {b['samples']}, missed "
            f"{a['missed']} / {b['missed']}, late pulses {a['late_pulses']}/{a['pulses']} / "
            f"{b['late_pulses']}/{b['pulses']}); page {b['page']['fps']} fps, "
            f"{b['page']['bins_per_s']} bins/s; aicd web used {b['web_cpu_s']} CPU s"
        )
    return 0
