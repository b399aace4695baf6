"""The engine status, built from its shared state (readable from any process), and the
warm-up that compiles every kernel before the schedule starts."""

from __future__ import annotations

from typing import Any

import numpy as np

from aicd.engine import kernels as K


def warm_up() -> None:
    """Compile (or load from the numba cache) every kernel the loop calls, off-schedule."""
    si, sf = K.new_state(100_000)
    ring = np.zeros((4, K.SAMPLE_WIDTH))
    d = np.zeros(16)
    si[K.I_MODE] = K.M_IDLE
    K.tick(si, sf, ring, d, d, 0, 0, 0, 0.0)
    K.mark_write(si, sf, 0)
    K.mark_edge(si, sf, 0)
    K.schedule_next(si, 0, 0)
    K.trip(si, sf, K.F_NONE, 0)


def status_from(si: Any, sf: Any, info: dict[str, Any] | None, sample_drops: int) -> dict[str, Any]:
    """The engine status built from its shared state (readable from any process)."""
    samples = int(si[K.I_SAMPLES])
    lat = K.lateness_hist(si)
    edge = K.edge_hist(si)
    mode = int(si[K.I_MODE])
    fault = int(si[K.I_FAULT])
    info = info or {}
    rt = info.get("rt", {}) or {}
    return {
        "state": K.MODE_NAMES[mode] if 0 <= mode < len(K.MODE_NAMES) else str(mode),
        "method": info.get("method"),
        "driver": info.get("driver"),
        "virtual": info.get("virtual"),
        "position_counts": int(si[K.I_Y]),
        "position_offset_counts": int(si[K.I_POS_OFFSET]),
        "enabled": bool(info.get("enabled", True)),
        "motor_counts": int(si[K.I_YM]),
        "current_a": float(sf[K.F_CUR]),
        "effort": float(sf[K.F_OUT_W]),
        "reference_counts": int(si[K.I_REF]) if si[K.I_MOVE_ACTIVE] else None,
        "t_s": int(si[K.I_T_SAMPLE]) * 1e-9,
        "samples": samples,
        "engine_heartbeat": int(si[K.I_ENGINE_HB]),
        "missed": int(si[K.I_MISSED]),
        "overruns": int(si[K.I_OVERRUNS]),
        "overrun_late_samples": int(si[K.I_OVERRUN_LATE_SAMPLES]),
        "late_samples": int(si[K.I_LATE_SAMPLES]),
        "late_fraction": (int(si[K.I_LATE_SAMPLES]) / samples) if samples else 0.0,
        "lateness_us": {
            "p50": K.percentile_from_hist(lat, 0.5),
            "p99": K.percentile_from_hist(lat, 0.99),
            "max": int(si[K.I_MAX_LATE]) / 1000.0,
        },
        "pulses": int(si[K.I_PULSES]),
        "late_pulses": int(si[K.I_LATE_PULSES]),
        "pulse_edge_error_us": {
            "p99": K.percentile_from_hist(edge, 0.99),
            "max": int(si[K.I_EDGE_MAX_ERR]) / 1000.0,
        },
        "hold_effort": float(sf[K.F_HOLD_EFFORT]),
        "hold": _hold_status(sf),
        "fault": K.FAULT_NAMES[fault] if fault else None,
        "sample_drops": sample_drops,
        "sched": rt.get("sched", "SCHED_OTHER"),
        "rt_degraded": bool(rt.get("degraded", True)),
        "rt": rt,
        "edge_phase": info.get("edge_phase"),
        "exit_reason": info.get("exit_reason", ""),
        # every kernel cell, for debugging (times in engine ns, positions in counts)
        "kernel": {name.lower(): int(si[i]) for i, name in enumerate(K.SI_NAMES)},
        "kernel_f": {
            "out": float(sf[K.F_OUT]),
            "out_written": float(sf[K.F_OUT_W]),
            "current_a": float(sf[K.F_CUR]),
            "tolerance": float(sf[K.F_TOL]),
            "error": float(sf[K.F_ERR]),
            "pid_effort": float(sf[K.F_PID_EFFORT]),
            "edge_out": float(sf[K.F_EDGE_OUT]),
        },
    }


def _hold_status(sf: Any) -> dict[str, Any]:
    """The hold (hold.py): what is held, what the law asked, the clamp, and why not."""
    effort, asked, limit = (
        float(sf[K.F_HOLD_EFFORT]),
        float(sf[K.F_HOLD_ASKED]),
        float(sf[K.F_HOLD_MAX]),
    )
    if limit == 0.0:
        state = "off (engine.hold_max = 0): a law's hold is ignored"
    elif asked == 0.0:
        state = "none"
    elif effort != asked:
        state = f"clamped to +/- hold_max {limit:g}"
    else:
        state = "on"
    return {"effort": effort, "asked": asked, "hold_max": limit, "state": state}
