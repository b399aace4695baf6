"""``aicd probe``: what it prints for the emulated hardware and how it fails on missing hardware."""

from __future__ import annotations

import argparse
from pathlib import Path

import canopen
import pytest

from aicd.cli import cmd_probe

CONFIG = Path(__file__).resolve().parents[2] / "config"


def probe(path: Path) -> int:
    parser = argparse.ArgumentParser()
    cmd_probe.add_arguments(parser)
    return cmd_probe.run(parser.parse_args(["--config", str(path)]))


def test_probe_emulated_isa(capsys: pytest.CaptureFixture[str]) -> None:
    assert probe(CONFIG / "ecp220-isa-emulated.yaml") == 0
    out = capsys.readouterr().out
    assert "load channel 0: data 0x0300 control 0x0301, self-check ok" in out
    assert "das08 at 0x0310" in out and "probe: ecp220-isa: ok" in out


def test_probe_simulated_drive(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(canopen.Network, "NOTIFIER_SHUTDOWN_TIMEOUT", 0.0)
    assert probe(CONFIG / "can-servo-simulated.yaml") == 0
    out = capsys.readouterr().out
    assert "identity 0x1018: vendor 0x0000ACD0" in out
    assert "supported modes 0x6502: 0x00000208 (PT, CST); using mode 10" in out


def test_probe_missing_hardware_fails_with_the_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (CONFIG / "ecp220-isa.yaml").read_text()
    cfg = tmp_path / "isa.yaml"
    cfg.write_text(text.replace("/dev/port", str(tmp_path / "no-such-port")))
    assert probe(cfg) == 1
    assert "does not exist" in capsys.readouterr().err


def test_probe_invalid_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("driver:\n  name: ecp220-isa\n  params:\n    encoder: {bas: 1}\n")
    assert probe(cfg) == 1
    assert "driver.params.encoder.bas" in capsys.readouterr().err


def test_probe_index_check_needs_the_load_turned(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    cmd_probe.add_arguments(parser)
    args = ["--config", str(CONFIG / "ecp220-isa-emulated.yaml"), "--index-check", "0.02"]
    assert cmd_probe.run(parser.parse_args(args)) == 1  # nobody turned the emulated load
    out = capsys.readouterr().out
    assert "index check INCONCLUSIVE: turn the load through at least 2 revolutions" in out
