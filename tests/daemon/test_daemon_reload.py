"""SIGHUP reload: a bad new file is reported and the running config stays (nginx -s
reload); a good one applies what is safe and names what needs a restart."""

from __future__ import annotations

import asyncio
from pathlib import Path

import yaml
from daemon_harness import Harness

from aicd.config import DEFAULT_CONFIG, load_config


def _write(path: Path, raw: dict[str, object]) -> None:
    path.write_text(yaml.safe_dump(raw))


def _reload(h: Harness) -> None:
    assert h.loop is not None and h.sup is not None
    asyncio.run_coroutine_threadsafe(h.sup.reload(), h.loop).result(10)


def test_reload_bad_file_keeps_running_config(harness: Harness, short_dir: Path) -> None:
    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    raw["daemon"] = {**harness.daemon}
    cfg = short_dir / "aicd.yaml"
    _write(cfg, raw)
    harness.start(loaded=load_config(cfg), config_path=str(cfg))
    sup = harness.sup
    assert sup is not None
    before = sup.dcfg
    cfg.write_text(cfg.read_text() + "\ndaemon_typo: 1\n")
    _reload(harness)
    st = harness.call("status")
    assert st["config"]["reload"]["ok"] is False
    assert f"{cfg}:" in st["config"]["reload"]["message"]  # FILE:LINE: key: message
    assert "daemon_typo" in st["config"]["reload"]["message"]
    assert sup.dcfg == before
    assert harness.call("move", {"reference": 5})["met"]

    raw["daemon"]["max_references"] = 7
    raw["daemon"]["socket_mode"] = 0o600
    raw["engine"]["watchdog_ms"] = 250
    _write(cfg, raw)
    _reload(harness)
    info = harness.call("status")["config"]["reload"]
    assert info["ok"] is True and info["applied"] == ["max_references"]
    assert set(info["restart_needed"]) == {"engine", "daemon.socket_mode"}
    assert sup.dcfg.max_references == 7 and sup.dcfg.socket_mode == before.socket_mode
    from aicd.client import RemoteError

    try:
        harness.call("run", {"references": list(range(8))})
        raise AssertionError("the new limit was not applied")
    except RemoteError as exc:
        assert exc.code == -32602
