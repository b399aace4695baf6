"""Config loading: typed, validated, and every error names file, line, key and expectation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from aicd.config import load_config, load_config_text
from aicd.configfile import ConfigError

GOOD = """\
driver:
  name: good
  params:
    axis: x
engine:
  sample_rate_hz: 10000
  realtime:
    cpu: 1
controller:
  method: aic
"""


def problems(text: str, name: str = "t.yaml") -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_config_text(text, name)
    return info.value.problems


def test_good_config_loads_typed(test_plugins: object) -> None:
    loaded = load_config_text(GOOD, "t.yaml")
    assert loaded.config.engine.sample_rate_hz == 10000
    assert loaded.config.engine.realtime.cpu == 1
    assert loaded.config.controller.method == "aic"
    assert loaded.driver_params.axis == "x"  # type: ignore[attr-defined]


def test_unknown_key_names_file_line_and_path(test_plugins: object) -> None:
    text = GOOD.replace("    cpu: 1\n", "    cpu: 1\n    cpus: 2\n")
    [msg] = problems(text)
    assert msg == "t.yaml:9: engine.realtime.cpus: unknown key (not a valid option here)"


def test_wrong_type(test_plugins: object) -> None:
    [msg] = problems(GOOD.replace("sample_rate_hz: 10000", "sample_rate_hz: fast"))
    assert msg.startswith("t.yaml:6: engine.sample_rate_hz: ")
    assert "integer" in msg and "'fast'" in msg


def test_out_of_range(test_plugins: object) -> None:
    [msg] = problems(GOOD.replace("sample_rate_hz: 10000", "sample_rate_hz: 50000"))
    assert msg.startswith("t.yaml:6: engine.sample_rate_hz: ")
    assert "less than or equal to 20000" in msg and "50000" in msg


def test_bad_enum(test_plugins: object) -> None:
    [msg] = problems(GOOD.replace("method: aic", "method: magic"))
    assert msg.startswith("t.yaml:10: controller.method: ")
    assert "expected one of aic, yt-output" in msg and "'magic'" in msg


def test_driver_params_validated_by_the_drivers_own_model(test_plugins: object) -> None:
    [msg] = problems(GOOD.replace("    axis: x\n", "    axis: x\n    counts_per_rev: 0\n"))
    assert msg.startswith("t.yaml:5: driver.params.counts_per_rev: ")
    assert "greater than 0" in msg
    [msg] = problems(GOOD.replace("    axis: x\n", "    axis: x\n    colour: red\n"))
    assert msg == "t.yaml:5: driver.params.colour: unknown key (not a valid option here)"


def test_unknown_driver(test_plugins: object) -> None:
    [msg] = problems(GOOD.replace("name: good", "name: warp-drive"))
    assert msg.startswith("t.yaml:2: driver.name: driver 'warp-drive' is not registered")


def test_missing_required_section() -> None:
    [msg] = problems("engine:\n  sample_rate_hz: 10000\n")
    assert msg == "t.yaml:1: driver: required key is missing"


def test_duplicate_key_is_an_error() -> None:
    [msg] = problems("driver:\n  name: good\n  name: sim\n")
    assert msg == "t.yaml:3: driver.name: duplicate key (expected each key once)"


def test_yaml_syntax_error_names_line() -> None:
    [msg] = problems("driver:\n  name: [good\n")
    assert msg.startswith("t.yaml:") and "YAML syntax error" in msg


def test_top_level_must_be_mapping() -> None:
    [msg] = problems("- a\n- b\n")
    assert "expected a mapping" in msg


def test_several_problems_reported_together(test_plugins: object) -> None:
    text = GOOD.replace("sample_rate_hz: 10000", "sample_rate_hz: 1").replace(
        "method: aic", "method: x"
    )
    msgs = problems(text)
    assert len(msgs) == 2
    assert any("engine.sample_rate_hz" in m for m in msgs)
    assert any("controller.method" in m for m in msgs)


def test_missing_file() -> None:
    with pytest.raises(ConfigError, match=r"nope\.yaml: cannot read config file"):
        load_config("/nonexistent/nope.yaml")


def test_soft_limits_must_be_ordered(test_plugins: object) -> None:
    text = GOOD.replace(
        "engine:\n", "engine:\n  soft_limit_min_counts: 10\n  soft_limit_max_counts: 5\n"
    )
    [msg] = problems(text)
    assert "soft_limit_min_counts must be below soft_limit_max_counts" in msg


def test_aicd_check_cli_reports_and_exits_nonzero(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("driver:\n  name: sim\nengine:\n  sample_rat_hz: 10\n")
    proc = subprocess.run(
        [sys.executable, "-m", "aicd.cli.aicd_main", "check", "--config", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 1
    assert f"{bad}:4: engine.sample_rat_hz: unknown key" in proc.stderr
    assert "invalid" in proc.stderr


def test_edge_phase_bins_must_divide_the_period(test_plugins: object) -> None:
    text = GOOD.replace("    cpu: 1\n", "    cpu: 1\n    edge_phase_bin_us: 30\n")
    [msg] = problems(text)
    assert msg.startswith("t.yaml:7: engine.realtime: ")
    assert "edge_phase_period_us 4000.0 must be a whole multiple of edge_phase_bin_us 30.0" in msg


@pytest.mark.parametrize(
    ("written", "mode"),
    [('"0444"', 0o444), ('"0o660"', 0o660), ("0640", 0o640), ("'0O600'", 0o600), ('"0"', 0)],
)
def test_socket_mode_is_octal(written: str, mode: int) -> None:
    """Failure 7 of issue 11: a quoted "0444" was read as decimal 444 (= 0o674)."""
    loaded = load_config_text(f"driver:\n  name: sim\ndaemon:\n  socket_mode: {written}\n")
    assert loaded.config.daemon.socket_mode == mode


@pytest.mark.parametrize("written", ['"444"', '"0x1b6"', '"08"', '"0o1000"', "true", "4.5", "0o"])
def test_socket_mode_refuses_what_is_not_octal(written: str) -> None:
    [msg] = problems(f"driver:\n  name: sim\ndaemon:\n  socket_mode: {written}\n")
    assert msg.startswith("t.yaml:4: daemon.socket_mode: ")
    assert "octal" in msg or "0 .. 0o777" in msg
