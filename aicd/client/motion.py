"""Motion requests as aicctl makes them: ``move``, ``run``, ``jog``, ``map train``,
``map reset``.

A motion request waits its turn behind a running motion by default (the daemon queues
it and sends this connection ``progress`` notifications); ``--no-wait`` sends
``queue: false`` (a running motion answers ``busy`` at once) and ``--detach`` sends
``detach: true`` (answered at once; the motion runs on whatever the client does). Both
are sent only when set, so a daemon that predates them still takes plain requests.

While waiting, the progress is one updating line on stderr when that is a terminal.
The wait has no overall limit, but silence does: see :meth:`AicdClient.wait`. Before
it is sent, a motion waits up to ``--wait-daemon`` s (60) for a daemon that is still
coming up (no socket yet, or ``starting``), so ``aicd run ... & aicctl move 2000`` works.

Ctrl-C (SIGINT) on a waiting request sends ``stop`` on a fresh connection -- with
``{"cmd_id": N}`` once a progress notification told N, else ``{}`` (the e-stop) -- then
prints ``stopped`` and exits 130. A detached request is not stopped.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

from aicd.client import AicdClient, ConnectionFailed, RemoteError
from aicd.client.fmt import fmt_detached, fmt_progress
from aicd.client.output import EXIT_INTERRUPTED, EXIT_NOT_MET, EXIT_USAGE, Output
from aicd.client.parser import DEFAULT_WAIT_DAEMON_S

#: the protocol's "not ready" error (docs/protocol.md): the daemon is starting or stopping
NOT_READY = -32003
CONFIRM_TRAINING = "this fires full-voltage training pulses and moves the axis; type yes: "


class Interrupted(Exception):
    """Ctrl-C was handled (stop sent or not needed); ``code`` is aicctl's exit status."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class Progress:
    """The progress line on a terminal (nothing when not a terminal): the waiting line from
    ``progress`` notifications, and for a trajectory a bar from its ``done`` events."""

    def __init__(self, total: int, stream: TextIO, enabled: bool, label: str = "") -> None:
        self.total = total
        self.stream = stream
        self.enabled = enabled and stream.isatty()
        self.label = label
        self.done = 0
        self.met = 0
        self.cmd_id: int | None = None  # ours, once a progress notification names it
        self._shown = False

    def update(self, ev: dict[str, Any]) -> None:
        kind = ev.get("kind")
        if kind == "progress":
            cid = ev.get("cmd_id")
            if isinstance(cid, int) and not isinstance(cid, bool):
                self.cmd_id = cid
            if ev.get("state") == "running" and self.done and self.total > 1:
                return  # the bar says more
            self._show(fmt_progress(ev, self.label))
        elif kind == "done" and self.total > 1:
            self.done += 1
            self.met += bool(ev.get("met"))
            width = 30
            filled = width * min(self.done, self.total) // max(self.total, 1)
            bar = "#" * filled + "-" * (width - filled)
            self._show(f"[{bar}] {self.done}/{self.total} met {self.met} (y={ev.get('y')})")

    def _show(self, text: str) -> None:
        if self.enabled:
            self.stream.write(f"\r{text}\x1b[K")
            self.stream.flush()
            self._shown = True

    def finish(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False


@dataclass
class Motion:
    label: str  # as the user calls it: "move", "run", "jog", "map train"
    method: str  # the protocol method
    params: dict[str, Any] = field(default_factory=dict)
    count: int = 1  # references, for run's bar
    detach: bool = False


def motion_params(args: argparse.Namespace, params: dict[str, Any]) -> dict[str, Any]:
    """Add the shared options; queue and detach only when not at their defaults."""
    if getattr(args, "tol", None) is not None:
        params["tolerance"] = args.tol
    if getattr(args, "method", None):
        params["method"] = args.method
    if getattr(args, "no_wait", False):
        params["queue"] = False
    if getattr(args, "detach", False):
        params["detach"] = True
    return params


def confirm_training(args: argparse.Namespace, out: Output) -> bool:
    """``map reset``/``map train`` on a terminal want ``--yes`` or a typed ``yes``."""
    if getattr(args, "yes", False) or not out.stdin.isatty():
        return True
    out.err.write(CONFIRM_TRAINING)
    out.err.flush()
    try:
        answer = out.stdin.readline()
    except KeyboardInterrupt:
        out.err.write("\n")
        raise Interrupted(EXIT_INTERRUPTED) from None
    return answer.strip() == "yes"


def wait_for_daemon(args: argparse.Namespace, out: Output) -> None:
    """Until ``--wait-daemon`` runs out (60 s for a motion): wait while the socket is
    missing or refuses, or the daemon answers that it is still starting (a motion asked
    for right after ``aicd run``). Anything else -- a daemon that answers, or one that
    does not answer at all -- is left to the request itself."""
    wait_s = DEFAULT_WAIT_DAEMON_S if args.wait_daemon is None else float(args.wait_daemon)
    deadline = time.monotonic() + wait_s
    told = False
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        try:
            with AicdClient(args.socket, args.timeout or None, left) as c:
                c.call("status")
            return
        except RemoteError as exc:
            if exc.code != NOT_READY:
                return
        except ConnectionFailed:
            return  # no daemon came up in time, or it does not answer: the request says so
        if not told and out.err.isatty():
            out.err.write(f"aicctl: waiting for aicd at {args.socket} to finish starting\n")
            out.err.flush()
            told = True
        time.sleep(0.2)


def run_motion(args: argparse.Namespace, out: Output, motion: Motion) -> Any:
    """Send the request and wait for its answer (see the module header); the result."""
    wait_for_daemon(args, out)
    timeout = args.timeout or None
    show = not getattr(args, "no_progress", False)
    progress = Progress(motion.count, out.err, show, motion.label.split()[-1])
    sent = False
    with AicdClient(args.socket, timeout) as c:
        try:
            if motion.detach:
                sent = True
                return c.call(motion.method, motion.params)
            if motion.count > 1:
                c.call("subscribe", {"events": ["done"], "status_interval_s": 0})
            sent = True
            rid = c.send(motion.method, motion.params)
            try:
                return c.await_answer(rid, progress.update, timeout)
            finally:
                progress.finish()
        except KeyboardInterrupt:
            progress.finish()
            raise Interrupted(_interrupted(args, out, motion, progress.cmd_id, sent)) from None


def _interrupted(
    args: argparse.Namespace, out: Output, motion: Motion, cmd_id: int | None, sent: bool
) -> int:
    what = f"aicctl: {motion.label}: interrupted"
    if not sent:
        out.err.write(f"{what} (nothing was sent)\n")
        return EXIT_INTERRUPTED
    if motion.detach:
        out.err.write(f"{what}; a detached motion runs on (aicctl stop stops it)\n")
        return EXIT_INTERRUPTED
    params: dict[str, Any] = {} if cmd_id is None else {"cmd_id": cmd_id}
    try:
        with AicdClient(args.socket, timeout_s=args.timeout or None) as s:
            r = s.call("stop", params)
    except KeyboardInterrupt:
        out.err.write(f"{what} again: stop not confirmed (aicctl stop stops it)\n")
        return EXIT_NOT_MET
    except ConnectionFailed as exc:
        out.err.write(f"{what}, but stop failed: {exc} (the motion may go on)\n")
        return EXIT_USAGE
    except RemoteError as exc:
        out.err.write(f"{what}, but stop was refused: {exc.message} (the motion may go on)\n")
        return EXIT_NOT_MET
    out.result({"interrupted": True, "stop": r}, lambda _v: "stopped")
    return EXIT_INTERRUPTED


def print_detached(out: Output, motion: Motion, r: Any) -> None:
    out.result(r, lambda v: fmt_detached(motion.label, v if isinstance(v, dict) else {}))
