"""Pulse-edge timing of can-servo against the simulated drive (a measurement, not a test).

    python -m drivers.can_servo.timing --mode pt --sync-us 1000 --pulses 200 [--slope S]

Each pulse is ``write_effort(+-0.5)``, a random wait of ``width_ms`` ... 2x,
``write_effort(0)``, the same random wait. The host notes ``t_write`` (monotonic ns) just
before the RPDO leaves; the simulated drive logs when the torque starts to change
(``t_applied``): on reception in profile torque (mode 4), at the next SYNC in cyclic
synchronous torque (mode 10). In PT the drive then ramps at the torque slope 0x6087, which
the driver writes: ``--slope S`` per-mille/s (e35's default is 10000), or the largest the
drive takes (``--slope max``, the driver's default). Per edge and per pulse::

    latency_us        = (t_applied - t_write) / 1000
    reach_us          = (t_target_reached - t_write) / 1000   (edges whose ramp ends before
                                                              the next edge; others: "cut")
    width_error_us    = (fall_applied - rise_applied) - (fall_write - rise_write)
    impulse_error_pct = 100 * (integral of applied torque from rise write to the next pulse's
                        rise write - permille * (fall_write - rise_write)) / that product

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
from drivers.can_servo.sim_torque import end_ns, impulse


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
    mode: str = "pt",
    sync_us: int = 1000,
    pulses: int = 100,
    width_ms: float = 2.0,
    seed: int = 1,
    slope: int | None = None,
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
        "torque_slope_permille_per_s": slope,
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
            wait_s = width_ms / 1000 * (1 + rng.random())
            for effort in (level, 0.0):
                drv.write_effort(effort)
                writes.append((drv.last_write_ns, round(effort * 1000)))
                time.sleep(wait_s)
        time.sleep(max(0.01, 3 * sync_us / 1e6))
        applied = list(sim.applied)
        received = list(sim.received)
        segments = list(sim.ramp.segments)
        slope_used = drv.setup.torque_slope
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
    seg_at = {seg.t0_ns: seg for seg in segments}
    reach: list[float] = []
    cut = 0
    for k, edge in enumerate(edge_t):
        seg = seg_at.get(edge[1]) if edge is not None else None
        if edge is None or seg is None:
            continue
        nxt = writes[k + 1][0] if k + 1 < len(writes) else None
        if nxt is not None and end_ns(seg) > nxt:
            cut += 1
        else:
            reach.append((end_ns(seg) - edge[0]) / 1000)
    imp_err: list[float] = []
    for k in range(0, len(writes) - 2, 2):
        (t_rise, permille), (t_fall, _z) = writes[k], writes[k + 1]
        commanded = permille * (t_fall - t_rise) / 1e9
        got = impulse(segments, t_rise, writes[k + 2][0])
        imp_err.append(100 * (got - commanded) / commanded)
    return {
        "mode": mode,
        "sync_us": sync_us,
        "torque_slope": slope_used,
        "edges": len(writes),
        "received": len(received),
        "matched": len(lat),
        "lost": lost,
        "cut": cut,
        "latency_us": _stats(lat) if lat else {},
        "reach_us": _stats(reach) if reach else {},
        "width_error_us": _stats(width_err) if width_err else {},
        "impulse_error_pct": _stats(imp_err) if imp_err else {},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=["pt", "cst"], default="pt")
    ap.add_argument("--sync-us", type=int, default=1000)
    ap.add_argument("--pulses", type=int, default=100)
    ap.add_argument("--width-ms", type=float, default=2.0)
    ap.add_argument("--slope", default="max", help="PT torque slope 0x6087, per-mille/s")
    args = ap.parse_args(argv)
    slope = None if args.slope == "max" else int(args.slope)
    r = measure(args.mode, args.sync_us, args.pulses, args.width_ms, slope=slope)
    print(
        f"mode {r['mode']}, SYNC {r['sync_us']} us, torque slope {r['torque_slope']}, "
        f"{r['edges']} edges written, {r['received']} received, {r['matched']} applied, "
        f"{r['lost']} lost, {r['cut']} ramps cut by the next edge"
    )
    for key in ("latency_us", "reach_us", "width_error_us", "impulse_error_pct"):
        s = r[key]
        if s:
            print(
                f"  {key}: mean {s['mean']:.1f}  p50 {s['p50']:.1f}  p99 {s['p99']:.1f}  "
                f"min {s['min']:.1f}  max {s['max']:.1f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
