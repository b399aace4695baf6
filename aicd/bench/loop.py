"""``aicbench loop``: the engine's real-time sampling loop against cyclictest, same machine.

What runs (one command, sequentially so the two never compete for the CPU):

1. The engine in its own process (:class:`~aicd.engine.link.ProcessEngineLink`, exactly
   what the daemon starts) on the simulated plant in real time, for ``--seconds``,
   applying an open-loop pulse pattern (``111, -111, 50, -50, 1234.5, -1234.5, 300,
   -300`` µs, each followed by the 200-sample settle) while this process plays the
   supervisor: heartbeat, events and the 10 kS/s sample stream drained every 10 ms.
   With ``--load socket`` a second pair of processes hammers a local Unix socket with
   JSON requests flat out (the daemon's socket server stand-in); with ``--load busy`` a
   second process does JSON work flat out. Neither is pinned. ``--load web`` is another
   command: the whole daemon with and without a browser on ``aicd web``
   (:mod:`aicd.bench.webload`).
2. ``cyclictest`` (rt-tests) for the same time, one thread, the same 100 µs interval,
   on the same CPU, at the same SCHED_FIFO priority (``--realtime``) or SCHED_OTHER,
   with the same load running; its latency histogram gives the reference figures.
3. :mod:`aicd.bench.edge_probe` for the same time, same CPU, same real-time set-up and
   load: the engine's clock timing edges with nothing else running, i.e. the best edge
   timing the host allows during this command (the reference for pulse-edge error).

Printed (``--json``)::

    {"rate_hz", "samples", "sched", "lateness_us": {"p50","p99","p999","max"},
     "late_fraction", "missed",
     "pulse_edge_error_us": {"p50","p99","max","late_5us_fraction"},
     "cyclictest_us": {"p50","p99","p999","max","late_fraction"} | null,
     "edge_reference_us": {"edges","p50","p99","max","late_5us_fraction"} | null}

``lateness`` = wake-up time of a sample minus its deadline; ``late_fraction`` = share of
samples more than one period late; ``missed`` = deadlines skipped after an overrun
(cyclictest skips them too and does not count them). Percentiles are upper edges of
100 ns bins (engine) and 1 µs bins (cyclictest).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from aicd.bench.edge_probe import summarise as summarise_edges
from aicd.config import DEFAULT_CONFIG, load_config_text
from aicd.engine import kernels as K

EDGE_5US_BIN = 5_000 // K.HIST_BIN_NS  # first bin of edges 5 µs or more late
PATTERN_US = [111.0, -111.0, 50.0, -50.0, 1234.5, -1234.5, 300.0, -300.0]

_SOCKET_SERVER = r"""
import json, os, socket, sys
path = sys.argv[1]
srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
srv.bind(path); srv.listen(4)
conn, _ = srv.accept()
f = conn.makefile("rwb")
for line in f:
    req = json.loads(line)
    resp = {"jsonrpc": "2.0", "id": req["id"], "result": {"state": "idle",
            "samples": list(range(50)), "echo": req["params"]}}
    f.write((json.dumps(resp) + "\n").encode()); f.flush()
"""

_SOCKET_CLIENT = r"""
import json, socket, sys, time
path = sys.argv[1]
for _ in range(200):
    try:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM); s.connect(path); break
    except OSError:
        time.sleep(0.01)
f = s.makefile("rwb")
i = 0
while True:
    i += 1
    req = {"jsonrpc": "2.0", "id": i, "method": "status", "params": {"i": i, "pad": "x" * 200}}
    f.write((json.dumps(req) + "\n").encode()); f.flush()
    json.loads(f.readline())
"""

_BUSY = r"""
import json
doc = {"a": list(range(1000)), "b": {"c": "x" * 1000}}
while True:
    json.loads(json.dumps(doc))
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each run [s]")
    parser.add_argument(
        "--realtime", action="store_true", help="SCHED_FIFO, mlockall, pinning (as configured)"
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON only")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config (sim driver)")
    parser.add_argument(
        "--load",
        choices=("none", "socket", "busy", "web"),
        default="none",
        help="a second process hammering a local socket, or busy with JSON work; web: "
        "the whole daemon with and without a headless browser on 'aicd web' (see "
        "aicd.bench.webload)",
    )
    parser.add_argument("--no-cyclictest", action="store_true", help="skip the cyclictest run")
    parser.add_argument(
        "--no-edge-probe", action="store_true", help="skip the bare edge-timing reference run"
    )
    parser.add_argument(
        "--edge-phase-ab",
        action="store_true",
        help="alternate pattern commands with and without edge-phase placement and print "
        "each group's pulse-edge figures (edge_phase_ab)",
    )
    parser.add_argument(
        "--spin-us", type=float, default=None, help="override engine.realtime.spin_us"
    )
    parser.add_argument(
        "--watchdog-ms",
        type=float,
        default=1000.0,
        help="engine watchdog for this run (this VM stalls processes for up to ~120 ms)",
    )


