"""RPC handlers that watch: ``status``, ``subscribe``, ``unsubscribe``, and the
recording (``record.start``, ``record.stop``; aicd.daemon.recorder).

* ``status``: aicd.daemon.statusview.StatusView.full (every internal state);
* ``subscribe``: ``events`` (kinds of aicd.daemon.events.EVENT_KINDS, and ``samples``:
  the binned sample stream at ``samples_hz``, aicd.daemon.samplestream),
  ``status_interval_s`` (0 = no periodic status event; at most 3600 s);
* ``record.start``: ``name`` (NAME_PATTERN, optional), ``samples``, ``events`` (both
  default true): HDF5 samples and JSON-lines events, with the config and the law state
  at the start; ``record.stop`` adds the state at the end.
"""

from __future__ import annotations

import asyncio
import json
from typing import TYPE_CHECKING, Any

from aicd.daemon import rpc
from aicd.daemon.events import EVENT_KINDS
from aicd.daemon.params import Params
from aicd.daemon.recorder import NAME_PATTERN, RecordError
from aicd.daemon.server import Client

if TYPE_CHECKING:
    from aicd.daemon.supervisor import Supervisor


async def status(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    return sup.view.full()


async def subscribe(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    from aicd.daemon.samplestream import DEFAULT_SAMPLES_HZ

    kinds = p.get_str_list("events", list(EVENT_KINDS), choices=(*EVENT_KINDS, "samples"))
    interval = p.get_float("status_interval_s", 1.0, minval=0.0, maxval=3600.0, unit="s")
    rate = sup.sample_stream.rate_hz
    hz = p.get_float("samples_hz", DEFAULT_SAMPLES_HZ, minval=1.0, maxval=rate, unit="bins/s")
    p.finish()
    client.subscriptions = frozenset(kinds)
    client.status_interval_s = interval
    sup.sample_stream.configure(client, hz if "samples" in kinds else None)
    extra = {"samples_hz": hz, "bin_s": sup.sample_stream.bin_n(hz) / rate}
    return {"events": sorted(kinds), "status_interval_s": interval, **extra}


async def unsubscribe(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    client.subscriptions = frozenset()
    return {"events": []}


async def record_start(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    name = p.get_str("name", None, pattern=NAME_PATTERN, max_len=64, nullable=True)
    samples = p.get_bool("samples", True)
    events = p.get_bool("events", True)
    p.finish()
    config_json = json.dumps(rpc.to_jsonable(sup.loaded.raw))
    state_json = sup.law_state.current_json(sup.link)
    try:
        return sup.recorder.start(name, config_json, state_json, samples, events)
    except RecordError as exc:
        raise rpc.RpcError(rpc.IO_ERROR, f"record.start: {exc}") from None


async def record_stop(sup: Supervisor, client: Client, p: Params) -> dict[str, Any]:
    p.finish()
    if not sup.recorder.active:
        raise rpc.RpcError(rpc.IO_ERROR, "record.stop: no recording is running")
    return await asyncio.to_thread(sup.recorder.stop, sup.law_state.current_json(sup.link))


HANDLERS = {
    "status": status,
    "subscribe": subscribe,
    "unsubscribe": unsubscribe,
    "record.start": record_start,
    "record.stop": record_stop,
}
