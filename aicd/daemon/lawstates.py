"""The learned states of every StatefulLaw other than AIC, in the supervisor.

AIC's state is :attr:`Supervisor.law_state` (``map.json``, the ``map.*`` requests). Any
other law that keeps a state has its own :class:`aicd.daemon.lawstate.LawState` here,
with its own store file ``<state_dir>/law-<method>.json`` (aicd.daemon.mapstore) and a
:class:`~aicd.daemon.lawstate.LawStateChannel` for its key::

    start-up   every law-<method>.json of a registry law is read (a bad file, or one of
               another configuration, is set aside as for AIC's map; the store key is the
               law fingerprint of the newest file that names one, so a corrupt state
               file still lets its backups load); each state found is
               posted as law.set_state with the file's law fingerprint (before any
               motion); the engine builds the law and checks that fingerprint: its
               refusal (an ``error`` answer: ENGINE_REFUSED) sets the file aside (reason
               logged, kept in status) and the law starts cold (the configured method, if
               trainable, gets the cold-start training); a post that ends without
               the engine's verdict (cancelled, the daemon stopping, the engine gone)
               keeps the file
    running    the first law_state event of a method makes its LawState, keyed by the
               event's fingerprint; later events mark it dirty; the pump saves each at
               most every map_save_interval_s
    shut-down  each dirty state is saved (a failed save makes the exit status 1)

The supervisor builds no law: what a law is and its fingerprint are the engine's
business (aicd.engine.lawbook); the store only keeps what the engine published.
"""

from __future__ import annotations

import asyncio
import functools
import json
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import structlog

from aicd.control.registry import law_names
from aicd.daemon import rpc
from aicd.daemon.lawstate import LawState, LawStateChannel
from aicd.daemon.mapstore import LawKey, MapStore
from aicd.engine.api import Command, Event

log = structlog.get_logger("aicd.supervisor")

#: a law's state file or one of its numbered backups (``law-<method>.json.<n>``)
_FILE_RE = re.compile(r"^law-(?P<method>[a-z0-9][a-z0-9_.-]{0,63}?)\.json(\.(?P<backup>[0-9]+))?$")
_SCHEMA_RE = re.compile(r"/state-v(?P<schema>\d+)(/|$)")
AIC = "aic"


def key_for(method: str, fingerprint: str) -> LawKey:
    """A law's store key from its fingerprint (``<law>/state-v<N>/...``: schema N;
    a fingerprint without that part is schema 1)."""
    m = _SCHEMA_RE.search(fingerprint)
    return LawKey(method, fingerprint, int(m["schema"]) if m else 1)


