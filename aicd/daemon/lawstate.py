"""One law's state life cycle in the supervisor (AIC's map; aicd.daemon.lawstates: the others).

::

    start-up   load from disk (aicd.daemon.mapstore: a bad file, or one of another law's
               fingerprint, is set aside, the newest good backup used; an old map.json
               is migrated) -> post the engine's set command, or queue a training
               (cold start, by config), or refuse motion (on_bad_map: refuse)
    running    the engine's state event marks it dirty; the pump saves it at most every
               map_save_interval_s (in a worker thread); import, reset and training change
               its source (disk, imported, training, trained, none, refused)
    shut-down  the engine's state is read once more and saved if dirty; a failed final
               save makes the exit status 1

How the engine carries the state is :class:`StateChannel`'s business alone (which event
brings it, which commands set it and train it): :class:`LawStateChannel`, the engine's
``law_state`` events, ``law.set_state`` and ``law.train`` (AIC's older ``map`` event and
``map.*`` commands are not used by the supervisor any more).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Callable
from typing import Any, Protocol

import structlog

from aicd.daemon import commands, rpc
from aicd.daemon.mapstore import LawKey, LoadResult, MapFileError, MapStore
from aicd.engine.api import Command, EngineLink, Event

log = structlog.get_logger("aicd.supervisor")


class StateChannel(Protocol):
    """How the engine carries the law's persistent state."""

    def state_in(self, ev: Event) -> tuple[bool, dict[str, Any] | None]:
        """(True, state) when ``ev`` carries the state (None: the state was cleared),
        (False, None) for any other event."""
        ...

    def set_command(self, state: dict[str, Any] | None) -> Command:
        """The command that gives the engine a state (None: forget it, cold start)."""
        ...

    def train_command(self) -> Command:
        """The command that runs the law's cold-start training."""
        ...

    def current(self, link: EngineLink) -> dict[str, Any] | None:
        """The state the engine holds now (None: nothing learned, or not this law)."""
        ...


class LawStateChannel:
    """The engine's generic law state (the engine branch's api): ``law_state`` events
    ``{method, fingerprint, state}``, ``law.set_state`` and ``law.train``, for the law
    of ``key``. The store keeps what the record's schema says: for AIC (schema 1) the
    map itself, so the state is wrapped as the law's ``state_dict`` on the way in and
    unwrapped on the way out; any other law's state is stored as the law gives it. A
    ``law_state`` event of another fingerprint is not taken (logged, never saved)."""

    def __init__(self, key: LawKey) -> None:
        self.key = key

    def _wrap(self, state: dict[str, Any] | None) -> dict[str, Any] | None:
        if state is None or self.key.method != "aic":
            return state
        return {"law": "aic", "version": self.key.schema, "map": state}

    def state_in(self, ev: Event) -> tuple[bool, dict[str, Any] | None]:
        if ev.get("ev") != "law_state" or ev.get("method") != self.key.method:
            return False, None
        if ev.get("fingerprint") != self.key.fingerprint:
            log.warning(
                "law state of another fingerprint: not kept",
                method=self.key.method, got=ev.get("fingerprint"), want=self.key.fingerprint,
            )  # fmt: skip
            return False, None
        state = ev.get("state")
        if state is None:
            return True, None
        if not isinstance(state, dict):
            return False, None
        if self.key.method == "aic":
            inner = state.get("map")
            return (True, inner) if isinstance(inner, dict) else (False, None)
        return True, state

    def set_command(self, state: dict[str, Any] | None) -> Command:
        return commands.law_set_state(self.key.method, self.key.fingerprint, self._wrap(state))

    def train_command(self) -> Command:
        return commands.law_train(self.key.method)

    def current(self, link: EngineLink) -> dict[str, Any] | None:
        return link.current_map() if self.key.method == "aic" else None


