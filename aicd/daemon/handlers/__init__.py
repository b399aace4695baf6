"""The supervisor's RPC methods: one dispatch table of small handlers, by group.

A handler is ``async (supervisor, client, params) -> result``; it checks every
parameter (aicd.daemon.params) before it changes anything, and raises
aicd.daemon.rpc.RpcError for a refusal. Groups: :mod:`.motion` (move, run, jog, stop),
:mod:`.lawmap` (map.*), :mod:`.axis` (reset, enable, disable, position.set,
method.set), :mod:`.observe` (status, subscribe, unsubscribe, record.*).
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, Any

from aicd.daemon.handlers import axis, lawmap, motion, observe
from aicd.daemon.params import Params
from aicd.daemon.server import Client

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor

Handler = Callable[["Supervisor", Client, Params], Awaitable[Any]]


def handler_table() -> dict[str, Handler]:
    table: dict[str, Handler] = {}
    for group in (observe.HANDLERS, motion.HANDLERS, lawmap.HANDLERS, axis.HANDLERS):
        for name, handler in group.items():
            assert name not in table, f"two handlers for {name}"
            table[name] = handler
    return table
