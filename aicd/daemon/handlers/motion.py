"""RPC handlers of motion: ``move``, ``run``, ``jog``, ``stop``.

Every parameter is checked before anything is queued or posted, so a refused request
changes nothing. A motion becomes a ticket of the motion queue (aicd.daemon.motion):

* ``move``: ``reference`` (counts, within ``reference_limit_counts`` and the engine's
  soft limits); ``run``: ``references`` (1..``max_references`` of them); ``jog``:
  ``counts`` (nonzero, relative, capped at ``jog_max_pulse_us`` per pulse);
* each: ``tolerance`` (counts, 0..``max_tolerance_counts``), ``method`` (a law of the
  registry, aicd.control.registry.law_names, or null: the engine's), ``queue``
  (default true), ``detach`` (default false; ``wait: false`` is the older spelling);
* AIC (named, or the engine's method) with no map is refused (NO_MAP) unless a
  training is under way (the motion queues behind it).

``stop`` (any role: it only zeroes and ends motion) without ``cmd_id`` empties the
queue and stops what runs; with ``cmd_id`` it takes that ticket off the queue, or
stops it if it is the one running.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import TYPE_CHECKING, Any

import structlog

from aicd.control.registry import law_names
from aicd.daemon import commands, rpc
from aicd.daemon.motion import Ticket
from aicd.daemon.ops import op_result_stopped, stopped_result
from aicd.daemon.params import Params
from aicd.daemon.server import Client

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")

_STOP_GRACE_S = 1.0


async def move(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    lo, hi = sup.reference_range()
    ref = p.get_int("reference", minval=lo, maxval=hi, unit="counts")
    return await start_motion(sup, client, p, "move", [ref])


async def run(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    lo, hi = sup.reference_range()
    refs = p.get_int_list(
        "references", minval=lo, maxval=hi, min_len=1,
        max_len=sup.dcfg.max_references, unit="counts",
    )  # fmt: skip
    return await start_motion(sup, client, p, "run", refs)


async def jog(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    lim = sup.dcfg.reference_limit_counts
    counts = p.get_int("counts", minval=-lim, maxval=lim, unit="counts")
    if counts == 0:
        raise rpc.RpcError(
            rpc.INVALID_PARAMS,
            "jog: invalid 'counts': expected a nonzero integer of counts, got 0",
            {"param": "counts"},
        )
    return await start_motion(sup, client, p, "jog", [counts])


async def start_motion(
    sup: Supervisor, client: Client, p: Params, kind: str, refs: list[int]
) -> dict[str, Any]:
    """The shared tail of move, run and jog: tolerance, method, queue; check; queue."""
    tol = p.get_int("tolerance", 0, minval=0, maxval=sup.dcfg.max_tolerance_counts, unit="counts")
    method = p.get_str("method", None, choices=law_names(), nullable=True)
    queue, detach = queue_params(p)
    p.finish()
    sup.check_can_move_now(kind, method)
    law = sup.law_state
    if (method or sup.view.method()) == "aic" and law.current(sup.engine()) is None:
        why = law.info.get("problems") or [f"map source: {law.source}"]
        if law.source != "training":
            raise rpc.RpcError(
                rpc.NO_MAP,
                f"{kind}: the AIC method has no map ({why[-1]}); "
                "aicctl map train (or map.import) first",
            )
    command = commands.motion(kind, refs, tol, method, sup.dcfg.jog_max_pulse_us)
    t = sup.ticket(kind, command, client, expected=len(refs), references=refs)
    if kind == "jog":
        t.references = []  # relative: the absolute reference is the engine's
    return await await_ticket(sup, t, queue, detach)


def queue_params(p: Params) -> tuple[bool, bool]:
    """``queue`` (default true), ``detach`` (default false; ``wait: false`` is the
    older spelling of ``detach: true``)."""
    queue = p.get_bool("queue", True)
    detach = p.get_bool("detach", False)
    if not p.get_bool("wait", True):
        detach = True
    return queue, detach


async def await_ticket(sup: Supervisor, t: Ticket, queue: bool, detach: bool) -> dict[str, Any]:
    if detach:
        t.notify = False
    waits = sup.queue.submit(t, queue)
    if detach:
        return {"cmd_id": t.cmd_id, "accepted": True, "queued": waits}
    try:
        return await asyncio.shield(t.future)
    except asyncio.CancelledError:
        # the client went away (or the daemon is closing its connections): a motion
        # nobody waits for any more is stopped, unless it was detached
        if not t.future.done():
            log.warning("client gone: stopping its motion", cmd_id=t.cmd_id, kind=t.kind)
            sup.queue.abandon(t, stopped_result(t, "client gone"))
        raise


async def stop(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    target: int | None = p.get_int("cmd_id", None, minval=1)
    p.finish()
    sup.engine()
    log.warning("stop requested", client=client.id, uid=client.uid, cmd_id=target)
    if target is not None:
        t = sup.queue.find(target)
        if t is None:
            return {"cmd_id": None, "stopped": None, "dequeued": []}
        if sup.queue.remove(t, stopped_result(t, "stopped")):
            return {"cmd_id": None, "stopped": None, "dequeued": [target]}
    dequeued: list[int] = (
        [] if target is not None else sup.queue.clear(lambda t: stopped_result(t, "stopped"))
    )
    cid = sup.ops.new_id()
    try:
        sup.engine().post(commands.stop(cid))
    except OverflowError:
        raise rpc.RpcError(rpc.BUSY, "the engine's command queue is full; retry") from None
    op = sup.motion
    if op is not None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(asyncio.shield(op.future), _STOP_GRACE_S)
        if not op.future.done():
            op.future.set_result({**op_result_stopped(op)})
    return {
        "cmd_id": cid,
        "stopped": op.cmd_id if op is not None else None,
        "dequeued": dequeued,
    }


HANDLERS = {"move": move, "run": run, "jog": jog, "stop": stop}
