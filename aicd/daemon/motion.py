"""The motion queue: one motion in the engine at a time, the rest wait their turn.

A motion is a ``move``, ``run``, ``jog`` or ``map.train`` (the cold-start training too).
Each request becomes a :class:`Ticket` with its engine command id fixed at once, so the
client can name it (``stop {"cmd_id": N}``) before it runs.

* ``queue: true`` (default): a request made while another motion runs (or waits) waits
  behind it; ``queue: false``: it is refused with ``busy`` (-32001) instead.
* A ticket is checked again when its turn comes (a fault, a disable or a lost map since
  it was queued fail it with that error, and nothing is posted).
* ``detach: true``: the request is answered at once (``{"cmd_id", "accepted", "queued"}``)
  and the motion runs whatever the client does. Otherwise the answer is the motion's
  result, and if the client goes away first (Ctrl-C, a dropped connection) its motion is
  stopped: queued, it is taken off the queue; running, the engine is told to stop.
* While it waits or runs, a request's connection gets ``progress`` notifications
  (``event`` with ``kind: progress``: state, what it waits for, how many are ahead, and
  the progress of the motion running: pulses of a training, references of a run), at
  most ``1 / PROGRESS_MIN_S`` a second, and at least every ``PROGRESS_EVERY_S``.
"""

from __future__ import annotations

import asyncio
import functools
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from aicd.daemon import rpc

if TYPE_CHECKING:
    from aicd.daemon.ops import Op

PROGRESS_MIN_S = 0.1
PROGRESS_EVERY_S = 0.5


@dataclass
class Ticket:
    cmd_id: int
    kind: str  # move | run | jog | train
    command: dict[str, Any]
    expected: int
    references: list[int]
    client: int | None
    future: asyncio.Future[dict[str, Any]]
    notify: bool = True
    state: str = "queued"  # queued | running | ended
    op: Op | None = None
    last_note_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return f"{self.kind} #{self.cmd_id}"


class MotionQueue:
    """The queue. ``start(ticket) -> Op`` posts a ticket's command (raises RpcError);
    ``check(ticket)`` raises RpcError when that motion may not start now; ``send(client, message)``
    reaches a connection (False: gone)."""

    def __init__(
        self,
        start: Callable[[Ticket], Op],
        check: Callable[[Ticket], None],
        send: Callable[[int, dict[str, Any]], bool],
        stop_engine: Callable[[], None],
    ) -> None:
        self._start = start
        self._check = check
        self._send = send
        self._stop_engine = stop_engine
        self.current: Ticket | None = None
        self.waiting: deque[Ticket] = deque()

    @property
    def busy(self) -> bool:
        return self.current is not None or bool(self.waiting)

    def busy_text(self) -> str:
        now = self.current or (self.waiting[0] if self.waiting else None)
        assert now is not None
        return f"busy: {now.label} is running (stop it, wait, or queue behind it)"

    def submit(self, ticket: Ticket, queue: bool) -> bool:
        """Queue ``ticket``; True if it had to wait. Raises RpcError(BUSY) if it would
        wait and ``queue`` is false (nothing changes then)."""
        if self.busy and not queue:
            raise rpc.RpcError(rpc.BUSY, self.busy_text())
        waits = self.busy
        self.waiting.append(ticket)
        self.advance()
        self.note(ticket, force=True)
        return waits

    def advance(self) -> None:
        """Start the next ticket if nothing runs (each is checked again at its turn)."""
        while self.current is None and self.waiting:
            t = self.waiting.popleft()
            try:
                self._check(t)
                t.op = self._start(t)
            except rpc.RpcError as exc:
                t.state = "ended"
                if not t.future.done():
                    t.future.set_exception(exc)
                continue
            t.state = "running"
            self.current = t
            t.future.add_done_callback(functools.partial(self._ended, t))
        self.note_all(force=True)

    def _ended(self, t: Ticket, _fut: object = None) -> None:
        t.state = "ended"
        if self.current is t:
            self.current = None
        self.advance()

    def remove(self, t: Ticket, result: dict[str, Any]) -> bool:
        """Take a waiting ticket off the queue, answering it with ``result``."""
        if t not in self.waiting:
            return False
        self.waiting.remove(t)
        t.state = "ended"
        if not t.future.done():
            t.future.set_result(result)
        self.note_all(force=True)
        return True

    def find(self, cmd_id: int) -> Ticket | None:
        if self.current is not None and self.current.cmd_id == cmd_id:
            return self.current
        return next((t for t in self.waiting if t.cmd_id == cmd_id), None)

    def clear(self, result_for: Callable[[Ticket], dict[str, Any]]) -> list[int]:
        """Answer every waiting ticket with ``result_for(ticket)``; their ids."""
        ids = []
        while self.waiting:
            t = self.waiting.popleft()
            t.state = "ended"
            ids.append(t.cmd_id)
            if not t.future.done():
                t.future.set_result(result_for(t))
        return ids

    def fail_waiting(self, exc: rpc.RpcError) -> None:
        while self.waiting:
            t = self.waiting.popleft()
            t.state = "ended"
            if not t.future.done():
                t.future.set_exception(exc)

    def abandon(self, t: Ticket, result: dict[str, Any]) -> None:
        """The request's client went away: stop its motion (see the module doc)."""
        if self.remove(t, result):
            return
        if self.current is t:
            self._stop_engine()

    # -- progress ------------------------------------------------------------------
    def progress(self, t: Ticket) -> dict[str, Any]:
        ahead = (
            0
            if t.state != "queued"
            else list(self.waiting).index(t) + (1 if self.current is not None else 0)
        )
        running = self.current
        shown = t if t.state == "running" else running
        prog = None
        if shown is not None and shown.op is not None:
            op = shown.op
            if shown.kind == "train":
                prog = {"done": op.progress, "count": op.expected, "what": "training pulse"}
            else:
                prog = {"done": len(op.results), "count": op.expected, "what": "reference"}
        ref = None
        if t.state == "running" and t.op is not None and t.references:
            ref = t.references[min(len(t.op.results), len(t.references) - 1)]
        return {
            "kind": "progress",
            "cmd_id": t.cmd_id,
            "motion": t.kind,
            "state": t.state,
            "waiting_for": None if t.state != "queued" or running is None else running.label,
            "ahead": ahead,
            "progress": prog,
            "reference": ref,
        }

    def note(self, t: Ticket, force: bool = False) -> None:
        if not t.notify or t.client is None or t.state == "ended":
            return
        now = time.monotonic()
        if not force and now - t.last_note_s < PROGRESS_MIN_S:
            return
        t.last_note_s = now
        self._send(t.client, rpc.notification_message("event", self.progress(t)))

    def note_all(self, force: bool = False) -> None:
        for t in ([self.current] if self.current is not None else []) + list(self.waiting):
            self.note(t, force)

    def note_stale(self) -> None:
        """The pump's tick: a note to every request that has had none for a while."""
        now = time.monotonic()
        for t in ([self.current] if self.current is not None else []) + list(self.waiting):
            if now - t.last_note_s >= PROGRESS_EVERY_S:
                self.note(t, force=True)

    def status(self) -> list[dict[str, Any]]:
        return [{"kind": t.kind, "cmd_id": t.cmd_id, "client": t.client} for t in self.waiting]
