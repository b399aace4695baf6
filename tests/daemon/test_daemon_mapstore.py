"""Law-state persistence (AIC's map): atomic writes, backups, bad files set aside (never
used, never a crash), a state of another law's fingerprint set aside, the older map.json
format migrated, and a real writer process killed with SIGKILL at random moments."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from daemon_harness import Harness, make_loaded, wait_for
from fake_engine import FakeEngineLink, default_map

from aicd.daemon.lawdoc import LEGACY_SCHEMA, canonical, sha256_hex
from aicd.daemon.mapstore import (
    LawKey,
    MapFileError,
    MapSaveError,
    MapStore,
    belongs_to,
    make_document,
)

BELONGS = {"driver.name": "sim", "driver.params": {"seed": 1}, "controller.aic.d_grid": [0, 1]}


def a_map(scale: float = 1.0) -> dict[str, Any]:
    m = default_map()
    m["p_us"] = [p * scale for p in m["p_us"]]
    return m


def test_roundtrip_and_document(tmp_path: Path) -> None:
    store = MapStore(tmp_path, BELONGS)
    store.save(a_map())
    doc = json.loads((tmp_path / "map.json").read_text())
    assert doc["schema"] == "aicd-law-state" and doc["version"] == 2
    assert doc["belongs_to"] == BELONGS and doc["fingerprint"] == store.fingerprint
    assert doc["record"] == {
        "method": "aic", "fingerprint": "aic/state-v1/d_grid=0,1", "schema": 1,
        "state": a_map(),
    }  # fmt: skip
    assert doc["checksum"] == sha256_hex(doc["record"])
    res = MapStore(tmp_path, BELONGS).load()
    assert res.status == "loaded" and res.map == a_map()
    assert not list(tmp_path.glob("map.json.tmp-*"))


def test_backups_rotate(tmp_path: Path) -> None:
    store = MapStore(tmp_path, BELONGS, backups=2, backup_interval_s=0.0)
    for i in range(1, 5):
        store.save(a_map(float(i)), now_s=float(i))
    assert MapStore(tmp_path, BELONGS).read(tmp_path / "map.json") == a_map(4.0)
    assert MapStore(tmp_path, BELONGS).read(tmp_path / "map.json.1") == a_map(3.0)
    assert MapStore(tmp_path, BELONGS).read(tmp_path / "map.json.2") == a_map(2.0)
    assert not (tmp_path / "map.json.3").exists()


def test_backups_are_throttled(tmp_path: Path) -> None:
    store = MapStore(tmp_path, BELONGS, backups=3, backup_interval_s=600.0)
    for i in range(1, 6):
        store.save(a_map(float(i)), now_s=float(i))
    # the first save had no file to back up; later ones are within the interval
    assert not (tmp_path / "map.json.1").exists()


def _good_doc_text() -> str:
    return json.dumps(make_document(a_map(), BELONGS))


def _tampered() -> str:
    doc = make_document(a_map(), BELONGS)
    doc["record"]["state"]["p_us"][-1] += 1.0
    return json.dumps(doc)


def _wrong_version() -> str:
    doc = make_document(a_map(), BELONGS)
    doc["version"] = 3
    return json.dumps(doc)


def _mismatched() -> str:
    return json.dumps(make_document(a_map(), {**BELONGS, "driver.name": "pc7166"}))


def _nan_map() -> str:
    return _good_doc_text().replace('"alpha": 1.0', '"alpha": NaN')


BAD_FILES = {
    "garbage": "\x00\x01 not json at all",
    "empty": "",
    "truncated": _good_doc_text()[: len(_good_doc_text()) // 2],
    "not-an-object": "[1, 2, 3]",
    "wrong-schema": json.dumps({"schema": "something", "version": 1}),
    "wrong-version": _wrong_version(),
    "bad-checksum": _tampered(),
    "mismatched-config": _mismatched(),
    "another-law": json.dumps(
        make_document(a_map(), BELONGS, key=LawKey("aic", "aic/state-v1/d_grid=0,2", 1))
    ),
    "nan": _nan_map(),
}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_bad_file_is_set_aside_never_used(tmp_path: Path, kind: str) -> None:
    (tmp_path / "map.json").write_text(BAD_FILES[kind])
    res = MapStore(tmp_path, BELONGS).load()
    assert res.status == "bad" and res.map is None
    assert res.problems and str(tmp_path / "map.json") in res.problems[0]
    assert not (tmp_path / "map.json").exists()
    (aside,) = res.set_aside
    assert Path(aside).name.startswith("map.json.bad-")
    assert Path(aside).read_text() == BAD_FILES[kind]  # kept for the operator


def test_bad_file_falls_back_to_a_good_backup(tmp_path: Path) -> None:
    store = MapStore(tmp_path, BELONGS, backups=2, backup_interval_s=0.0)
    store.save(a_map(1.0), now_s=1.0)
    store.save(a_map(2.0), now_s=2.0)
    (tmp_path / "map.json").write_text(BAD_FILES["truncated"])
    res = MapStore(tmp_path, BELONGS).load()
    assert res.status == "loaded" and res.map == a_map(1.0)
    assert res.path == str(tmp_path / "map.json.1")
    assert res.problems and res.set_aside


def test_mismatched_backups_are_not_used(tmp_path: Path) -> None:
    other = MapStore(tmp_path, {**BELONGS, "driver.name": "other"}, backup_interval_s=0.0)
    other.save(a_map(1.0), now_s=1.0)
    other.save(a_map(2.0), now_s=2.0)
    res = MapStore(tmp_path, BELONGS).load()
    assert res.status == "bad" and res.map is None
    assert (tmp_path / "map.json.1").exists()  # a foreign backup is left alone


def test_save_refuses_an_invalid_map(tmp_path: Path) -> None:
    store = MapStore(tmp_path, BELONGS)
    with pytest.raises(MapFileError):
        store.save({"d_counts": [1, 2]})
    assert not (tmp_path / "map.json").exists()


#: a zygote: imports once, then forks one writer per line read; each writer saves as fast
#: as it can until it is SIGKILLed. Forking keeps the 12 rounds cheap (an interpreter
#: start with numpy and the control package costs seconds here).
ZYGOTE = r"""
import os, sys
from aicd.daemon.mapstore import MapStore
from aicd.control.aicmap import AICMap
d = [-1e4, -1e3, -100.0, -10.0, -1.0, 0.0, 1.0, 10.0, 100.0, 1e3, 1e4]
AICMap(d, [x * 100.0 for x in d]).to_dict()
for line in sys.stdin:
    pid = os.fork()
    if pid == 0:
        store = MapStore(sys.argv[1], {"k": 1}, backups=2, backup_interval_s=0.0)
        i = int(line)
        while True:
            p = [x * (1.0 + i * 1e-6) * 100.0 for x in d]
            store.save(AICMap(d, p).to_dict(), now_s=float(i))
            i += 1
    print(pid, flush=True)
    os.waitpid(pid, 0)
    print("reaped", flush=True)
