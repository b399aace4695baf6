"""Commands posted to the engine and the requests waiting for their outcome.

Every command the supervisor posts gets a fresh id (``new_id``, from 1 up) and an
:class:`Op`: the future a request awaits, how many ``done`` events complete it
(``expected``: 1 for a move, one per reference for a run, the training's pulse count),
and what came so far. The event router (:mod:`aicd.daemon.events`) completes ops; an
op leaves the table when its future is done (result, error or cancel).

Results (what a motion request answers), built here in one place:

* move, jog: the last ``done`` event without ``ev``;
* run: ``met`` (every reference met and all came), ``count``, ``done``, ``met_count``
  and each ``done`` as ``results``;
* train: ``met``, ``reason``, ``pulses``, ``training`` of the training's ``done``;
* stopped before its end: the same shapes with ``met: false, reason: "stopped"``.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import structlog

from aicd.daemon import rpc
from aicd.engine.api import Command, EngineLink

if TYPE_CHECKING:
    from aicd.daemon.motion import Ticket

log = structlog.get_logger("aicd.supervisor")

#: how long a request waits for the engine's ``ack`` of its command (s)
CONFIRM_TIMEOUT_S = 2.0


@dataclass
class Op:
    """A command posted to the engine whose outcome a request may be waiting for."""

    cmd_id: int
    kind: str
    future: asyncio.Future[dict[str, Any]]
    expected: int = 1
    references: list[int] = field(default_factory=list)
    results: list[dict[str, Any]] = field(default_factory=list)
    started_s: float = field(default_factory=time.monotonic)
    client: int | None = None
    progress: int = 0  # pulses seen (a training's progress)


class OpTable:
    """The ops in flight, by command id. ``link_of()`` gives the engine link or raises
    RpcError(NOT_READY)."""

    def __init__(self, link_of: Callable[[], EngineLink]) -> None:
        self._link_of = link_of
        self.pending: dict[int, Op] = {}
        self._next_id = 1

    def new_id(self) -> int:
        cid = self._next_id
        self._next_id += 1
        return cid

    def get(self, cmd_id: Any) -> Op | None:
        return self.pending.get(cmd_id) if isinstance(cmd_id, int) else None

    def post(
        self,
        command: Command,
        kind: str,
        expected: int = 1,
        *,
        cid: int | None = None,
        future: asyncio.Future[dict[str, Any]] | None = None,
        **extra: Any,
    ) -> Op:
        """Post ``command`` with id ``cid`` (new if None); raises RpcError(BUSY) when the
        engine's command ring is full (nothing posted, no op kept)."""
        link = self._link_of()
        cid = self.new_id() if cid is None else cid
        fut = future if future is not None else asyncio.get_running_loop().create_future()
        op = Op(cid, kind, fut, expected=expected, **extra)
        try:
            link.post({**command, "id": cid})
        except OverflowError:
            raise rpc.RpcError(rpc.BUSY, "the engine's command queue is full; retry") from None
        self.pending[cid] = op
        op.future.add_done_callback(lambda f: self._finished(cid, f))
        log.info("posted", cmd=command.get("cmd"), id=cid)
        return op

    def _finished(self, cid: int, fut: asyncio.Future[dict[str, Any]]) -> None:
        self.pending.pop(cid, None)
        if not fut.cancelled() and fut.exception() is not None:
            log.info("command ended with an error", id=cid, error=str(fut.exception()))

    def fail_all(self, code: int, message: str, data: Any = None) -> None:
        for op in list(self.pending.values()):
            if not op.future.done():
                op.future.set_exception(rpc.RpcError(code, message, data))


async def acked(op: Op) -> bool:
    """Wait for the engine's ``ack`` (True) or ``error`` (raised as RpcError); False if
    neither came within CONFIRM_TIMEOUT_S (posted, not confirmed)."""
    try:
        await asyncio.wait_for(asyncio.shield(op.future), CONFIRM_TIMEOUT_S)
    except TimeoutError:
        op.future.cancel()
        return False
    return True


def op_result(op: Op) -> dict[str, Any]:
    """What a finished motion request answers (see the module docstring)."""
    if op.kind == "train":
        r = op.results[-1]
        return {
            "cmd_id": op.cmd_id,
            "met": bool(r.get("met")),
            "reason": r.get("reason"),
            "pulses": r.get("pulses"),
            "training": r.get("training"),
        }
    if op.kind in ("move", "jog"):
        return {"cmd_id": op.cmd_id, **{k: v for k, v in op.results[-1].items() if k != "ev"}}
    met = [bool(r.get("met")) for r in op.results]
    return {
        "cmd_id": op.cmd_id,
        "met": all(met) and len(met) == op.expected,
        "count": op.expected,
        "done": len(op.results),
        "met_count": sum(met),
        "results": [{k: v for k, v in r.items() if k != "ev"} for r in op.results],
    }


def op_result_stopped(op: Op) -> dict[str, Any]:
    """What a motion stopped before its end answers."""
    if op.kind in ("move", "jog"):
        return {
            "cmd_id": op.cmd_id,
            "met": False,
            "reference": op.references[0] if op.references else None,
            "reason": "stopped",
        }
    if op.kind == "run":
        res = op_result(op)
        res["met"], res["reason"] = False, "stopped"
        return res
    return {"cmd_id": op.cmd_id, "reason": "stopped"}


def stopped_result(t: Ticket, reason: str) -> dict[str, Any]:
    """What a ticket ended by ``reason`` (stopped, disabled, client gone) answers."""
    if t.op is not None:
        res = op_result_stopped(t.op)
        res["reason"] = reason
        return res
    return {
        "cmd_id": t.cmd_id, "met": False, "reason": reason, "count": t.expected, "done": 0,
    }  # fmt: skip
