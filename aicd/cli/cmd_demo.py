"""``aicd demo --config PATH``: simulated moves of the configured law from a cold start,
in virtual time (AIC with the default config).

Runs the real engine (the same kernels and figure-17 loop the daemon runs) in this
process on a virtual clock against the configured simulated plant: for a trainable law
(AIC) the open-loop training pulses that build the map, then each reference as the
source's per-pulse records ``[r, y_i, e_i, p, δ, e_f, t_f]`` and the settle. Any law of
the registry (``controller.method``) runs. Needs the ``sim`` driver (its ``clock``
setting is ignored: the demo is always virtual time).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from aicd.config import DEFAULT_CONFIG

_LABELS = {"aic": "AIC"}  # how the header names a law (the README shows it)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config (sim driver)")
    parser.add_argument(
        "--references",
        default="2000,0,137,-450",
        help="comma-separated references in load counts (default 2000,0,137,-450)",
    )
    parser.add_argument("--tolerance", type=float, default=1.0, help="tolerance [counts]")
    parser.add_argument("--json", action="store_true", help="print every event as JSON lines")


def _refs(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        part = part.strip()
        if part:
            out.append(int(part))
    if not out:
        raise ValueError("no references")
    return out


def run(args: argparse.Namespace) -> int:
    from aicd.config import load_config
    from aicd.configfile import ConfigError
    from aicd.control.registry import plugin
    from aicd.engine.link import LocalEngineLink

    try:
        loaded = load_config(args.config)
        refs = _refs(args.references)
    except (ConfigError, ValueError) as exc:
        print(f"aicd demo: {exc}", file=sys.stderr)
        return 2
    cfg = loaded.config
    if cfg.driver.name != "sim":
        print(f"aicd demo: needs the sim driver, {args.config} names {cfg.driver.name!r}")
        return 2
    if not args.tolerance >= 0:
        print("aicd demo: --tolerance must be >= 0", file=sys.stderr)
        return 2
    wall0 = time.perf_counter()
    link = LocalEngineLink(loaded, fast=True, samples=False)
    link.start()
    p = cfg.driver.params
    method = cfg.controller.method
    say = _Printer(args.json)
    say.line(
        f"aicd demo: simulated plant {p.get('preset', 'ecp220')} (seed {p.get('seed', 0)}), "
        f"{cfg.engine.sample_rate_hz} Hz, {_LABELS.get(method, method)} from a cold start, "
        "virtual time"
    )
    rc = 0
    try:
        if plugin(method).kind == "trainable":
            say.line("training (open loop): pulse p [us] -> displacement d [counts]")
            train: dict[str, Any] = {"cmd": "map.train", "id": "train"}
            if method != "aic":  # the engine's train defaults to aic
                train["method"] = method
            link.post(train)
            link.run()
            rc |= say.events(link.poll_events(1_000_000))
        m = link.current_map()
        if m is not None and not args.json:
            d, pp = m.get("d_counts", []), m.get("p_us", [])
            say.line(
                "map d -> p:  " + ", ".join(f"{a:g}->{b:.0f}" for a, b in zip(d, pp, strict=False))
            )
        for i, r in enumerate(refs):
            say.line(f"move {i + 1}: reference {r} counts, tolerance {args.tolerance:g}")
            link.post(
                {"cmd": "move", "id": f"move{i + 1}", "reference": r, "tolerance": args.tolerance}
            )
            link.run()
            rc |= say.events(link.poll_events(1_000_000))
    finally:
        link.stop()
    wall = time.perf_counter() - wall0
    sim = link.now_s
    say.line(
        f"{sim:.3f} s simulated in {wall:.2f} s wall ({sim / wall:.0f}x real time, "
        "including compilation)"
    )
    return rc


class _Printer:
    def __init__(self, as_json: bool) -> None:
        self.as_json = as_json

    def line(self, text: str) -> None:
        if not self.as_json:
            print(text)

    def events(self, evs: list[dict[str, Any]]) -> int:
        rc = 0
        for ev in evs:
            kind = ev.get("ev")
            if self.as_json:
                if kind in ("pulse", "done", "fault", "error"):
                    print(json.dumps(ev))
                continue
            if kind == "pulse" and ev.get("training"):
                print(f"  p = {ev['p_us']:>10.0f} us  ->  d = {ev['delta']:>7d} counts")
            elif kind == "pulse":
                late = "  LATE (not learned)" if ev.get("late") else ""
                print(
                    f"  pulse: r={ev['r']} y_i={ev['y_i']} e_i={ev['e_i']:g} "
                    f"p={ev['p_us']:.1f} us delta={ev['delta']} e_f={ev['e_f']:g} "
                    f"t_f={ev['t_f_s']:.4f} s{late}"
                )
            elif kind == "done" and "reference" in ev:
                st = ev["settling_s"]
                settle = f"{st:.4f} s" if st is not None else "n/a"
                verdict = "met" if ev["met"] else f"NOT met ({ev['reason']})"
                print(
                    f"  settled: {verdict} in {ev['pulses']} pulses, y = {ev['y']}, "
                    f"settling time {settle}"
                )
                rc |= 0 if ev["met"] else 1
            elif kind == "done" and not ev.get("met"):
                print(f"  training failed: {ev.get('reason')}")
                rc = 1
            elif kind in ("fault", "error"):
                print(f"  {kind}: {ev.get('reason') or ''} {ev.get('detail') or ev.get('message')}")
                rc = 1
        return rc