class LawState:
    """The state the engine runs with, what came of it, and its saves."""

    def __init__(self, store: MapStore, channel: StateChannel | None = None) -> None:
        self.store = store
        self.channel: StateChannel = channel if channel is not None else LawStateChannel(store.key)
        self.info: dict[str, Any] = {"source": "none", "problems": [], "set_aside": []}
        #: why motion is refused until a state is imported or trained (None: it is not)
        self.refused: str | None = None
        self.dirty = False
        #: the engine's state as last reported (what a save writes)
        self.engine_state: dict[str, Any] | None = None
        self.saving = False
        #: the engine sent a state event (then engine_state is what it holds)
        self.reported = False
        self.last_save_s = -float("inf")
        self.loaded = LoadResult(status="missing")

    @property
    def source(self) -> Any:
        return self.info.get("source")

    # --- start-up ------------------------------------------------------------------------

    def load(self) -> None:
        """Read the state from disk (before the engine starts)."""
        res: LoadResult = self.store.load()
        self.info = {
            "source": "none",
            "path": res.path,
            "problems": res.problems,
            "set_aside": res.set_aside,
        }
        for problem in res.problems:
            log.error("map file unusable", problem=problem)
        for mismatch in res.mismatched:
            log.warning("stored state belongs to another law: set aside, not loaded", why=mismatch)
        for aside in res.set_aside:
            log.warning("bad map file set aside", path=aside)
        if res.migrated:
            log.warning("map file migrated", detail=res.migrated)
            self.info["migrated"] = res.migrated
        self.loaded = res

    def apply_initial(
        self,
        post: Callable[[Command, str], Any],
        train: Callable[[], None],
        *,
        trainable: bool,
        on_bad_map: str,
        train_on_cold_start: bool,
    ) -> None:
        """Give the engine the state from disk, or train (cold start), or refuse motion."""
        res = self.loaded
        if res.status == "loaded" and res.map is not None:
            op = post(self.channel.set_command(res.map), "map.set")
            op.future.add_done_callback(self._initial_answer)
            self.engine_state = res.map
            self.info["source"] = "disk"
            log.info("map loaded", path=res.path)
            return
        bad = res.status == "bad"
        if bad and on_bad_map == "refuse":
            self.refused = "the map file was bad and was set aside (on_bad_map: refuse)"
            self.info["source"] = "refused"
            log.error("refusing motion until a map is imported or trained")
            return
        if not trainable:
            return
        if train_on_cold_start:
            train()
            log.info("cold start: training", reason="bad map" if bad else "no map on disk")
        else:
            log.warning("no map: aicctl map train to train (train_on_cold_start is off)")

    def _initial_answer(self, fut: asyncio.Future[dict[str, Any]]) -> None:
        exc = None if fut.cancelled() else fut.exception()
        if exc is not None:
            problem = f"the engine refused the map from {self.loaded.path}: {exc}"
            log.error("map refused by the engine", problem=problem)
            self.info["problems"].append(problem)
            self.info["source"] = "none"
            if not self.reported:
                self.engine_state = None  # the engine does not hold it

    # --- running ---------------------------------------------------------------------------

    def on_event(self, ev: Event) -> None:
        """Note the state an engine event carries (anything else is ignored)."""
        carries, state = self.channel.state_in(ev)
        if not carries:
            return
        self.reported = True
        if state is not None:
            self.engine_state = state
            if self.refused is None:
                self.dirty = True
        else:  # the engine's state was cleared (map.reset): nothing to save
            self.engine_state = None
            self.dirty = False

    def current(self, link: EngineLink | None) -> dict[str, Any] | None:
        """The state the engine holds: as its last state event said (the engine sends
        one with every change, law.set_state's included); before any event, as the link
        reads it, else the state given to it at start-up (its law.set_state is ahead of
        any later command in the engine's queue; a refusal clears it)."""
        if self.reported:
            return self.engine_state
        m = None if link is None else self.channel.current(link)
        return m if m is not None else self.engine_state

    def current_json(self, link: EngineLink | None) -> str:
        m = self.engine_state
        with contextlib.suppress(Exception):
            m = self.current(link) or m
        return json.dumps(rpc.to_jsonable(m))

    def training_started(self) -> None:
        self.info["source"] = "training"

    def training_ended(self, fut: asyncio.Future[dict[str, Any]]) -> None:
        if self.info.get("source") != "training":
            return
        ok = not fut.cancelled() and fut.exception() is None and bool(fut.result().get("met"))
        self.info["source"] = "trained" if ok else "none"
        if ok:
            self.refused = None
            self.dirty = True
            return
        why = "cancelled" if fut.cancelled() else str(fut.exception() or fut.result().get("reason"))
        self.info["problems"].append(f"training failed: {why}")
        log.error("training failed", reason=why)

    def imported(self, state: dict[str, Any]) -> None:
        self.engine_state = state
        self.refused = None
        self.info["source"] = "imported"

    def save_due(self, now_s: float, interval_s: float) -> bool:
        """True (and the save counted as started) when a dirty state may be saved now."""
        if not self.dirty or self.saving or now_s - self.last_save_s < interval_s:
            return False
        self.saving = True
        self.last_save_s = now_s
        return True

    def save_now(self) -> bool:
        """Save the engine's state; False (and store.last_error) if the save failed."""
        m = self.engine_state
        if m is None:
            return True
        try:
            self.store.save(m)
            if self.engine_state is m:  # a newer state that came during the write stays dirty
                self.dirty = False
            log.info("map saved", path=str(self.store.path), saves=self.store.saves)
        except (OSError, MapFileError) as exc:
            self.store.last_error = str(exc)
            log.error("map save failed", error=str(exc))
            return False
        return True

    async def save_async(self) -> None:
        try:
            await asyncio.to_thread(self.save_now)
        finally:
            self.saving = False

    # --- shut-down -------------------------------------------------------------------------

    def final(self, state: dict[str, Any] | None) -> bool:
        """Take the engine's last state; True when there is something to save."""
        if state is not None and self.refused is None:
            self.engine_state = state
            self.dirty = True
        return self.dirty and self.engine_state is not None

    # --- status ----------------------------------------------------------------------------

    def warnings(self, method: str) -> list[str]:
        out: list[str] = []
        src = self.info.get("source")
        if self.refused:
            out.append(f"motion refused: {self.refused}")
        elif src == "none" and method == "aic":
            out.append("no map: aicctl map train to train")
        path = self.info.get("path")
        if src == "disk" and path and not str(path).endswith("/map.json"):
            out.append(f"the map was loaded from a backup: {path}")
        out.extend(str(x) for x in self.info.get("problems", [])[-3:])
        if self.store.last_error:
            out.append(f"map save failing: {self.store.last_error}")
        return out

    def status(self, now_s: float) -> dict[str, Any]:
        last = self.store.last_save_s
        return {
            **self.info,
            "refused": self.refused,
            "dirty": self.dirty,
            "last_save_age_s": None if last is None else now_s - last,
            **self.store.status(),
        }