class _Load:
    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.procs: list[subprocess.Popen[bytes]] = []
        self.tmp = tempfile.mkdtemp(prefix="aicbench-loop-")

    def start(self) -> None:
        py = sys.executable
        if self.kind == "socket":
            path = os.path.join(self.tmp, "s.sock")
            self.procs.append(subprocess.Popen([py, "-c", _SOCKET_SERVER, path]))
            self.procs.append(subprocess.Popen([py, "-c", _SOCKET_CLIENT, path]))
        elif self.kind == "busy":
            self.procs.append(subprocess.Popen([py, "-c", _BUSY]))

    def stop(self) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
        self.procs = []
        shutil.rmtree(self.tmp, ignore_errors=True)


def realtime_config(args: argparse.Namespace) -> Any:
    """``--config`` in real time, with this run's ``--watchdog-ms`` and ``--spin-us``."""
    text = Path(args.config).read_text().replace("clock: virtual", "clock: realtime")
    loaded = load_config_text(text, args.config)
    raw = json.loads(json.dumps(loaded.raw))
    raw.setdefault("engine", {})["watchdog_ms"] = args.watchdog_ms
    if args.spin_us is not None:
        raw["engine"].setdefault("realtime", {})["spin_us"] = args.spin_us
    return load_config_text(json.dumps(raw), args.config)


def run_engine(args: argparse.Namespace) -> dict[str, Any]:
    from aicd.engine.link import ProcessEngineLink

    loaded = realtime_config(args)
    if loaded.config.driver.name != "sim":
        raise SystemExit("aicbench loop: the config must use the sim driver")
    link = ProcessEngineLink(loaded, realtime=args.realtime)
    link.start()
    pulses = 0
    late = 0
    placed_by_id: dict[str, bool] = {}
    groups: dict[bool, list[int]] = {True: [], False: []}  # edge errors [ns], --edge-phase-ab

    def pattern(n: int) -> dict[str, Any]:
        # --edge-phase-ab: odd commands start at once, even ones are placed
        cid = f"p{n}"
        placed_by_id[cid] = not (args.edge_phase_ab and n % 2)
        return {
            "cmd": "pulses",
            "id": cid,
            "pulses_us": PATTERN_US,
            "edge_phase": placed_by_id[cid],
        }

    try:
        t_end = time.monotonic() + args.seconds
        link.post(pattern(0))
        n = 1
        while time.monotonic() < t_end:
            link.heartbeat()
            for ev in link.poll_events(10_000):
                if ev.get("ev") == "pulse":
                    pulses += 1
                    late += bool(ev.get("late"))
                    if args.edge_phase_ab:
                        err_ns = round(float(ev["edge_error_us"]) * 1000)
                        groups[placed_by_id[ev["cmd_id"]]].append(err_ns)
                elif ev.get("ev") == "done":
                    link.post(pattern(n))
                    n += 1
                elif ev.get("ev") == "fault":
                    print(f"aicbench loop: engine fault: {ev}", file=sys.stderr)
            link.read_samples(1_000_000)
            time.sleep(0.01)
        si = link.channels.si.copy()
        st = link.status()
    finally:
        link.stop()
    lat = K.lateness_hist(si)
    edge = K.edge_hist(si)
    samples = int(si[K.I_SAMPLES])
    res: dict[str, Any] = {
        "rate_hz": loaded.config.engine.sample_rate_hz,
        "samples": samples,
        "sched": st["sched"],
        "lateness_us": {
            "p50": K.percentile_from_hist(lat, 0.5),
            "p99": K.percentile_from_hist(lat, 0.99),
            "p999": K.percentile_from_hist(lat, 0.999),
            "max": int(si[K.I_MAX_LATE]) / 1000.0,
        },
        "late_fraction": int(si[K.I_LATE_SAMPLES]) / samples if samples else 0.0,
        "missed": int(si[K.I_MISSED]),
        "pulse_edge_error_us": {
            "p50": K.percentile_from_hist(edge, 0.5),
            "p99": K.percentile_from_hist(edge, 0.99),
            "max": int(si[K.I_EDGE_MAX_ERR]) / 1000.0,
            "late_5us_fraction": int(edge[EDGE_5US_BIN:].sum()) / max(1, int(edge.sum())),
        },
        "_overruns": int(si[K.I_OVERRUNS]),
        "_overrun_late": int(si[K.I_OVERRUN_LATE_SAMPLES]),
        "_pulses": pulses,
        "_late_pulses": late,
        "_rt": st.get("rt"),
        "_edge_phase": st.get("edge_phase"),
        "_sample_drops": st.get("sample_drops"),
    }
    if args.edge_phase_ab:  # only when asked: the agreed keys otherwise
        res["edge_phase_ab"] = {
            name: summarise_edges(np.array(groups[g], dtype=np.int64))
            for name, g in (("placed", True), ("unplaced", False))
        }
    return res


