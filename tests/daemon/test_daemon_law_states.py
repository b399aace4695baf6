"""Every StatefulLaw's state in the daemon (aicd.daemon.lawstates): a law other than AIC,
installed as an ``aicd.laws`` entry point (a real dist-info), selected with ``aicctl
method``, moved, keeps its state across a restart in ``law-<method>.json``; a state the
engine refuses is set aside and the law starts cold; every registry law can be selected.

The engine here is the test double (fake_engine.py): it keeps ``{"pulses": n}`` for each
of its ``stateful_laws`` and answers law.set_state as the engine does (fingerprint
checked); tests/laws run a plug-in law in the real engine."""

from __future__ import annotations

import asyncio
import io
import json
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from daemon_harness import Harness, make_loaded, plugin_law, wait_for
from fake_engine import FakeEngineLink

from aicd.client import RemoteError
from aicd.client.cli import main
from aicd.control import registry
from aicd.daemon import rpc
from aicd.daemon.lawstates import key_for
from aicd.daemon.mapstore import MapStore, belongs_to

LAW = "test-stateful-law"
FINGERPRINT = f"{LAW}/state-v2/bins=4"


@pytest.fixture
def stateful_law(tmp_path: Path) -> Iterator[str]:
    with plugin_law(tmp_path / "site", LAW, "a stateful test law") as name:
        yield name


def _engine() -> FakeEngineLink:
    link = FakeEngineLink()
    link.stateful_laws = {LAW: FINGERPRINT}
    return link