def _stored_fingerprint(path: Path) -> str:
    """The law fingerprint a file's record names ("" when it cannot be read: the store's
    load then reports the file as bad and sets it aside)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        fp = doc["record"]["fingerprint"]
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    return fp if isinstance(fp, str) else ""


def _refused(exc: BaseException) -> bool:
    """The engine's own ``error`` answer (aicd.daemon.events: ENGINE_REFUSED): it read
    the state and said no (another fingerprint, or the law's load_state refused it).
    Any other failure (STOPPED, ENGINE_FAULT, ...) is no verdict on the state."""
    return isinstance(exc, rpc.RpcError) and exc.code == rpc.ENGINE_REFUSED


class LawStates:
    """The LawState of each non-AIC law that published or stored a state, by method."""

    def __init__(
        self,
        state_dir: str | Path,
        belongs: Mapping[str, Any],
        backups: int,
        backup_interval_s: float,
    ) -> None:
        self.dir = Path(state_dir)
        self.belongs = dict(belongs)
        self.backups = backups
        self.backup_interval_s = backup_interval_s
        self.by_method: dict[str, LawState] = {}
        #: what went wrong with a law's state (refused by the engine, ...), newest last
        self.problems: list[str] = []
        self._on_refused: Callable[[str], None] | None = None

    def _make(self, key: LawKey) -> LawState:
        store = MapStore(
            self.dir, self.belongs, backups=self.backups,
            backup_interval_s=self.backup_interval_s, key=key,
        )  # fmt: skip
        state = LawState(store, LawStateChannel(key))
        self.by_method[key.method] = state
        return state

    # --- start-up ------------------------------------------------------------------------

    def load(self) -> None:
        """Read every ``law-<method>.json`` of an installed law (before the engine starts)."""
        if not self.dir.is_dir():
            return
        known = set(law_names())
        # method -> (backup number: 0 for the state file, n for law-<m>.json.<n>; path)
        found: dict[str, list[tuple[int, Path]]] = {}
        for path in self.dir.iterdir():
            m = _FILE_RE.fullmatch(path.name)
            if m is not None:
                found.setdefault(m["method"], []).append((int(m["backup"] or 0), path))
        for method, numbered in sorted(found.items()):
            paths = [path for _n, path in sorted(numbered)]  # newest first
            if method == AIC or method not in known:
                log.warning("law state file of a law not installed: left alone", path=str(paths[0]))
                continue
            # the key of the newest readable file: a corrupt state file must not make its
            # good backups unusable (the store then sets it aside and loads the backup)
            fingerprint = next((fp for p in paths if (fp := _stored_fingerprint(p))), "")
            state = self._make(key_for(method, fingerprint))
            state.load()
            if state.loaded.status != "loaded":
                del self.by_method[method]  # nothing usable: the engine's first event keys it

    def restore(
        self,
        post: Callable[[Command, str], Any],
        on_refused: Callable[[str], None] | None = None,
    ) -> None:
        """Give the engine each state read from disk (law.set_state); ``on_refused(method)``
        is called once the engine refused one (the law then runs cold: the caller decides
        whether it trains)."""
        self._on_refused = on_refused
        for method, state in self.by_method.items():
            res = state.loaded
            if res.status != "loaded" or res.map is None:
                continue
            op = post(state.channel.set_command(res.map), "map.set")
            op.future.add_done_callback(functools.partial(self._answer, method))
            state.engine_state = res.map
            state.info["source"] = "disk"
            log.info("law state loaded", method=method, path=res.path)

    def _answer(self, method: str, fut: asyncio.Future[dict[str, Any]]) -> None:
        state = self.by_method.get(method)
        if state is None:
            return
        exc = None if fut.cancelled() else fut.exception()
        if fut.cancelled() or (exc is not None and not _refused(exc)):
            # no verdict on the state (the daemon shutting down, the engine gone): the
            # user's learned file is kept as it is, for the next start
            why = "cancelled" if exc is None else str(exc)
            self.problems.append(
                f"the {method} state from {state.loaded.path} was not confirmed by the "
                f"engine ({why}); the file is kept"
            )
            log.warning("law state not confirmed: file kept", method=method, why=why)
            return
        if exc is None:
            return  # acked: the engine runs with it
        aside = state.store.set_aside("refused")
        problem = f"the engine refused the {method} state from {state.loaded.path}: {exc}"
        self.problems.append(f"{problem} (set aside as {aside}; the law starts cold)")
        log.error("law state refused by the engine", method=method, problem=problem, aside=aside)
        # the engine's own fingerprint keys the next state it publishes
        del self.by_method[method]
        if self._on_refused is not None:
            self._on_refused(method)

    # --- running ---------------------------------------------------------------------------

    def on_event(self, ev: Event) -> None:
        """Note a ``law_state`` event of a law other than AIC (anything else is ignored)."""
        if ev.get("ev") != "law_state":
            return
        method, fingerprint = ev.get("method"), ev.get("fingerprint")
        if method == AIC or not isinstance(method, str) or not isinstance(fingerprint, str):
            return
        state = self.by_method.get(method)
        if state is None:
            if ev.get("state") is None:
                return  # nothing learned yet: no file to make
            try:
                state = self._make(key_for(method, fingerprint))
            except ValueError as exc:  # not a name a file can carry
                log.warning("law state not kept", method=method, error=str(exc))
                return
            state.info["source"] = "learned"
        state.on_event(ev)

    def save_due(self, now_s: float, interval_s: float) -> list[LawState]:
        return [s for s in self.by_method.values() if s.save_due(now_s, interval_s)]

    # --- shut-down -------------------------------------------------------------------------

    def save_all_dirty(self) -> list[str]:
        """Save each dirty state now; the methods whose save failed."""
        failed = []
        for method, state in self.by_method.items():
            if state.final(None) and not state.save_now():
                failed.append(method)
        return failed

    # --- status ----------------------------------------------------------------------------

    def get(self, method: str) -> LawState | None:
        return self.by_method.get(method)

    def status(self, now_s: float) -> dict[str, Any]:
        return {m: s.status(now_s) for m, s in sorted(self.by_method.items())}

    def warnings(self) -> list[str]:
        out = list(self.problems[-3:])
        for method, state in sorted(self.by_method.items()):
            if state.store.last_error:
                out.append(f"{method} state save failing: {state.store.last_error}")
        return out
