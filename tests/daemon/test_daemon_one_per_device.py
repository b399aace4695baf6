"""One daemon per socket and per device, checked before the engine (and so the driver)
starts: the second daemon exits 1 without ever starting its engine."""

from __future__ import annotations

from pathlib import Path

import pytest
from daemon_harness import Harness, make_loaded
from fake_engine import FakeEngineLink

from aicd.config import LoadedConfig
from drivers.can_servo.driver import CanServoParams


def _second(short_dir: Path, socket: str, **daemon: object) -> Harness:
    b = Harness(short_dir / "b", FakeEngineLink(), **daemon)
    (short_dir / "b").mkdir()
    b.daemon["socket_path"] = socket
    b.socket = socket
    return b


def test_a_second_daemon_on_the_same_socket_never_starts_its_engine(
    daemon: Harness, short_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    b = _second(short_dir, daemon.socket)
    b.start(wait_ready=False)
    assert b.thread is not None
    b.thread.join(30)
    assert b.exit_code == 1 and not b.link.started
    assert "another aicd is already listening" in capsys.readouterr().out
    assert daemon.call("status")["state"] == "ready"  # the first one never noticed


def _can_config(h: Harness) -> LoadedConfig:
    params = {"interface": "socketcan", "channel": "can7", "node_id": 3}
    base = make_loaded(h.daemon)
    cfg = base.config.model_copy(
        update={
            "driver": base.config.driver.model_copy(update={"name": "can-servo", "params": params})
        }
    )
    raw = {**base.raw, "driver": {"name": "can-servo", "params": params}}
    return LoadedConfig(
        source="test.yaml", config=cfg, driver_params=CanServoParams(**params), raw=raw
    )


def test_a_second_daemon_on_the_same_can_node_never_starts_its_engine(
    harness: Harness, short_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    locks = str(short_dir / "locks")
    harness.daemon["device_lock_dir"] = locks
    harness.start(loaded=_can_config(harness))
    b = _second(short_dir, str(short_dir / "b" / "s"), device_lock_dir=locks)
    b.start(wait_ready=False, loaded=_can_config(b))
    assert b.thread is not None
    b.thread.join(30)
    assert b.exit_code == 1 and not b.link.started
    out = capsys.readouterr().out
    assert "can-socketcan-can7-node3" in out and "pid" in out
    assert harness.call("status")["state"] == "ready"
    harness.stop()
    # the first one's locks die with it: now the second may start
    c = _second(short_dir / "b", str(short_dir / "b" / "s2"), device_lock_dir=locks)
    c.start(loaded=_can_config(c))
    assert c.link.started
    c.stop()
