"""A trainable law other than AIC trains in the daemon: at a cold start when it is the
configured method, and on request (``law.train``, ``aicctl map train --method``); its
state is saved like any law's. A method with no training is refused, naming the ones
that have one, and nothing moves."""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from test_new_laws_daemon import Daemon

from aicd.client import RemoteError
from aicd.config import DEFAULT_CONFIG


def _config(tmp_path: Path) -> Path:
    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    raw["engine"]["watchdog_ms"] = 5000  # a loaded guest (as the other daemon tests)
    raw["controller"]["method"] = "aic-pos"
    raw["daemon"]["train_on_cold_start"] = True
    path = tmp_path / "daemon.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_a_trainable_law_trains_at_cold_start_and_on_request(tmp_path: Path) -> None:
    d = Daemon(_config(tmp_path), tmp_path)
    try:
        d.start()
        # the cold start's training is queued before "ready": the move waits behind it
        r = d.ctl("move", "1500", "--tol", "1")
        assert r.returncode == 0, (r.stdout, r.stderr)
        done = json.loads(r.stdout.splitlines()[-1])
        assert done["met"] and done["method"] == "aic-pos", done
        assert d.call("law.get", {"method": "aic-pos"})["state"] is not None

        y_before = d.call("status")["position_counts"]
        assert isinstance(y_before, int)
        try:
            d.call("law.train", {"method": "pid"})
            raise AssertionError("law.train accepted a law without training")
        except RemoteError as exc:
            assert "method" in str(exc) and "aic-pos" in str(exc), str(exc)
        assert d.call("status")["position_counts"] == y_before

        r = d.ctl("map", "train", "--method", "hybrid", "--yes")
        assert r.returncode == 0, (r.stdout, r.stderr)
        trained = json.loads(r.stdout.splitlines()[-1])
        assert trained["met"] and trained["pulses"] >= 10, trained
        assert d.call("law.get", {"method": "hybrid"})["state"] is not None
        assert d.stop() == 0
        for method in ("aic-pos", "hybrid"):
            record = json.loads((d.state_dir / f"law-{method}.json").read_text())["record"]
            assert record["fingerprint"].startswith(f"{method}/") and record["state"], method
    finally:
        d.kill()
