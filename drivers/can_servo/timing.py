"""Pulse-edge timing of can-servo against the simulated drive (a measurement, not a test).

    python -m drivers.can_servo.timing --mode pt --sync-us 1000 --pulses 200

Each pulse is ``write_effort(e)``, a random wait of ``width_ms`` ... 2x, ``write_effort(0)``.
The host notes ``t_write`` (monotonic ns) just before the RPDO leaves; the simulated drive
logs when the new torque took effect (``t_applied``): on reception in profile torque (mode
4), at the next SYNC in cyclic synchronous torque (mode 10). Per edge::

    latency_us     = (t_applied - t_write) / 1000
    width_error_us = (fall_applied - rise_applied) - (fall_write - rise_write)

On python-can's ``virtual`` bus the latency is Python's (queue + notifier thread + GIL),
not the wire's; a real 1 Mbit/s bus adds the frame time (see docs/hardware.md).
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
import uuid
from typing import Any

import canopen

from drivers.can_servo.driver import CanServoDriver


class _Mono:
    def now_ns(self) -> int:
        return time.monotonic_ns()


def _stats(xs: list[float]) -> dict[str, float]:
    s = sorted(xs)
    return {
        "n": float(len(s)),
        "mean": statistics.fmean(s),
        "p50": s[len(s) // 2],
        "p99": s[min(len(s) - 1, int(0.99 * len(s)))],
        "max": s[-1],
        "min": s[0],
    }


def measure(
    mode: str = "pt", sync_us: int = 1000, pulses: int = 100, width_ms: float = 2.0, seed: int = 1
) -> dict[str, Any]:
    canopen.Network.NOTIFIER_SHUTDOWN_TIMEOUT = 0.0
    rng = random.Random(seed)
    params = {
        "interface": "virtual",
        "channel": f"timing-{uuid.uuid4().hex[:8]}",
        "mode": mode,
        "sync_period_us": sync_us,
        "drive_consumer_timeout_ms": 500,
        "drive_heartbeat_timeout_ms": 500,
        "tpdo_timeout_ms": 500,
        "simulated_drive": {"supports_cst": mode != "pt"},
    }
    drv = CanServoDriver(params, _Mono())
    writes: list[tuple[int, int]] = []
    try:
        drv.configure()
        drv.activate()
        sim = drv.sim
        time.sleep(0.05)  # let activation's last frames arrive before logging starts
        sim.applied.clear()
        sim.received.clear()
        for k in range(pulses):
            level = 0.5 if k % 2 == 0 else -0.5
            for effort in (level, 0.0):
                drv.write_effort(effort)
                writes.append((drv.last_write_ns, round(effort * 1000)))
                time.sleep(width_ms / 1000 * (1 + rng.random()))
        time.sleep(max(0.01, 3 * sync_us / 1e6))
        applied = list(sim.applied)
        received = list(sim.received)
    finally:
        drv.close()
    # the virtual bus loses nothing: the k-th reception is the k-th write's RPDO
    applied_at = {t_rx: t_ap for t_rx, t_ap, _p in applied}
    lat: list[float] = []
    width_err: list[float] = []
    lost = 0
    edge_t: list[tuple[int, int] | None] = []
    for (t_w, _pm), (t_rx, _pr) in zip(writes, received, strict=False):
        t_a = applied_at.get(t_rx)
        if t_a is None:
            lost += 1  # CST: overwritten by the next edge before a SYNC applied it
            edge_t.append(None)
            continue
        lat.append((t_a - t_w) / 1000)
        edge_t.append((t_w, t_a))
    for rise, fall in zip(edge_t[0::2], edge_t[1::2], strict=False):
        if rise is not None and fall is not None:
            width_err.append(((fall[1] - rise[1]) - (fall[0] - rise[0])) / 1000)
    return {
        "mode": mode,
        "sync_us": sync_us,
        "edges": len(writes),
        "received": len(received),
        "matched": len(lat),
        "lost": lost,
        "latency_us": _stats(lat) if lat else {},
        "width_error_us": _stats(width_err) if width_err else {},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=["pt", "cst"], default="pt")
    ap.add_argument("--sync-us", type=int, default=1000)
    ap.add_argument("--pulses", type=int, default=100)
    ap.add_argument("--width-ms", type=float, default=2.0)
    args = ap.parse_args(argv)
    r = measure(args.mode, args.sync_us, args.pulses, args.width_ms)
    print(
        f"mode {r['mode']}, SYNC {r['sync_us']} us, {r['edges']} edges written, "
        f"{r['received']} received, {r['matched']} applied, {r['lost']} lost"
    )
    for key in ("latency_us", "width_error_us"):
        s = r[key]
        if s:
            print(
                f"  {key}: mean {s['mean']:.0f}  p50 {s['p50']:.0f}  p99 {s['p99']:.0f}  "
                f"min {s['min']:.0f}  max {s['max']:.0f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
