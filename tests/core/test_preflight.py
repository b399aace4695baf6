"""`aicd check` and `aicd run` refuse what cannot run or is unsafe (failure 8 of issue
11): an unknown sim preset, a CPU the host lacks, a priority above the unit's
LimitRTPRIO; and they warn on each disabled trip."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from aicd.cli.aicd_main import main
from aicd.cli.preflight import preflight, unit_limit_rtprio
from aicd.config import load_config

SHIPPED_UNIT = Path(__file__).resolve().parents[2] / "systemd" / "aicd.service"


def write(tmp_path: Path, engine: str = "", preset: str = "ecp220", cpu: str = "null") -> Path:
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        f"driver:\n  name: sim\n  params:\n    preset: {preset}\n"
        f"engine:\n  realtime:\n    cpu: {cpu}\n{engine}"
    )
    return cfg


def test_unknown_preset_is_refused_with_the_known_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = write(tmp_path, preset="nope")
    assert main(["check", "--config", str(cfg), "--unit", str(SHIPPED_UNIT)]) == 1
    err = capsys.readouterr().err
    assert f"{cfg}:4: driver.params.preset: plant preset 'nope'" in err
    assert "'ecp220'" in err and "'ecp220-light'" in err
    assert f"aicd check: {cfg}: invalid" in err


def test_disabled_trips_warn_one_each(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    trips = "  watchdog_ms: 0\n  runaway_counts: 0\n  max_jump_counts: 0\n"
    cfg = write(tmp_path, engine=trips)
    assert main(["check", "--config", str(cfg), "--unit", str(SHIPPED_UNIT)]) == 0
    out = capsys.readouterr()
    warnings = [x for x in out.err.splitlines() if x.startswith("warning: ")]
    assert warnings == [
        f"warning: {cfg}:8: engine.watchdog_ms: 0 = off: the supervisor-heartbeat trip is off: "
        "a dead or stuck supervisor leaves the output as it is",
        f"warning: {cfg}:9: engine.runaway_counts: 0 = off: the runaway trip is off: motion "
        "with no command is not stopped",
        f"warning: {cfg}:10: engine.max_jump_counts: 0 = off: the encoder-jump trip is off: "
        "an impossible position change is not a fault",
    ]
    assert "ok (driver sim" in out.out and "3 warning(s)" in out.out


def test_a_cpu_beyond_the_host_is_refused(tmp_path: Path) -> None:
    beyond = max(os.sched_getaffinity(0)) + 5
    cfg = write(tmp_path, cpu=str(beyond))
    [err] = preflight(load_config(cfg), SHIPPED_UNIT).errors
    assert err.startswith(f"{cfg}:7: engine.realtime.cpu: CPU {beyond} is not available")
    assert str(sorted(os.sched_getaffinity(0))) in err


def test_priority_above_the_units_limit_is_refused(tmp_path: Path) -> None:
    cfg = write(tmp_path, cpu="null\n    sched_fifo_priority: 99")
    assert unit_limit_rtprio(SHIPPED_UNIT) == 90
    found = preflight(load_config(cfg), SHIPPED_UNIT)
    [err] = found.errors
    assert "engine.realtime.sched_fifo_priority: priority 99 is above LimitRTPRIO=90" in err
    assert f"priorities checked against {SHIPPED_UNIT} (LimitRTPRIO=90)" in found.notes
    # a drop-in that raises the limit makes it fine (the last LimitRTPRIO wins)
    unit = tmp_path / "aicd.service"
    unit.write_text("[Service]\nLimitRTPRIO=90\n")
    (tmp_path / "aicd.service.d").mkdir()
    (tmp_path / "aicd.service.d" / "rt.conf").write_text("[Service]\nLimitRTPRIO=99\n")
    assert unit_limit_rtprio(unit) == 99
    assert preflight(load_config(cfg), unit).errors == []


def test_run_refuses_what_check_refuses_before_touching_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = write(tmp_path, preset="nope")
    sock, state = tmp_path / "s", tmp_path / "state"
    assert (
        main(["run", "--config", str(cfg), "--socket", str(sock), "--state-dir", str(state)]) == 2
    )
    err = capsys.readouterr().err
    assert "driver.params.preset: plant preset 'nope'" in err
    assert "refused by the start-up checks" in err
    assert not sock.exists() and not state.exists()  # no lock, no engine, no socket
