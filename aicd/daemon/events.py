"""Event routing: each engine event (aicd.engine.api) to whoever waits for it.

In this order, for every event the pump polls:

1. the recording, while one runs;
2. the op it names (``cmd_id``), if a request waits for it:

   * ``pulse``: counted (``pulses``, ``last_pulse``), the op's progress + 1;
   * ``done``: kept (``last_done``); appended to the op's results; the op completes at
     its ``last`` done (or when ``expected`` came; a training at its first);
   * ``ack``: enable/disable set ``enabled``; position.set saves the offset; an op
     waiting for an ack (:data:`ACKED_COMMANDS`) completes with the ack's fields;
   * ``fault``: kept (``fault``), every waiting op fails with ENGINE_FAULT;
   * ``error``: the op fails with ENGINE_REFUSED (nothing changed in the engine);

3. the law states: AIC's (:meth:`aicd.daemon.lawstate.LawState.on_event`), every
   other law's (:meth:`aicd.daemon.lawstates.LawStates.on_event`);
4. ``state``: the engine's state;
5. every subscriber of that kind (``other`` for kinds not in :data:`EVENT_KINDS`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import structlog

from aicd.daemon import rpc
from aicd.daemon.ops import op_result
from aicd.engine.api import Event

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

log = structlog.get_logger("aicd.supervisor")

EVENT_KINDS: tuple[str, ...] = (
    "pulse", "done", "fault", "error", "map", "state", "ack", "status",
)  # fmt: skip
#: engine commands answered by an ``ack`` event (a request waits for it: ops.acked)
ACKED_COMMANDS = ("map.set", "method.set", "reset", "enable", "disable", "position.set")


def route_event(sup: Supervisor, ev: Event) -> None:
    kind = str(ev.get("ev"))
    if sup.recorder.active:
        sup.recorder.add_event(ev)
    op = sup.ops.get(ev.get("cmd_id"))
    if kind == "pulse":
        sup.pulses += 1
        sup.last_pulse = ev
        if op is not None:
            op.progress += 1
            sup.queue.note_all()
    elif kind == "done":
        sup.last_done = ev
        if op is not None:
            op.results.append(ev)
            last = bool(ev.get("last", False)) or len(op.results) >= op.expected
            if (op.kind == "train" or last) and not op.future.done():
                op.future.set_result(op_result(op))
            sup.queue.note_all()
    elif kind == "ack":
        if ev.get("cmd") in ("enable", "disable"):
            sup.enabled = bool(ev.get("enabled"))
        if ev.get("cmd") == "position.set" and isinstance(ev.get("offset_counts"), int):
            sup.position.changed(int(ev["offset_counts"]))
        if op is not None and op.kind in ACKED_COMMANDS:
            sup.view.forget_engine_status()
            if op.kind == "reset":
                sup.fault = None
            if not op.future.done():
                extra = {k: v for k, v in ev.items() if k not in ("ev", "cmd", "cmd_id", "t")}
                op.future.set_result({"cmd_id": op.cmd_id, "ack": ev.get("cmd"), **extra})
    elif kind == "fault":
        sup.fault = dict(ev)
        log.error("engine fault", reason=ev.get("reason"), detail=ev.get("detail"))
        sup.ops.fail_all(
            rpc.ENGINE_FAULT,
            f"engine fault: {ev.get('reason')}: {ev.get('detail', '')}",
            {"fault": sup.fault},
        )
    elif kind == "error":
        log.warning("engine refused a command", id=ev.get("cmd_id"), message=ev.get("message"))
        if op is not None and not op.future.done():
            op.future.set_exception(
                rpc.RpcError(rpc.ENGINE_REFUSED, f"engine refused: {ev.get('message')}")
            )
    elif kind == "state":
        sup.engine_state = str(ev.get("state"))
    sup.law_state.on_event(ev)
    sup.law_states.on_event(ev)
    sup.server.broadcast(kind if kind in EVENT_KINDS else "other", dict(ev))