def ctl(h: Harness, *args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    rc = main(["--socket", h.socket, *args], out=out, err=err)
    return rc, out.getvalue(), err.getvalue()


def _learn_once(h: Harness) -> None:
    """A daemon that moves once with the law ({"pulses": 2}), then stops."""
    h.link = _engine()
    h.start()
    assert ctl(h, "move", "500", "--method", LAW)[0] == 0
    assert h.stop() == 0


def _file(h: Harness) -> Path:
    return h.state_dir / f"law-{LAW}.json"


def _stored(h: Harness) -> dict[str, object] | None:
    try:
        record = json.loads(_file(h).read_text())["record"]
    except (OSError, ValueError):
        return None
    assert record["method"] == LAW and record["fingerprint"] == FINGERPRINT
    assert record["schema"] == 2  # from the fingerprint's state-v2
    state: dict[str, object] = record["state"]
    return state


def test_a_stateful_law_keeps_its_state_across_a_restart(
    stateful_law: str, harness: Harness
) -> None:
    harness.link = _engine()
    harness.link.pulses_per_move = 3
    harness.start()
    rc, out, err = ctl(harness, "method", LAW)
    assert rc == 0 and f"method {LAW}" in out, err
    assert ctl(harness, "move", "500")[0] == 0
    assert harness.link.law_states[LAW] == {"pulses": 3}
    wait_for(lambda: _stored(harness) == {"pulses": 3})  # saved while it runs
    rc, out, _ = ctl(harness, "--json", "law")  # the current method's
    shown = json.loads(out)
    assert rc == 0 and shown["method"] == LAW and shown["state"] == {"pulses": 3}
    assert shown["source"] == "learned" and shown["fingerprint"] == FINGERPRINT
    assert harness.stop() == 0

    harness.link = _engine()  # a fresh engine: it knows nothing
    harness.link.pulses_per_move = 3
    harness.start()
    sets = [c for c in harness.link.posted if c["cmd"] == "law.set_state"]
    assert sorted(c["method"] for c in sets) == ["aic", LAW]  # each from its own file
    (restored,) = [c for c in sets if c["method"] == LAW]
    assert restored["fingerprint"] == FINGERPRINT
    assert harness.link.law_states[LAW] == {"pulses": 3}  # the engine has it back
    assert harness.call("law.get", {"method": LAW})["source"] == "disk"
    assert harness.call("status")["laws"][LAW]["source"] == "disk"
    assert ctl(harness, "method", LAW)[0] == 0
    assert ctl(harness, "move", "-500")[0] == 0
    assert harness.link.law_states[LAW] == {"pulses": 6}  # it learned on from there
    assert harness.stop() == 0
    assert _stored(harness) == {"pulses": 6}  # the final save
    # AIC's map is kept as before, in its own file
    assert json.loads((harness.state_dir / "map.json").read_text())["record"]["method"] == "aic"


def test_a_state_the_engine_refuses_is_set_aside_and_the_law_starts_cold(
    stateful_law: str, harness: Harness
) -> None:
    _learn_once(harness)
    harness.link = _engine()
    harness.link.stateful_laws = {LAW: f"{LAW}/state-v3/bins=8"}  # the law's shape changed
    harness.start()
    wait_for(lambda: not _file(harness).exists())
    (aside,) = list(harness.state_dir.glob(f"law-{LAW}.json.refused-*"))
    assert json.loads(aside.read_text())["record"]["state"] == {"pulses": 2}
    warnings = harness.call("status")["warnings"]
    assert any(f"the engine refused the {LAW} state" in w for w in warnings), warnings
    assert LAW not in harness.link.law_states  # cold
    assert harness.call("law.get", {"method": LAW})["state"] is None
    assert ctl(harness, "move", "300", "--method", LAW)[0] == 0
    harness.stop()
    record = json.loads(_file(harness).read_text())["record"]
    assert record["fingerprint"] == f"{LAW}/state-v3/bins=8" and record["schema"] == 3
    assert record["state"] == {"pulses": 2}


def test_a_corrupt_law_file_is_set_aside_at_start_up(stateful_law: str, harness: Harness) -> None:
    harness.state_dir.mkdir(parents=True)
    _file(harness).write_text('{"schema": "aicd-law-state", "version": 2, "record": 7}')
    harness.link = _engine()
    harness.start()
    assert not _file(harness).exists()
    assert len(list(harness.state_dir.glob(f"law-{LAW}.json.bad-*"))) == 1
    assert not [c for c in harness.link.posted if c.get("method") == LAW]
    assert ctl(harness, "move", "100", "--method", LAW)[0] == 0  # it runs, cold


def test_aicctl_method_selects_every_registry_law(stateful_law: str, daemon: Harness) -> None:
    names = registry.law_names()
    assert LAW in names and "aic" in names and "pid" in names
    for name in names:
        rc, out, err = ctl(daemon, "method", name)
        assert rc == 0 and f"method {name}" in out, (name, err)
        assert daemon.link.method == name


def test_law_get_refuses_an_unknown_law_and_changes_nothing(daemon: Harness) -> None:
    posted = len(daemon.link.posted)
    with pytest.raises(RemoteError) as exc:
        daemon.call("law.get", {"method": "no-such-law"})
    assert exc.value.code == rpc.INVALID_PARAMS and "'no-such-law'" in exc.value.message
    with pytest.raises(RemoteError) as exc:
        daemon.call("law.get", {"method": "aic", "extra": 1})
    assert exc.value.code == rpc.INVALID_PARAMS
    assert len(daemon.link.posted) == posted
    got = daemon.call("law.get", {"method": "aic"})
    assert got["state"] is not None and got["state"]["d_counts"]  # AIC's map, trained


def test_a_law_whose_file_is_gone_is_restored_from_its_backup(
    stateful_law: str, harness: Harness
) -> None:
    _learn_once(harness)
    _file(harness).rename(harness.state_dir / f"law-{LAW}.json.1")  # only a backup is left
    harness.link = _engine()
    harness.start()
    assert harness.link.law_states[LAW] == {"pulses": 2}
    got = harness.call("law.get", {"method": LAW})
    assert got["source"] == "disk" and got["state"] == {"pulses": 2}
    warnings = harness.call("status")["warnings"]
    assert not any(LAW in w for w in warnings), warnings


def test_a_corrupt_law_file_falls_back_to_its_good_backup(
    stateful_law: str, harness: Harness
) -> None:
    """The store key comes from the newest file that names a fingerprint: a corrupt
    state file is set aside and its backup restored, not both lost."""
    _learn_once(harness)
    backup = harness.state_dir / f"law-{LAW}.json.1"
    backup.write_bytes(_file(harness).read_bytes())
    _file(harness).write_text("{ not json")
    harness.link = _engine()
    harness.start()
    assert harness.link.law_states[LAW] == {"pulses": 2}  # from the backup
    got = harness.call("law.get", {"method": LAW})
    assert got["source"] == "disk" and got["state"] == {"pulses": 2}
    assert got["fingerprint"] == FINGERPRINT
    assert len(list(harness.state_dir.glob(f"law-{LAW}.json.bad-*"))) == 1
    assert backup.exists()


def _refused_at_start(harness: Harness, configured: str) -> FakeEngineLink:
    """A daemon of method ``configured`` whose stored aic-pos state (a trainable law)
    the engine refuses (the law's shape changed); returns once the refusal was taken."""
    loaded = make_loaded(harness.daemon, {"controller": {"method": configured}})
    old = key_for("aic-pos", "aic-pos/state-v1/bins=4")
    MapStore(harness.state_dir, belongs_to(loaded), key=old).save({"pulses": 1})
    harness.link = FakeEngineLink()
    harness.link.stateful_laws = {"aic-pos": "aic-pos/state-v1/bins=8"}
    harness.start(loaded=loaded)
    wait_for(lambda: list(harness.state_dir.glob("law-aic-pos.json.refused-*")))
    harness.call("status")  # answered after the refusal's callback ran (one loop)
    return harness.link


def test_a_refused_state_of_the_configured_trainable_law_gets_its_cold_start_training(
    harness: Harness,
) -> None:
    link = _refused_at_start(harness, "aic-pos")
    cmds = [(c["cmd"], c.get("method")) for c in link.posted]
    assert cmds == [("law.set_state", "aic-pos"), ("law.train", "aic-pos")], cmds
    assert link.trainings == 1


def test_a_refused_state_of_another_law_trains_nothing(harness: Harness) -> None:
    link = _refused_at_start(harness, "pid")
    assert [c["cmd"] for c in link.posted] == ["law.set_state"]


class _Restored:
    """A LawStates that read one stored state (``{"pulses": 7}``) and posted it: each
    post's future in ``answers``, for the test to answer as the engine would."""

    def __init__(self, tmp_path: Path) -> None:
        from aicd.daemon.lawstates import LawStates

        belongs = {"driver.name": "fake"}
        self.file = tmp_path / f"law-{LAW}.json"
        MapStore(tmp_path, belongs, key=key_for(LAW, FINGERPRINT)).save({"pulses": 7})
        self.states = LawStates(tmp_path, belongs, backups=1, backup_interval_s=0.0)
        with plugin_law(tmp_path / "site", LAW, "a stateful test law"):
            self.states.load()
        self.loop = asyncio.new_event_loop()
        self.answers: list[asyncio.Future[dict[str, object]]] = []
        self.states.restore(lambda cmd, kind: self._posted())

    def _posted(self) -> Any:
        fut: asyncio.Future[dict[str, object]] = self.loop.create_future()
        self.answers.append(fut)
        return SimpleNamespace(future=fut)

    def settle(self) -> None:
        self.loop.run_until_complete(asyncio.sleep(0))  # the done callbacks run
        self.loop.close()


def test_a_restored_state_is_reported_before_the_engine_answers(tmp_path: Path) -> None:
    """law.get right after start-up, before the engine's law_state event came: the
    state being given to the engine (its law.set_state is first in the engine's queue),
    not None; the engine's event then takes over, and a refusal forgets it."""
    r = _Restored(tmp_path)
    states = r.states
    law = states.get(LAW)
    assert law is not None and law.current(None) == {"pulses": 7} and law.source == "disk"
    states.on_event(
        {"ev": "law_state", "method": LAW, "fingerprint": FINGERPRINT, "state": {"pulses": 8}}
    )
    assert law.current(None) == {"pulses": 8}
    r.answers[0].set_exception(rpc.RpcError(rpc.ENGINE_REFUSED, "engine refused: fingerprint"))
    r.settle()
    assert states.get(LAW) is None and any("refused" in p for p in states.problems)
    assert not r.file.exists() and list(tmp_path.glob(f"law-{LAW}.json.refused-*"))


@pytest.mark.parametrize(
    "outcome",
    [
        "cancelled",
        rpc.RpcError(rpc.STOPPED, "the daemon is shutting down"),
        rpc.RpcError(rpc.ENGINE_FAULT, "the engine died (exit -9)"),
    ],
    ids=["cancelled", "shutting-down", "engine-gone"],
)
def test_a_post_that_ends_without_the_engines_verdict_keeps_the_file(
    tmp_path: Path, outcome: object
) -> None:
    """Only the engine's refusal (ENGINE_REFUSED) sets a restored state aside: a post
    cancelled, or failed by the daemon's shutdown or the engine's loss, says nothing
    about the state, and the user's learned file stays where it is."""
    r = _Restored(tmp_path)
    before = r.file.read_bytes()
    if isinstance(outcome, Exception):
        r.answers[0].set_exception(outcome)
    else:
        r.answers[0].cancel()
    r.settle()
    assert r.file.read_bytes() == before
    assert not list(tmp_path.glob(f"law-{LAW}.json.refused-*"))
    law = r.states.get(LAW)
    assert law is not None and law.store.path == r.file  # still keyed by the file's state
    assert any("the file is kept" in p for p in r.states.problems), r.states.problems