"""


def test_kill_9_during_writes_leaves_a_valid_map(tmp_path: Path) -> None:
    """Real writer processes saving as fast as they can, SIGKILLed at random moments:
    after every kill map.json loads, and nothing is ever set aside as bad."""
    rng = random.Random(5)
    zygote = subprocess.Popen(
        [sys.executable, "-c", ZYGOTE, str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert zygote.stdin is not None and zygote.stdout is not None
    saved = False
    try:
        for round_ in range(20):
            zygote.stdin.write(f"{round_ * 1000 + 1}\n")
            zygote.stdin.flush()
            pid = int(zygote.stdout.readline())
            time.sleep(rng.uniform(0.0, 0.05))
            os.kill(pid, signal.SIGKILL)
            assert zygote.stdout.readline().strip() == "reaped"
            if not saved and not (tmp_path / "map.json").exists():
                continue  # killed before any first save completed (a loaded CPU): fine
            saved = True  # from the first save on, there is always a valid map.json
            res = MapStore(tmp_path, {"k": 1}).load()
            assert res.status == "loaded", res.problems
            assert res.path == str(tmp_path / "map.json"), res.problems
            assert not res.set_aside
    finally:
        zygote.stdin.close()
        zygote.wait(30)
    assert not list(tmp_path.glob("map.json.bad-*"))
    final = MapStore(tmp_path, {"k": 1}).load().map
    assert final is not None and final["p_us"][-1] > 1e6 * 1.001  # later rounds did write


# --- the supervisor's use of the store ---------------------------------------------------


def _store_for(h: Harness) -> MapStore:
    return MapStore(h.state_dir, belongs_to(make_loaded(h.daemon)))


def test_cold_start_trains_and_saves(harness: Harness) -> None:
    harness.start()
    assert harness.link.trainings == 1
    harness.stop()
    assert _store_for(harness).load().map == default_map()


def test_restart_loads_the_map_without_training(harness: Harness) -> None:
    _store_for(harness).save(a_map(1.5))
    harness.start()
    assert harness.link.trainings == 0
    sets = [c for c in harness.link.posted if c["cmd"] == "law.set_state"]
    assert sets and sets[0]["state"] == {"law": "aic", "version": 1, "map": a_map(1.5)}
    assert harness.call("status")["map"]["source"] == "disk"


def test_map_updates_are_saved_throttled_and_on_shutdown(harness: Harness) -> None:
    harness.daemon["map_save_interval_s"] = 3600.0
    _store_for(harness).save(a_map(1.0))
    harness.start()
    deadline = time.monotonic() + 5
    while harness.call("status")["map"]["saves"] < 1:  # the save after map.set, first
        assert time.monotonic() < deadline
        time.sleep(0.01)
    with harness.link.lock:
        harness.link.map = a_map(2.0)
        harness.link.publish_map()
    deadline = time.monotonic() + 5
    while not harness.call("status")["map"]["dirty"]:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    # throttled: this run saved once already (after map.set), so the update waits ...
    assert _store_for(harness).load().map == a_map(1.0)
    # ... until shutdown
    harness.stop()
    assert _store_for(harness).load().map == a_map(2.0)


@pytest.mark.parametrize("policy", ["train", "refuse"])
def test_bad_map_on_start(harness: Harness, policy: str) -> None:
    harness.daemon["on_bad_map"] = policy
    harness.state_dir.mkdir(parents=True)
    (harness.state_dir / "map.json").write_text("{corrupt")
    harness.start()
    st = harness.call("status")
    assert st["map"]["problems"] and st["map"]["set_aside"]
    assert list(harness.state_dir.glob("map.json.bad-*"))
    if policy == "train":
        assert harness.link.trainings == 1
        assert harness.call("move", {"reference": 10})["met"]
    else:
        assert harness.link.trainings == 0
        from aicd.client import RemoteError

        with pytest.raises(RemoteError) as exc:
            harness.call("move", {"reference": 10})
        assert exc.value.code == -32007 and "map" in exc.value.message
        doc = make_document(a_map(), belongs_to(make_loaded(harness.daemon)))
        r = harness.call("map.import", {"document": doc})
        assert r["confirmed"] is True
        assert harness.call("move", {"reference": 10})["met"]
        assert _store_for(harness).load().map == a_map()


def test_a_refused_aic_map_refuses_only_the_motions_that_run_on_it(harness: Harness) -> None:
    """on_bad_map: refuse after a bad map.json: a move with AIC (named, or the engine's
    method), or with the fixed law whose b comes from the map, is refused (NO_MAP); a
    move with a law that does not use AIC's map (pid, yt-mrac) is accepted."""
    from aicd.client import RemoteError

    harness.daemon["on_bad_map"] = "refuse"
    harness.state_dir.mkdir(parents=True)
    (harness.state_dir / "map.json").write_text("{corrupt")
    harness.start()
    assert harness.link.trainings == 0
    for params in ({"method": "aic"}, {}, {"method": "fixed"}):
        with pytest.raises(RemoteError) as exc:
            harness.call("move", {"reference": 10, **params})
        assert exc.value.code == -32007 and "on_bad_map: refuse" in exc.value.message
    assert not [c for c in harness.link.posted if c["cmd"] == "move"]
    for method in ("pid", "yt-mrac"):
        done = harness.call("move", {"reference": 10, "method": method})
        assert done["met"], (method, done)
    assert [c["method"] for c in harness.link.posted if c["cmd"] == "move"] == ["pid", "yt-mrac"]


