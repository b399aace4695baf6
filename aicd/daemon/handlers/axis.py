"""RPC handlers of the axis itself: ``reset``, ``enable``, ``disable``, ``position.set``,
``method.set``. Each posts one engine command and waits for its ``ack`` (at most
aicd.daemon.ops.CONFIRM_TIMEOUT_S; ``confirmed: false`` when none came).

* ``reset``: leave an engine FAULT (the engine re-activates the driver; output zero);
  ``was_fault`` says whether there was one;
* ``enable``: driver ACTIVE again (not in a fault);
* ``disable``: output zero, driver INACTIVE, every motion (running or queued) ends;
  allowed in any state but start-up, a fault included (never refused, for safety);
* ``position.set``: idle only; ``position`` (counts) becomes the reported position;
  the engine's offset is saved in the state dir (aicd.daemon.positionstore);
* ``method.set``: idle only; ``method`` one of the registry's laws.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import structlog

from aicd.control.registry import law_names
from aicd.daemon import commands, rpc
from aicd.daemon.ops import acked, stopped_result
from aicd.daemon.params import Params
from aicd.daemon.server import Client

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")


async def reset(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    if sup.state != "ready":
        raise rpc.RpcError(rpc.NOT_READY, f"the daemon is {sup.state}, not ready")
    had_fault = sup.fault is not None
    op = sup.ops.post(commands.simple("reset"), "reset")
    confirmed = await acked(op)
    was_fault = op.future.result().get("was_fault", had_fault) if confirmed else had_fault
    if confirmed:
        sup.fault = None
    if was_fault:
        log.warning("fault reset", client=client.id, uid=client.uid, confirmed=confirmed)
    return {
        "cmd_id": op.cmd_id,
        "confirmed": confirmed,
        "fault": sup.fault,
        "was_fault": bool(was_fault),
    }


async def enable(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    sup.check_can_command()
    op = sup.ops.post(commands.simple("enable"), "enable")
    confirmed = await acked(op)
    log.warning("actuator enabled", client=client.id, uid=client.uid, confirmed=confirmed)
    return {"cmd_id": op.cmd_id, "enabled": sup.enabled, "confirmed": confirmed}


async def disable(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    if sup.state not in ("ready", "stopping"):
        raise rpc.RpcError(rpc.NOT_READY, f"the daemon is {sup.state}, not ready")
    dequeued = sup.queue.clear(lambda t: stopped_result(t, "disabled"))
    op = sup.ops.post(commands.simple("disable"), "disable")
    confirmed = await acked(op)
    log.warning("actuator disabled", client=client.id, uid=client.uid, confirmed=confirmed)
    return {
        "cmd_id": op.cmd_id, "enabled": sup.enabled, "confirmed": confirmed,
        "dequeued": dequeued,
    }  # fmt: skip


async def position_set(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    lim = sup.dcfg.reference_limit_counts
    pos = p.get_int("position", 0, minval=-lim, maxval=lim, unit="counts")
    p.finish()
    sup.check_can_command()
    sup.check_idle()
    op = sup.ops.post(commands.position_set(pos), "position.set")
    if not await acked(op):
        return {"cmd_id": op.cmd_id, "confirmed": False}
    r = op.future.result()
    log.warning("position set", client=client.id, uid=client.uid, **r)
    return {
        "cmd_id": op.cmd_id,
        "confirmed": True,
        "position_counts": r.get("position_counts"),
        "offset_counts": r.get("offset_counts"),
    }


async def method_set(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    method = p.get_str("method", choices=law_names())
    p.finish()
    sup.check_can_command()
    sup.check_idle()
    op = sup.ops.post(commands.method_set(method), "method.set")
    confirmed = await acked(op)
    return {"cmd_id": op.cmd_id, "method": method, "confirmed": confirmed}


HANDLERS = {
    "reset": reset,
    "enable": enable,
    "disable": disable,
    "position.set": position_set,
    "method.set": method_set,
}
