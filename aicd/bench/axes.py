"""``aicbench axes``: what a second axis costs, one engine process per axis or one loop
over an axis dimension, at 10 kHz SCHED_FIFO on the simulated plant (docs/axis-model.md).

Variants, each run for ``--seconds`` in every round; the rounds interleave them so that
a change of the shared machine's load falls on all of them alike. ``--cpus A,B``
(default ``1,0``): A is the engine's CPU (``engine.realtime.cpu`` of config/sim.yaml),
B the other one, where the supervisor and everything unpinned run:

=====================  ====================================================================
``engine_1axis``       (a) the baseline: one engine process (``ProcessEngineLink``, what
                       the daemon starts), pinned to A
``engines_2x_split``   (b) two engine processes, each its own driver and shared state,
                       pinned to A and B: one CPU each, the second sharing B with the
                       supervisor and every other process on the machine
``engines_2x_1cpu``    (b') the same two processes both pinned to A (SCHED_FIFO, same
                       priority: each runs until it sleeps, so their spins collide)
``proto_2axes``        (c) one process on A, two axes per sample
                       (:mod:`aicd.bench.axes_loop`: the real kernels on each axis' state)
``proto_1axis``        (c0) the same prototype loop with one axis: (c)'s own baseline
=====================  ====================================================================

Every engine process plays the ``aicbench loop`` pattern (``111, -111, 50, -50, 1234.5,
-1234.5, 300, -300`` µs, one settle each) with this process as its supervisor
(heartbeat, events, sample stream every 10 ms); the prototype plays the same pattern.
A window starts once every loop runs (after start-up and the edge-phase calibration)
and is measured as the difference of each axis' kernel counters over it.

Per window and axis: ``lateness_us`` p50/p99/p999/max (wake-up minus deadline, 100 ns
bins, upper edges; the last bin holds all from 5 ms), ``late_fraction`` (samples more
than one period late), ``missed`` (deadlines skipped after an overrun), ``pulses``,
``fault`` (the axis' fault at the window's end, null: none); per window ``cpu_s_per_s``:
user + system CPU time of the loop's process(es) (``/proc/PID/stat``) per second of wall
time, and ``foreign_rt``: the SCHED_FIFO/RR user threads on the machine just before or just
after the window (another user's engine on A makes every variant a shared-CPU one).
``pooled``: the rounds' histograms summed, and the spread of the per-window p99 and CPU
(a window whose engine did not start in time is left out and listed in ``failed_windows``);
``pooled_clean`` the same over ``clean_rounds`` only: the windows in which no foreign
thread at the engine's priority or above could run on the variant's CPUs (null: none).
``cyclictest_us``: cyclictest (one thread, 100 µs, SCHED_FIFO at the engine's priority)
on A and on B in every round, for reference (:func:`aicd.bench.loop.run_cyclictest`).

``--json`` prints ``{"rate_hz", "seconds", "rounds", "realtime", "loadavg_1min":
{"start","end"}, "variants": {NAME: {"processes","axes_per_process","cpus","windows":
[{"round","loadavg_1min","steal","foreign_rt","cpu_s_per_s","axes":[AXIS...]}],
"failed_windows": [{"round","error"}], "pooled": POOLED | null, "pooled_clean": POOLED |
null, "clean_rounds": [...]}},
"cyclictest_us": {"cpuA": [...], "cpuB": [...]}}`` with AXIS = ``{"cpu", "sched",
"samples", "lateness_us": {"p50","p99","p999","max"}, "late_fraction", "missed",
"pulses", "fault"}``, POOLED = ``{"axes": [AXIS...], "p99_us": {"min","max"},
"cpu_s_per_s": {"mean","min","max"}}`` and a foreign thread ``{"comm","tid","prio","cpus"}``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from typing import Any

from aicd.bench.axes_host import clean, foreign_realtime
from aicd.bench.axes_loop import cpu_seconds, stats_from_hist, window_stats
from aicd.bench.loop import PATTERN_US, cpu_times, realtime_config, run_cyclictest, steal_fraction
from aicd.config import DEFAULT_CONFIG, LoadedConfig, load_config_text

#: variant -> (processes, axes per process, CPU of each process: 0 = the engine's CPU,
#: ``--cpus`` first; 1 = the other one, ``--cpus`` second)
VARIANTS: dict[str, tuple[int, int, tuple[int, ...]]] = {
    "engine_1axis": (1, 1, (0,)),
    "engines_2x_split": (2, 1, (0, 1)),
    "engines_2x_1cpu": (2, 1, (0, 0)),
    "proto_2axes": (1, 2, (0,)),
    "proto_1axis": (1, 1, (0,)),
}
AXIS_FIELDS = (
    "cpu", "sched", "samples", "lateness_us", "late_fraction", "missed", "pulses", "fault",
)  # fmt: skip
WINDOW_FIELDS = ("round", "loadavg_1min", "steal", "foreign_rt", "cpu_s_per_s", "axes")
PROTO_WARMUP_S = 0.3  # the prototype's loop runs this long before its window starts
START_TIMEOUT_S = 60.0  # an engine process comes up in 2-3 s when quiet, 15+ s when loaded


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=5.0, help="length of each window [s]")
    parser.add_argument("--rounds", type=int, default=3, help="how often each variant runs")
    parser.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated, from: {', '.join(VARIANTS)}",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON only")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config (sim driver)")
    parser.add_argument(
        "--no-realtime",
        dest="realtime",
        action="store_false",
        help="SCHED_OTHER and no pinning (a machine without CAP_SYS_NICE, or a quick check)",
    )
    parser.add_argument("--no-cyclictest", action="store_true", help="skip the cyclictest runs")
    parser.add_argument(
        "--cpus",
        default="1,0",
        help="the engine's CPU, then the other one (the second process of engines_2x_split)",
    )
    parser.add_argument(
        "--watchdog-ms",
        type=float,
        default=5000.0,
        help="engine watchdog for this run (a supervisor starved for over 1 s was seen on "
        "this shared 2-vCPU guest; a watchdog trip would end a window's pulses)",
    )


def parse_cpus(text: str) -> tuple[int, int]:
    """``--cpus A,B`` -> (A, B): two different CPUs this process may use."""
    try:
        a, b = (int(v) for v in str(text).split(","))
    except ValueError:
        raise ValueError(f"--cpus must be two CPU numbers like '1,0', got {text!r}") from None
    allowed = os.sched_getaffinity(0)
    if a == b or a not in allowed or b not in allowed:
        raise ValueError(f"--cpus must name two different CPUs of {sorted(allowed)}, got {text!r}")
    return a, b


def axis_configs(args: argparse.Namespace, cpus: tuple[int, ...]) -> list[LoadedConfig]:
    """The ``aicbench loop`` config, one per axis: its own plant seed and CPU."""
    if not hasattr(args, "spin_us"):
        args.spin_us = None  # aicbench loop's realtime_config reads it
    base = realtime_config(args)
    if base.config.driver.name != "sim":
        raise ValueError(f"{args.config}: driver.name must be 'sim' (the simulated plant)")
    out = []
    for k, cpu in enumerate(cpus):
        raw = json.loads(json.dumps(base.raw, default=str))
        raw["driver"].setdefault("params", {})["seed"] = (
            int(raw["driver"]["params"].get("seed", 0)) + k
        )
        raw["engine"].setdefault("realtime", {})["cpu"] = cpu
        out.append(load_config_text(json.dumps(raw), args.config))
    return out


def _start_all(links: list[Any]) -> None:
    """Start the links one after another; a thread keeps the heartbeat of those already
    running while the next comes up (seconds on a loaded machine: their watchdogs would
    trip)."""
    running: list[Any] = []
    done = threading.Event()

    def beat() -> None:
        while not done.wait(0.01):
            for link in list(running):
                link.heartbeat()

    thread = threading.Thread(target=beat, name="axes-heartbeat", daemon=True)
    thread.start()
    try:
        for link in links:
            link.start(timeout_s=START_TIMEOUT_S)
            running.append(link)
    finally:
        done.set()
        thread.join()


def _engine_window(configs: list[LoadedConfig], seconds: float, realtime: bool) -> dict[str, Any]:
    from aicd.engine.link import ProcessEngineLink

    links = [ProcessEngineLink(c, realtime=realtime) for c in configs]
    try:
        _start_all(links)
        pid = [int(link.pid or 0) for link in links]
        commands = [0] * len(links)

        def post_pattern(k: int) -> None:
            commands[k] += 1
            links[k].post({"cmd": "pulses", "id": f"a{k}p{commands[k]}", "pulses_us": PATTERN_US})

        for k in range(len(links)):
            post_pattern(k)
        before = [link.channels.si.copy() for link in links]
        cpu0, t0 = sum(cpu_seconds(p) for p in pid), time.monotonic()
        while time.monotonic() < t0 + seconds:
            for k, link in enumerate(links):
                link.heartbeat()
                for ev in link.poll_events(10_000):
                    if ev.get("ev") == "done":
                        post_pattern(k)
                    elif ev.get("ev") == "fault":
                        print(f"aicbench axes: axis {k} engine fault: {ev}", file=sys.stderr)
                link.read_samples(1_000_000)
            time.sleep(0.01)
        cpu1, t1 = sum(cpu_seconds(p) for p in pid), time.monotonic()
        axes = [window_stats(b, link.channels.si) for b, link in zip(before, links, strict=True)]
        sched = [link.status()["sched"] for link in links]  # (the fault: window_stats)
    finally:
        for link in links:
            link.stop()
    for ax, cfg, s in zip(axes, configs, sched, strict=True):
        ax["cpu"] = cfg.config.engine.realtime.cpu if realtime else None
        ax["sched"] = s
    return {"cpu_s_per_s": (cpu1 - cpu0) / (t1 - t0), "axes": axes}


def _proto_window(configs: list[LoadedConfig], seconds: float, realtime: bool) -> dict[str, Any]:
    raws = json.dumps([json.loads(json.dumps(c.raw, default=str)) for c in configs])
    cmd = [sys.executable, "-m", "aicd.bench.axes_loop", str(seconds), str(PROTO_WARMUP_S)]
    cmd.append("1" if realtime else "0")
    proc = subprocess.run(
        cmd, input=raws, capture_output=True, text=True, timeout=seconds + 120, check=False
    )
    if proc.returncode != 0:
        raise RuntimeError(f"aicbench axes: the prototype loop failed: {proc.stderr.strip()}")
    res: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    for ax in res["axes"]:
        ax["_hist"] = {int(b): int(c) for b, c in ax["_hist"].items()}
        ax["cpu"] = res["rt"]["cpu"]
        ax["sched"] = res["rt"]["sched"]
    return {"cpu_s_per_s": res["cpu_s"] / res["wall_s"], "axes": res["axes"]}


def run_window(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """One window of variant ``name``: ``{"cpu_s_per_s", "axes": [...]}`` (+ machine state)."""
    _procs, per_proc, roles = VARIANTS[name]
    cpus = tuple(parse_cpus(args.cpus)[r] for r in roles)
    foreign = foreign_realtime()
    stat0, load0 = cpu_times(), os.getloadavg()[0]
    configs = axis_configs(args, cpus * per_proc)
    if name.startswith("proto"):
        res = _proto_window(configs, args.seconds, args.realtime)
    else:
        res = _engine_window(configs, args.seconds, args.realtime)
    res["loadavg_1min"] = load0
    # before and after (ours have ended by then): one that came or went meanwhile counts
    seen = {t["tid"] for t in foreign}
    res["foreign_rt"] = foreign + [t for t in foreign_realtime() if t["tid"] not in seen]
    res["steal"] = steal_fraction(stat0, cpu_times())
    return res


def pool(windows: list[dict[str, Any]]) -> dict[str, Any]:
    """The windows of one variant together: summed histograms and the spread."""
    axes = []
    for k in range(len(windows[0]["axes"])):
        sparse: dict[int, int] = {}
        late = missed = pulses = 0
        for w in windows:
            ax = w["axes"][k]
            for b, c in ax["_hist"].items():
                sparse[b] = sparse.get(b, 0) + c
            late, missed, pulses = late + ax["_late"], missed + ax["missed"], pulses + ax["pulses"]
        pooled = stats_from_hist(sparse, late, missed, pulses)
        first = windows[0]["axes"][k]
        pooled["cpu"], pooled["sched"] = first["cpu"], first["sched"]
        faults = sorted({str(w["axes"][k]["fault"]) for w in windows if w["axes"][k]["fault"]})
        pooled["fault"] = ", ".join(faults) or None
        axes.append(pooled)
    p99 = [ax["lateness_us"]["p99"] for w in windows for ax in w["axes"]]
    cpu = [w["cpu_s_per_s"] for w in windows]
    return {
        "axes": axes,
        "p99_us": {"min": min(p99), "max": max(p99)},
        "cpu_s_per_s": {"mean": sum(cpu) / len(cpu), "min": min(cpu), "max": max(cpu)},
    }


def _public(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _public(v) for k, v in doc.items() if not str(k).startswith("_")}
    if isinstance(doc, list):
        return [_public(v) for v in doc]
    return doc


def measure(args: argparse.Namespace, names: list[str]) -> dict[str, Any]:
    """Every round: each variant in turn, then cyclictest on CPU 1 and CPU 0."""
    windows: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    failed: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    cyclic: dict[str, list[Any]] = {f"cpu{c}": [] for c in parse_cpus(args.cpus)}
    load_start = os.getloadavg()[0]
    prio = axis_configs(args, (0,))[0].config.engine.realtime.sched_fifo_priority
    for r in range(args.rounds):
        for name in names:
            try:
                w = run_window(name, args)
            except RuntimeError as exc:  # an engine that did not come up in time: loaded
                print(f"aicbench axes: {name} round {r}: {exc}", file=sys.stderr)
                failed[name].append({"round": r, "error": str(exc)})
                continue
            w["round"] = r
            windows[name].append(w)
        if not args.no_cyclictest:
            for cpu in parse_cpus(args.cpus):
                c = run_cyclictest(
                    args.seconds,
                    100,
                    cpu if args.realtime else None,
                    prio if args.realtime else None,
                )
                if c is not None:
                    c.pop("_wakeups", None)
                cyclic[f"cpu{cpu}"].append(c)
    variants = {}
    for name in names:
        procs, per_proc, roles = VARIANTS[name]
        cpus = [parse_cpus(args.cpus)[r] for r in roles]
        ok = [w for w in windows[name] if clean(w, cpus, prio)]
        variants[name] = {
            "processes": procs,
            "axes_per_process": per_proc,
            "cpus": cpus if args.realtime else None,
            "windows": windows[name],
            "failed_windows": failed[name],
            "pooled": pool(windows[name]) if windows[name] else None,
            "pooled_clean": pool(ok) if ok else None,
            "clean_rounds": [w["round"] for w in ok],
        }
    return {
        "rate_hz": 10_000,
        "seconds": args.seconds,
        "rounds": args.rounds,
        "realtime": args.realtime,
        "loadavg_1min": {"start": load_start, "end": os.getloadavg()[0]},
        "variants": variants,
        "cyclictest_us": cyclic,
    }


def _table(doc: dict[str, Any]) -> str:
    head = f"{'variant':18} {'axis':>4} {'cpu':>3} {'p50':>6} {'p99':>6} {'p99.9':>7} "
    head += f"{'max':>7} {'late%':>7} {'missed':>6} {'CPU s/s':>8}  p99 per window [µs]"
    lines = [head]
    for name, v in doc["variants"].items():
        for k, ax in enumerate(v["pooled"]["axes"] if v["pooled"] else []):
            lat = ax["lateness_us"]
            per = " ".join(f"{w['axes'][k]['lateness_us']['p99']:.1f}" for w in v["windows"])
            cpu = " ".join(f"{w['cpu_s_per_s']:.2f}" for w in v["windows"]) if k == 0 else ""
            lines.append(
                f"{name:18} {k:>4} {ax['cpu']!s:>3} {lat['p50']:6.1f} {lat['p99']:6.1f} "
                f"{lat['p999']:7.1f} {lat['max']:7.1f} {100 * ax['late_fraction']:7.3f} "
                f"{ax['missed']:6d} {cpu:>8}  {per}"
            )
    for key, runs in doc["cyclictest_us"].items():
        if runs:
            lines.append(
                f"cyclictest {key}: "
                + "; ".join(
                    "n/a"
                    if c is None
                    else f"p50 {c['p50']:.0f} p99 {c['p99']:.0f} "
                    f"p99.9 {c['p999']:.0f} max {c['max']:.0f}"
                    for c in runs
                )
            )
    la = doc["loadavg_1min"]
    lines.append(f"1-min load average {la['start']:.2f} at the start, {la['end']:.2f} at the end")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    names = [n.strip() for n in str(args.variants).split(",") if n.strip()]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown or not names:
        print(
            f"aicbench axes: unknown variant(s) {unknown or names}; expected some of "
            f"{', '.join(VARIANTS)}",
            file=sys.stderr,
        )
        return 2
    if not args.seconds > 0 or args.rounds < 1:
        print(
            f"aicbench axes: --seconds must be > 0 and --rounds >= 1, got {args.seconds} "
            f"and {args.rounds}",
            file=sys.stderr,
        )
        return 2
    try:
        parse_cpus(args.cpus)
        axis_configs(args, (1,))  # a bad --config fails here, before anything starts
    except OSError as exc:
        print(
            f"aicbench axes: {args.config}: cannot read config file: {exc.strerror}",
            file=sys.stderr,
        )
        return 2
    except ValueError as exc:
        print(f"aicbench axes: {exc}", file=sys.stderr)
        return 2
    doc = measure(args, names)
    print(json.dumps(_public(doc)) if args.json else _table(doc))
    return 0