def test_export_import_roundtrip_and_mismatch(daemon: Harness) -> None:
    from aicd.client import RemoteError

    doc = daemon.call("map.export")
    assert doc["schema"] == "aicd-law-state" and doc["record"]["state"] == daemon.link.map
    assert daemon.call("map.import", {"document": doc})["confirmed"]
    foreign = make_document(a_map(3.0), {"driver.name": "elsewhere"})
    before = list(daemon.link.posted)
    with pytest.raises(RemoteError) as exc:
        daemon.call("map.import", {"document": foreign})
    assert exc.value.code == -32602 and "another configuration" in exc.value.message
    assert daemon.link.posted == before
    assert daemon.call("map.import", {"document": foreign, "force": True})["confirmed"]
    assert daemon.link.map == a_map(3.0)


def test_map_reset_forgets_and_retrains(daemon: Harness) -> None:
    daemon.link.map = a_map(2.0)
    daemon.call("map.import", {"map": a_map(2.0)})
    r = daemon.call("map.reset")
    assert r["met"] is True and r["reason"] == "trained"
    assert daemon.link.trainings == 2
    assert list(daemon.state_dir.glob("map.json.reset-*"))
    assert daemon.link.map == default_map()


def test_stale_temp_files_are_removed_live_ones_kept(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        live = tmp_path / f"map.json.tmp-{proc.pid}"
        live.write_text("in flight")
        dead = tmp_path / "map.json.tmp-999999999"
        dead.write_text("left by a killed writer")
        MapStore(tmp_path, BELONGS).load()
        assert live.exists() and not dead.exists()
    finally:
        proc.kill()
        proc.wait()


# --- a full disk, and backups across restarts (issue 11) -------------------------------


def fill_up(d: Path) -> Path:
    """Fill the filesystem of ``d`` to the last byte; return the filler file."""
    filler = d / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        for size in (4096, 1):
            with contextlib.suppress(OSError):
                while os.write(fd, b"\0" * size):
                    pass
    finally:
        os.close(fd)
    return filler


def test_failed_save_leaves_no_temp_file_and_is_reported(tiny_tmpfs: Path) -> None:
    store = MapStore(tiny_tmpfs, BELONGS, backups=2, backup_interval_s=0.0)
    store.save(a_map(1.0))
    filler = fill_up(tiny_tmpfs)
    with pytest.raises(MapSaveError) as exc:
        store.save(a_map(2.0))
    assert exc.value.errno == errno.ENOSPC
    assert str(tiny_tmpfs) in str(exc.value) and "No space left on device" in str(exc.value)
    assert "map.json is unchanged" in str(exc.value)
    assert not list(tiny_tmpfs.glob("map.json.tmp-*"))
    st = store.status()
    assert st["last_error"] == str(exc.value) and st["last_error_at"] is not None
    assert st["failed_saves"] == 1 and st["saves"] == 1
    assert MapStore(tiny_tmpfs, BELONGS).read(tiny_tmpfs / "map.json") == a_map(1.0)
    filler.unlink()  # room again: the next save works and clears the error
    store.save(a_map(3.0))
    assert store.status()["last_error"] is None
    assert MapStore(tiny_tmpfs, BELONGS).read(tiny_tmpfs / "map.json") == a_map(3.0)


def test_backups_rotate_at_most_once_per_interval_across_restarts(tmp_path: Path) -> None:
    def restart_and_save(scale: float, wall_s: float) -> None:
        MapStore(tmp_path, BELONGS, backups=3, backup_interval_s=3600).save(
            a_map(scale), wall_s=wall_s
        )

    def backups() -> list[float]:
        store = MapStore(tmp_path, BELONGS)
        return [store.read(store.backup_path(n))["p_us"][-1] for n in (1, 2, 3)]

    unit = a_map(1.0)["p_us"][-1]
    for k in range(4):  # a history: one save every 4000 s
        restart_and_save(float(k + 1), wall_s=4000.0 * k)
    assert backups() == [3 * unit, 2 * unit, 1 * unit]
    for i in range(20):  # a crash loop: a restart and a save every second
        restart_and_save(100.0 + i, wall_s=12_001.0 + i)
    assert backups() == [3 * unit, 2 * unit, 1 * unit]  # the history survived
    restart_and_save(200.0, wall_s=12_000.0 + 3600)  # an interval later: one rotation
    assert backups() == [119 * unit, 3 * unit, 2 * unit]
    restart_and_save(300.0, wall_s=0.0)  # the clock was set back: rotate, restart the clock
    assert backups() == [200 * unit, 119 * unit, 3 * unit]
    assert MapStore(tmp_path, BELONGS).last_rotation_s() == 0.0


def legacy_document(m: dict[str, Any], belongs: dict[str, Any]) -> dict[str, Any]:
    """A map file as aicd wrote it before the law-state store (aicd-map version 1)."""
    return {
        "schema": LEGACY_SCHEMA, "version": 1, "saved_at": "2026-12-12T08:00:00+00:00",
        "saves": 3, "fingerprint": hashlib.sha256(canonical(belongs)).hexdigest(),
        "belongs_to": belongs, "checksum": hashlib.sha256(canonical(m)).hexdigest(), "map": m,
    }  # fmt: skip


def test_an_old_map_file_is_migrated_on_first_load(tmp_path: Path) -> None:
    old_text = json.dumps(legacy_document(a_map(1.5), BELONGS))
    (tmp_path / "map.json").write_text(old_text)
    res = MapStore(tmp_path, BELONGS).load()
    assert res.status == "loaded" and res.map == a_map(1.5)
    assert res.migrated is not None and "migrated from aicd-map version 1" in res.migrated
    assert (tmp_path / "map.json.v1").read_text() == old_text  # the old file is kept
    doc = json.loads((tmp_path / "map.json").read_text())
    assert doc["schema"] == "aicd-law-state" and doc["record"]["state"] == a_map(1.5)
    again = MapStore(tmp_path, BELONGS).load()
    assert again.status == "loaded" and again.migrated is None and again.map == a_map(1.5)


def test_a_state_of_another_law_fingerprint_is_set_aside_naming_both(tmp_path: Path) -> None:
    other = LawKey("aic", "aic/state-v1/d_grid=0,2", 1)
    MapStore(tmp_path, BELONGS, key=other).save(a_map(2.0))
    res = MapStore(tmp_path, BELONGS).load()
    assert res.status == "bad" and res.map is None
    (why,) = res.mismatched
    assert "'aic/state-v1/d_grid=0,2'" in why and "'aic/state-v1/d_grid=0,1'" in why
    assert not (tmp_path / "map.json").exists() and res.set_aside


def test_another_law_has_its_own_file_and_record(tmp_path: Path) -> None:
    key = LawKey("yt-mrac", "yt-mrac/state-v1", 1)
    store = MapStore(tmp_path, BELONGS, key=key)
    store.save({"law": "yt-mrac", "version": 1, "b": 0.5})
    doc = json.loads((tmp_path / "law-yt-mrac.json").read_text())
    assert doc["record"]["method"] == "yt-mrac" and doc["record"]["schema"] == 1
    assert not (tmp_path / "map.json").exists()
    res = MapStore(tmp_path, BELONGS, key=key).load()
    assert res.status == "loaded" and res.map == {"law": "yt-mrac", "version": 1, "b": 0.5}
    with pytest.raises(MapFileError, match="non-finite"):
        store.save({"b": float("nan")})


def test_an_old_exported_document_still_imports(daemon: Harness) -> None:
    belongs = belongs_to(make_loaded(daemon.daemon))
    assert daemon.call("map.import", {"document": legacy_document(a_map(2.5), belongs)})[
        "confirmed"
    ]
    assert daemon.link.map == a_map(2.5)


def test_the_daemon_migrates_an_old_map_file_and_logs_it(harness: Harness) -> None:
    belongs = belongs_to(make_loaded(harness.daemon))
    harness.state_dir.mkdir(parents=True)
    (harness.state_dir / "map.json").write_text(json.dumps(legacy_document(a_map(1.2), belongs)))
    harness.start()
    st = harness.call("status")["map"]
    assert st["source"] == "disk" and "migrated" in st["migrated"]
    assert harness.link.trainings == 0 and harness.link.map == a_map(1.2)


def test_aic_map_goes_through_the_law_state_channel(harness: Harness) -> None:
    """The supervisor keeps AIC's map through the engine's ``law_state`` api: the cold
    start trains through law.train, the state is saved from law_state events, a restart
    gives it back through law.set_state with the fingerprint, and the file is the same
    aicd-law-state document."""
    harness.start()
    assert [c["cmd"] for c in harness.link.posted] == ["law.train"]
    store = _store_for(harness)
    wait_for(lambda: _saved(store) == default_map())
    harness.stop()
    harness.link = FakeEngineLink()
    harness.start()
    (sets,) = [c for c in harness.link.posted if c["cmd"] == "law.set_state"]
    assert sets["method"] == "aic" and sets["fingerprint"] == store.key.fingerprint
    assert sets["state"] == {"law": "aic", "version": 1, "map": default_map()}
    assert harness.link.trainings == 0 and harness.link.map == default_map()
    assert harness.call("status")["map"]["source"] == "disk"


def _saved(store: MapStore) -> dict[str, Any] | None:
    """The state in the store's file now (read only), None while there is none."""
    try:
        return store.read(store.path)
    except MapFileError:
        return None


def test_a_law_state_event_of_another_fingerprint_is_not_kept() -> None:
    from aicd.daemon.lawstate import LawStateChannel

    key = LawKey("aic", "aic/state-v1/d_grid=0,1", 1)
    ch = LawStateChannel(key)
    good = {"ev": "law_state", "method": "aic", "fingerprint": key.fingerprint}
    assert ch.state_in({**good, "state": {"law": "aic", "version": 1, "map": a_map()}}) == (
        True,
        a_map(),
    )
    assert ch.state_in({**good, "state": None}) == (True, None)
    assert ch.state_in({**good, "fingerprint": "aic/state-v1/d_grid=0,2"}) == (False, None)
    assert ch.state_in({**good, "method": "yt-mrac"}) == (False, None)
    assert ch.state_in({"ev": "map", "map": a_map()}) == (False, None)