def run_cyclictest(
    seconds: float, interval_us: int, cpu: int | None, prio: int | None
) -> dict[str, Any] | None:
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    cmd = [exe, "-q", "-t", "1", "-i", str(interval_us), "-D", f"{max(1, int(seconds))}"]
    cmd += ["-h", "20000"]
    if cpu is not None:
        cmd += ["-a", str(cpu)]
    if prio:
        cmd += ["-p", str(prio), "-m"]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 30).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    return parse_cyclictest_histogram(out, interval_us)


def parse_cyclictest_histogram(text: str, interval_us: int) -> dict[str, Any] | None:
    """p50/p99/p999 (1 µs bins), max and the share of wake-ups later than one interval."""
    hist: dict[int, int] = {}
    overflows = 0
    max_us = None
    for line in text.splitlines():
        if line.startswith("#"):
            if "Histogram Overflows" in line:
                overflows = int(line.split(":")[1].split()[0])
            elif "Max Latencies" in line:
                max_us = float(line.split(":")[1].split()[0])
            continue
        parts = line.split()
        if len(parts) >= 2 and parts[0].isdigit():
            hist[int(parts[0])] = int(parts[1])
    total = sum(hist.values()) + overflows
    if total == 0:
        return None

    def q(frac: float) -> float:
        need = frac * total
        c = 0
        for us in sorted(hist):
            c += hist[us]
            if c >= need:
                return float(us + 1)
        return float(max_us or 20000)

    late = sum(n for us, n in hist.items() if us > interval_us) + overflows
    return {
        "p50": q(0.5),
        "p99": q(0.99),
        "p999": q(0.999),
        "max": max_us if max_us is not None else float(max(hist)),
        "late_fraction": late / total,
        "_wakeups": total,
    }


def run_edge_probe(args: argparse.Namespace) -> dict[str, Any] | None:
    """:mod:`aicd.bench.edge_probe` in its own process (it sets itself real-time)."""
    cmd = [sys.executable, "-m", "aicd.bench.edge_probe", "--seconds", str(args.seconds)]
    cmd += ["--config", str(args.config)] + (["--realtime"] if args.realtime else [])
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.seconds + 60)
        res: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    except (OSError, subprocess.TimeoutExpired, ValueError, IndexError):
        return None
    res.pop("sched", None)
    return res


def cpu_times() -> list[int]:
    try:
        with open("/proc/stat") as f:
            return [int(v) for v in f.readline().split()[1:]]
    except OSError:
        return []


def steal_fraction(a: list[int], b: list[int]) -> float | None:
    """Share of CPU time the hypervisor gave to others (``steal``) between two samples."""
    if len(a) < 8 or len(b) < 8:
        return None
    d = [y - x for x, y in zip(a, b, strict=False)]
    total = sum(d[:8])
    return d[7] / total if total > 0 else None


def run(args: argparse.Namespace) -> int:
    if not args.seconds > 0:
        print("aicbench loop: --seconds must be > 0", file=sys.stderr)
        return 2
    if args.load == "web":
        from aicd.bench import webload

        return webload.run(args)
    loaded = realtime_config(args)
    ecfg = loaded.config.engine
    load = _Load(args.load)
    load.start()
    cpu0 = cpu_times()
    load0 = os.getloadavg()[0]
    try:
        res = run_engine(args)
        res["_steal"] = steal_fraction(cpu0, cpu_times())
        res["_loadavg"] = load0
        cyc = None
        if not args.no_cyclictest:
            cyc = run_cyclictest(
                args.seconds,
                1_000_000 // ecfg.sample_rate_hz,
                ecfg.realtime.cpu if args.realtime else None,
                ecfg.realtime.sched_fifo_priority if args.realtime else None,
            )
        probe = None
        if not args.no_edge_probe:
            probe = run_edge_probe(args)
    finally:
        load.stop()
    wakeups = None
    if cyc is not None:
        wakeups = cyc.pop("_wakeups")
    res["cyclictest_us"] = cyc
    res["edge_reference_us"] = probe
    public = {k: v for k, v in res.items() if not k.startswith("_")}
    if args.json:
        print(json.dumps(public))
    else:
        print(json.dumps(public, indent=2))
        print(
            f"pulses {res['_pulses']} (late {res['_late_pulses']}), "
            f"overruns {res['_overruns']} ({res['_overrun_late']} of them > 1 period late), "
            f"sample drops {res['_sample_drops']}, load {args.load}, "
            f"1-min load average {res['_loadavg']:.2f}, CPU steal during the engine run "
            f"{'n/a' if res['_steal'] is None else format(res['_steal'], '.1%')}, "
            f"cyclictest wake-ups {wakeups} of {int(args.seconds * ecfg.sample_rate_hz)} "
            f"(the rest it skipped, like the engine's 'missed'), "
            f"rt {json.dumps(res['_rt'])}, edge phase map {json.dumps(res['_edge_phase'])}"
        )
    return 0
