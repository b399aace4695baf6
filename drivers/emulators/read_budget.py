"""The ecp220-isa read budget with a slow ADC (a measurement, not a test).

    python -m drivers.emulators.read_budget --adc-us 50 --reads 20000

Runs the real ecp220-isa driver on the emulated port I/O (both cards, the ADC busy for
``--adc-us`` per conversion) and reports, per ``read()``:

bus time     ``EmulatedPortIO`` on a clock that never moves by itself, so the bus time is
             ``accesses x io_cycle_ns`` (1 us, an 8-bit ISA cycle): what the read costs on
             the ISA bus alone, deterministic: 2 x (1 latch + 3 data reads) for the encoders,
             1 trigger + EOC polls + 2 result reads for the ADC.
real-ISA     bus time + accesses x ``--syscall-us`` (0.3 us, a /dev/port pread): the read's
estimate     share of the ``--period-us`` (100 us at 10 kHz) loop period on real cards.
wall time    the same driver on the monotonic clock: what the emulated read costs on this
             machine (Python register models and the busy EOC poll); p50/p99/max and the
             share of reads longer than the period.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from drivers.ecp220_isa import ECP220ISADriver
from drivers.emulators.bus import EmulatedPortIO


class _Still:
    def now_ns(self) -> int:
        return 0


class _Mono:
    def now_ns(self) -> int:
        return time.monotonic_ns()


def _driver(adc_us: float, clock: Any) -> tuple[ECP220ISADriver, EmulatedPortIO]:
    params = {
        "portio": {"backend": "emulated"},
        "emulator": {"adc_conversion_us": adc_us},
    }
    io = EmulatedPortIO(clock)
    drv = ECP220ISADriver(params, clock, portio=io)
    drv._map_emulators(io)  # a backend given to the driver gets no emulators by itself
    drv.configure()
    return drv, io


def bus_budget(adc_us: float) -> dict[str, float]:
    """Accesses, EOC polls and bus time of one read (deterministic)."""
    drv, io = _driver(adc_us, _Still())
    try:
        drv.read()  # the first conversion after configure
        a0, t0 = io.accesses, io.t_bus_ns
        drv.read()
        daq = drv.daq
        assert daq is not None
        return {
            "accesses": float(io.accesses - a0),
            "eoc_polls": float(daq.last_polls),
            "bus_us": (io.t_bus_ns - t0) / 1000,
        }
    finally:
        drv.close()


def wall_budget(adc_us: float, reads: int, period_us: float) -> dict[str, float]:
    drv, _io = _driver(adc_us, _Mono())
    took: list[float] = []
    try:
        for _ in range(reads):
            t0 = time.perf_counter_ns()
            drv.read()
            took.append((time.perf_counter_ns() - t0) / 1000)
    finally:
        drv.close()
    s = sorted(took)
    return {
        "p50_us": s[len(s) // 2],
        "p99_us": s[min(len(s) - 1, int(0.99 * len(s)))],
        "max_us": s[-1],
        "mean_us": statistics.fmean(s),
        "over_period": sum(1 for x in s if x > period_us) / len(s),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--adc-us", type=float, default=50.0)
    ap.add_argument("--reads", type=int, default=20000)
    ap.add_argument("--period-us", type=float, default=100.0)
    ap.add_argument("--syscall-us", type=float, default=0.3)
    args = ap.parse_args(argv)
    b = bus_budget(args.adc_us)
    real = b["bus_us"] + b["accesses"] * args.syscall_us
    print(
        f"ADC {args.adc_us:g} us: one read = {b['accesses']:.0f} port accesses "
        f"({b['eoc_polls']:.0f} EOC polls), {b['bus_us']:.1f} us of ISA bus time; "
        f"real-ISA estimate {real:.1f} us = {100 * real / args.period_us:.0f}% of the "
        f"{args.period_us:g} us period"
    )
    w = wall_budget(args.adc_us, args.reads, args.period_us)
    print(
        f"emulated wall time over {args.reads} reads: p50 {w['p50_us']:.1f}  p99 "
        f"{w['p99_us']:.1f}  max {w['max_us']:.0f}  mean {w['mean_us']:.1f} us; "
        f"{100 * w['over_period']:.1f}% of reads longer than the period"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
