"""RPC handlers of the laws' learned states: AIC's map (``map.get``, ``map.export``,
``map.import``, ``map.train``, ``map.reset``) and any law's (``law.get``).

* ``law.get``: ``method`` (a registry law; default: the engine's method): the state the
  engine last published for it (AIC: its map), its source (disk, learned, trained,
  imported, none), its file, its law fingerprint and whether it waits for a save;

* ``map.get``: the state the engine holds, its source and why motion is refused (if so);
* ``map.export``: the state as a document of the store's format (aicd.daemon.mapstore),
  fingerprinted with the running config;
* ``map.import``: exactly one of ``document`` (an exported file; its fingerprint must
  match unless ``force``) or ``map`` (a bare state); validated before anything is
  posted; idle only; saved at once when the engine acknowledges it;
* ``map.train``: a training ticket (queued like any motion);
* ``law.train``: ``method`` (a trainable or hybrid registry law; default: the engine's
  method): that law's open-loop cold start as a training ticket (AIC: as ``map.train``);
  the state it learns is published by the engine and saved like any law's;
* ``map.reset``: idle only: the engine forgets its state, ``map.json`` is set aside
  (``map.json.reset-<UTC time>``), then a training runs.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Any

import structlog

from aicd.control.registry import law_names, plugin
from aicd.daemon import commands, rpc
from aicd.daemon.handlers.motion import await_ticket, queue_params
from aicd.daemon.mapstore import MapFileError, check_map, make_document, parse_document
from aicd.daemon.motion import Ticket
from aicd.daemon.ops import acked
from aicd.daemon.params import Params
from aicd.daemon.server import Client

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")


async def map_get(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    law = sup.law_state
    return {"map": law.current(sup.engine()), "source": law.source, "refused": law.refused}


async def map_export(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    m = sup.law_state.current(sup.engine())
    if m is None:
        raise rpc.RpcError(rpc.NO_MAP, "no map to export (the method is not AIC)")
    try:
        return make_document(m, sup.store.belongs, saves=sup.store.saves)
    except MapFileError as exc:
        raise rpc.RpcError(rpc.INTERNAL_ERROR, f"the engine's map is invalid: {exc}") from None


async def map_import(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    doc = p.get_object("document", None)
    bare = p.get_object("map", None)
    force = p.get_bool("force", False)
    p.finish()
    if (doc is None) == (bare is None):
        raise rpc.RpcError(
            rpc.INVALID_PARAMS,
            "map.import: expected exactly one of 'document' (an exported aicd map file) "
            "or 'map' (a bare map object)",
        )
    try:
        if doc is not None:
            m = parse_document(doc, None if force else sup.store.fingerprint)
        else:
            m = check_map(bare)
    except MapFileError as exc:
        raise rpc.RpcError(
            rpc.INVALID_PARAMS, f"map.import: {exc}", {"param": "document" if doc else "map"}
        ) from None
    sup.check_can_command()
    sup.check_idle()
    law = sup.law_state
    op = sup.ops.post(law.channel.set_command(m), "map.set")
    if not await acked(op):
        return {"cmd_id": op.cmd_id, "confirmed": False, "saved": None}
    law.imported(m)  # acknowledged: the engine holds m
    await asyncio.to_thread(law.save_now)
    return {"cmd_id": op.cmd_id, "confirmed": True, "saved": str(sup.store.path)}


async def map_train(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    queue, detach = queue_params(p)
    p.finish()
    sup.check_can_move_now("train")
    return await await_ticket(sup, queue_training(sup, client, "train"), queue, detach)


async def map_reset(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    _queue, detach = queue_params(p)
    p.finish()
    sup.check_can_move_now("train")
    sup.check_idle()  # the state is replaced now: never behind a running motion
    law = sup.law_state
    sup.ops.post(law.channel.set_command(None), "map.set")
    aside = await asyncio.to_thread(sup.store.set_aside, "reset")
    law.dirty = False
    log.warning("map reset: the learned map is forgotten", kept_as=aside)
    return await await_ticket(sup, queue_training(sup, client, "reset"), False, detach)


def trainable_law_names() -> tuple[str, ...]:
    """The registry laws with an open-loop cold start (a hybrid trains its AIC part)."""
    return tuple(n for n in law_names() if plugin(n).kind in ("trainable", "hybrid"))


async def law_train(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    named = p.get_str("method", None, choices=trainable_law_names(), nullable=True)
    queue, detach = queue_params(p)
    p.finish()
    method = named or sup.view.method()
    if method not in trainable_law_names():
        raise rpc.RpcError(
            rpc.INVALID_PARAMS,
            f"method: the engine's method {method!r} has no training; name one of "
            + ", ".join(trainable_law_names()),
        )
    sup.check_can_move_now("train")
    return await await_ticket(sup, queue_training(sup, client, "train", method), queue, detach)


def queue_training(sup: Supervisor, client: Client | None, why: str, method: str = "aic") -> Ticket:
    """A training ticket of ``method`` (the caller submits it; the cold start, client
    None, here). AIC's goes through its map's channel; another law's state reaches its
    store through the engine's law_state events."""
    aic = sup.loaded.config.controller.aic
    n = len(aic.training_pulses_us)
    if method != "aic":
        t = sup.ticket("train", commands.law_train(method), client, expected=n)
        log.info("training", method=method, why=why, client=None if client is None else client.id)
        if client is None:
            sup.queue.submit(t, queue=True)
        return t
    law = sup.law_state
    t = sup.ticket("train", law.channel.train_command(), client, expected=n)
    t.future.add_done_callback(law.training_ended)
    law.training_started()
    log.info("training", why=why, client=None if client is None else client.id)
    if client is None:
        sup.queue.submit(t, queue=True)
    return t


async def law_get(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    named = p.get_str("method", None, choices=law_names(), nullable=True)
    p.finish()
    method = named or sup.view.method()
    law = sup.law_state if method == "aic" else sup.law_states.get(method)
    if law is None:
        return {"method": method, "state": None, "source": "none", "path": None,
                "fingerprint": None, "dirty": False}  # fmt: skip
    return {
        "method": method,
        "state": law.current(sup.engine()),
        "source": law.source,
        "path": str(law.store.path),
        "fingerprint": law.store.key.fingerprint,
        "dirty": law.dirty,
    }


HANDLERS = {
    "law.get": law_get,
    "map.get": map_get,
    "map.export": map_export,
    "map.import": map_import,
    "map.train": map_train,
    "map.reset": map_reset,
    "law.train": law_train,
}
