"""``aicbench axes``: the prototype two-axis loop (virtual time), its safety, the figures'
arithmetic, and the JSON of one very short real run."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import pytest

from aicd.bench import axes
from aicd.bench.axes_loop import AxesLoop, build_axes, close_axes, stats_from_hist
from aicd.config import DEFAULT_CONFIG, LoadedConfig, load_config_text
from aicd.engine import kernels as K
from aicd.engine.clock import VirtualClock
from aicd.engine.engine import Engine
from drivers.sim.driver import SimDriver


def virtual_configs(n: int, **engine: Any) -> list[LoadedConfig]:
    base = load_config_text(DEFAULT_CONFIG.read_text(), str(DEFAULT_CONFIG))
    out = []
    for k in range(n):
        raw = json.loads(json.dumps(base.raw, default=str))
        raw["driver"]["params"].update({"clock": "virtual", "seed": 1 + k})
        raw["engine"].update(engine if k == n - 1 else {})
        out.append(load_config_text(json.dumps(raw), "<test>"))
    return out


def sim(eng: Engine) -> SimDriver:
    assert isinstance(eng.driver, SimDriver)
    return eng.driver


def test_two_axes_tick_alike_pulse_and_end_at_zero() -> None:
    clock = VirtualClock()
    engines = build_axes(virtual_configs(2), clock)
    loop = AxesLoop(engines, clock, [2_000.0, -1_000.0], guard_ns=0)  # net forward
    loop.start()
    y0 = [int(e.si[K.I_Y]) for e in engines]
    loop.run(5_000)  # 0.5 s of virtual time
    si = [e.si for e in engines]
    assert [int(s[K.I_SAMPLES]) for s in si] == [5_000, 5_000]
    for s in si:
        assert int(K.lateness_hist(s)[0]) == 5_000  # virtual time: every sample on time
        assert int(s[K.I_MISSED]) == 0
        # each pulse settled (200 samples) and the next was armed: several ended by an edge
        assert int(s[K.I_EDGE_COUNT]) >= 4
        assert int(s[K.I_EDGE_COUNT]) >= int(s[K.I_PULSES]) - 1
    for s, y in zip(si, y0, strict=True):
        assert int(s[K.I_Y]) > y  # the pulses moved each load, each its own plant
    assert loop.fault_axis == -1
    close_axes(engines)
    for e in engines:
        assert sim(e).effort == 0.0
        assert K.MODE_NAMES[int(e.si[K.I_MODE])] == "stopped"


def test_stopping_mid_pulse_leaves_every_axis_at_zero() -> None:
    clock = VirtualClock()
    engines = build_axes(virtual_configs(2), clock)
    loop = AxesLoop(engines, clock, [5_000.0], guard_ns=0)  # 5 ms = 50 samples on
    loop.start()
    loop.run(20)  # the pulses started at sample 2 (pulse_lead_samples)
    assert loop.out_at_stop == [1.0, 1.0]
    assert [sim(e).effort for e in engines] == [1.0, 1.0]
    close_axes(engines)
    assert [sim(e).effort for e in engines] == [0.0, 0.0]
    assert [float(e.sf[K.F_OUT_W]) for e in engines] == [0.0, 0.0]


def test_one_axis_fault_zeroes_every_axis_at_once() -> None:
    clock = VirtualClock()
    # axis 1's soft limit is 5 counts away: its first pulse trips it; axis 0 is mid-pulse
    engines = build_axes(virtual_configs(2, soft_limit_max_counts=5), clock)
    loop = AxesLoop(engines, clock, [50_000.0], guard_ns=0)
    loop.start()
    loop.run(300)  # 30 ms: inside axis 0's 50 ms pulse
    assert loop.fault_axis == 1
    for e in engines:
        assert K.MODE_NAMES[int(e.si[K.I_MODE])] == "fault"
        assert K.FAULT_NAMES[int(e.si[K.I_FAULT])] == "soft_limit"
        assert sim(e).effort == 0.0  # before any close: the trip wrote the zero
        assert int(e.si[K.I_EDGE_COUNT]) == 0  # no pulse ended on its own: it was cut
    close_axes(engines)


def test_bad_loop_arguments_are_refused() -> None:
    clock = VirtualClock()
    engines = build_axes(virtual_configs(1), clock)
    try:
        with pytest.raises(ValueError, match="at least one axis"):
            AxesLoop([], clock, [100.0], guard_ns=0)
        with pytest.raises(ValueError, match="free of zeros"):
            AxesLoop(engines, clock, [100.0, 0.0], guard_ns=0)
        assert int(engines[0].si[K.I_SAMPLES]) == 0  # nothing ran
    finally:
        close_axes(engines)


def test_figures_from_a_known_histogram() -> None:
    # 1000 samples: 900 at 1.0-1.1 µs (bin 10), 95 at 5.0-5.1 µs, 5 at 200.0-200.1 µs
    st = stats_from_hist({10: 900, 50: 95, 2000: 5}, late=5, missed=3, pulses=7)
    assert st["samples"] == 1000
    assert st["lateness_us"] == {"p50": 1.1, "p99": 5.1, "p999": 200.1, "max": 200.1}
    assert st["late_fraction"] == 0.005
    assert (st["missed"], st["pulses"]) == (3, 7)
    pooled = axes.pool(
        [
            {"cpu_s_per_s": 0.5, "axes": [dict(st, cpu=1, sched="x", fault=None)]},
            {"cpu_s_per_s": 0.7, "axes": [dict(st, cpu=1, sched="x", fault=None)]},
        ]
    )
    assert pooled["axes"][0]["samples"] == 2000
    assert pooled["axes"][0]["missed"] == 6
    assert pooled["axes"][0]["lateness_us"] == st["lateness_us"]  # same shape, twice the count
    assert pooled["axes"][0]["fault"] is None
    assert pooled["cpu_s_per_s"] == {"mean": pytest.approx(0.6), "min": 0.5, "max": 0.7}


def cli_args(**kw: Any) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    axes.add_arguments(parser)
    ns = parser.parse_args([])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"variants": "engine_1axis,three_axes"}, "unknown variant(s) ['three_axes']"),
        ({"seconds": 0.0}, "--seconds must be > 0"),
        ({"rounds": 0}, "--rounds >= 1"),
        ({"config": "/nonexistent/aicd.yaml"}, "/nonexistent/aicd.yaml"),
        ({"cpus": "1"}, "--cpus must be two CPU numbers like '1,0', got '1'"),
        ({"cpus": "1,1"}, "--cpus must name two different CPUs"),
        ({"cpus": "0,4096"}, "--cpus must name two different CPUs"),
    ],
)
def test_bad_command_line_is_a_usage_error(
    kw: dict[str, Any], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert axes.run(cli_args(**kw)) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "expected" in err or "must" in err or "cannot read" in err


def test_a_short_real_run_prints_every_field(capsys: pytest.CaptureFixture[str]) -> None:
    args = cli_args(
        variants="engine_1axis,proto_2axes",
        seconds=0.1,
        rounds=1,
        realtime=False,
        no_cyclictest=True,
        json=True,
    )
    assert axes.run(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {
        "rate_hz", "seconds", "rounds", "realtime", "loadavg_1min", "variants", "cyclictest_us",
    }  # fmt: skip
    assert set(doc["variants"]) == {"engine_1axis", "proto_2axes"}
    assert doc["cyclictest_us"] == {"cpu1": [], "cpu0": []}  # --cpus 1,0 (the default)
    for name, v in doc["variants"].items():
        n_axes = 2 if name == "proto_2axes" else 1
        assert set(v) == {
            "processes", "axes_per_process", "cpus", "windows", "failed_windows", "pooled",
            "pooled_clean", "clean_rounds",
        }  # fmt: skip
        assert v["failed_windows"] == []
        assert v["cpus"] is None  # --no-realtime: nothing pinned
        assert len(v["windows"]) == 1
        w = v["windows"][0]
        assert set(w) == set(axes.WINDOW_FIELDS)
        for t in w["foreign_rt"]:
            assert set(t) == {"comm", "tid", "prio", "cpus"}
        assert w["cpu_s_per_s"] >= 0.0
        assert len(w["axes"]) == len(v["pooled"]["axes"]) == n_axes
        for ax in w["axes"] + v["pooled"]["axes"]:
            assert set(ax) == set(axes.AXIS_FIELDS)
            assert ax["samples"] > 0
            lat = ax["lateness_us"]
            assert set(lat) == {"p50", "p99", "p999", "max"}
            assert lat["p50"] <= lat["p99"] <= lat["p999"] <= lat["max"]
            assert 0.0 <= ax["late_fraction"] <= 1.0
            assert ax["sched"] == "SCHED_OTHER"
            assert ax["fault"] is None
        assert not math.isnan(v["pooled"]["p99_us"]["max"])
    proto = doc["variants"]["proto_2axes"]["windows"][0]["axes"]
    assert proto[0]["samples"] == proto[1]["samples"]  # one loop: both axes every sample


def test_a_window_is_clean_only_without_foreign_realtime_work_at_our_priority() -> None:
    other_engine = {"comm": "python", "tid": 7, "prio": 80, "cpus": [1]}
    low = {"comm": "python", "tid": 8, "prio": 10, "cpus": [0, 1]}
    assert axes.clean({"foreign_rt": [low]}, [1], 80)  # preempted by the engine
    assert not axes.clean({"foreign_rt": [low, other_engine]}, [1], 80)
    assert axes.clean({"foreign_rt": [other_engine]}, [0], 80)  # another CPU
    assert not axes.clean({"foreign_rt": [other_engine]}, [0, 1], 80)
