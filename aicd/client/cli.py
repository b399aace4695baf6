"""``aicctl``: the command client for a running aicd (Unix socket, JSON-RPC 2.0).

Exit codes scripts can rely on: 0 done / reference met; 1 not met, engine fault, or the
daemon refused the request (busy, no map, ...); 2 usage error (bad arguments, bad
trajectory file, a request the daemon calls invalid) or no connection / no answer in
time; 130 interrupted (Ctrl-C; a waiting motion is stopped first). Every failure prints
one line on stderr: ``aicctl: <message>`` for the daemon's answers (they name what they
are about), ``aicctl: <command>: <reason>`` for aicctl's own.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from aicd.client import AicdClient, ConnectionFailed, NoAnswer, RemoteError
from aicd.client.fmt import (
    fmt_done,
    fmt_event,
    fmt_law,
    fmt_map,
    fmt_run,
    fmt_status,
    num,
    one_prefix,
)
from aicd.client.motion import (
    Interrupted,
    Motion,
    confirm_training,
    motion_params,
    print_detached,
    run_motion,
)
from aicd.client.output import (
    EXIT_INTERRUPTED,
    EXIT_NOT_MET,
    EXIT_OK,
    EXIT_USAGE,
    Output,
    UsageError,
)
from aicd.client.parser import METHODS, build_parser

__all__ = ["METHODS", "build_parser", "main", "read_trajectory"]
MOTIONS = ("move", "run", "jog")


def read_trajectory(source: str, stdin: TextIO | None = None) -> list[int]:
    """References from a file or stdin: one integer per line; ``#`` starts a comment."""
    if source == "-":
        text, name = (stdin or sys.stdin).read(), "<stdin>"
    else:
        try:
            text, name = Path(source).read_text(encoding="utf-8"), source
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"{source}: cannot read: {getattr(exc, 'strerror', exc)}") from None
    refs: list[int] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        item = line.split("#", 1)[0].strip()
        if not item:
            continue
        try:
            refs.append(int(item, 10))
        except ValueError:
            raise UsageError(
                f"{name}:{lineno}: expected one integer reference (counts), got {item[:40]!r}"
            ) from None
    if not refs:
        raise UsageError(f"{name}: no references in it")
    return refs


def _motion_command(args: argparse.Namespace, out: Output) -> int:
    cmd = args.command
    if cmd == "move":
        motion = Motion("move", "move", motion_params(args, {"reference": args.reference}))
    elif cmd == "jog":
        motion = Motion("jog", "jog", motion_params(args, {"counts": args.counts}))
    else:
        refs = read_trajectory(args.file, out.stdin)
        motion = Motion("run", "run", motion_params(args, {"references": refs}), len(refs))
    motion.detach = bool(args.detach)
    r = run_motion(args, out, motion)
    if motion.detach:
        print_detached(out, motion, r)
        return EXIT_OK
    out.result(r, fmt_run if cmd == "run" else fmt_done)
    return EXIT_OK if r.get("met") else EXIT_NOT_MET


def _training(args: argparse.Namespace, out: Output) -> int:
    label = f"map {args.action}"
    if not confirm_training(args, out):
        out.err.write(f"aicctl: {label}: not confirmed, nothing done (--yes skips the question)\n")
        return EXIT_NOT_MET
    law = getattr(args, "method", None) if args.action == "train" else None
    if law is not None and law != "aic":
        label = f"map train --method {law}"
        motion = Motion(label, "law.train", motion_params(args, {"method": law}))
    else:
        motion = Motion(label, f"map.{args.action}", motion_params(args, {}))
    motion.detach = bool(getattr(args, "detach", False))
    r = run_motion(args, out, motion)
    if motion.detach:
        print_detached(out, motion, r)
        return EXIT_OK

    def human(v: dict[str, Any]) -> str:
        if v.get("met") is False:
            return f"{label}: NOT trained ({v.get('reason')}) (#{v.get('cmd_id')})"
        pulses = f" in {v['pulses']} pulses" if v.get("pulses") is not None else ""
        return f"{label}: {v.get('reason') or 'done'}{pulses} (#{v.get('cmd_id')})"

    out.result(r, human)
    return EXIT_NOT_MET if r.get("met") is False else EXIT_OK


def run_command(args: argparse.Namespace, out: Output) -> int:
    cmd = args.command
    if cmd in MOTIONS:
        return _motion_command(args, out)
    if cmd == "map" and args.action in ("reset", "train"):
        return _training(args, out)
    with AicdClient(args.socket, args.timeout or None, args.wait_daemon or 0.0) as c:
        if cmd == "status":
            out.result(c.call("status"), fmt_status)
            return EXIT_OK
        if cmd == "map":
            return _map_command(c, args, out)
        if cmd == "position":
            return _position(c, args, out)
        if cmd in ("enable", "disable"):
            r = c.call(cmd)
            out.result(r, _fmt_enabled)
            return EXIT_OK if bool(r.get("enabled")) == (cmd == "enable") else EXIT_NOT_MET
        if cmd == "method":
            if args.name is None:
                s = c.call("status")
                out.result({"method": s.get("method")}, lambda v: str(v["method"]))
                return EXIT_OK
            r = c.call("method.set", {"method": args.name})
            out.result(
                r,
                lambda v: f"method {v['method']}" + ("" if v["confirmed"] else " (not confirmed)"),
            )
            return EXIT_OK
        if cmd == "law":
            out.result(c.call("law.get", {"method": args.name}), fmt_law)
            return EXIT_OK
        if cmd == "record":
            return _record(c, args, out)
        if cmd == "watch":
            return _watch(c, args, out)
        if cmd == "stop":
            r = c.call("stop")
            out.result(r, _fmt_stopped)
            return EXIT_OK
        if cmd == "reset":
            return _reset(c, out)
    raise UsageError(f"unknown command {cmd!r}")


def _fmt_stopped(v: dict[str, Any]) -> str:
    what = f"#{v['stopped']} stopped" if v.get("stopped") is not None else "nothing was running"
    dequeued = v.get("dequeued") or []
    queue = f", {len(dequeued)} queued dropped" if dequeued else ""
    return f"stopped (output zero): {what}{queue}"


def _fmt_enabled(v: dict[str, Any]) -> str:
    return "enabled" if v.get("enabled") else "disabled (driver inactive, output zero)"


def _position(c: AicdClient, args: argparse.Namespace, out: Output) -> int:
    if args.action is None:
        s = c.call("status")
        offset = s.get("position_offset_counts", s.get("offset_counts"))
        v = {"position_counts": s.get("position_counts"), "offset_counts": offset}
    else:
        target = 0 if args.action == "zero" else args.position
        v = c.call("position.set", {"position": target})
    out.result(
        v,
        lambda r: (
            f"position {num(r.get('position_counts'))} counts"
            + (f" (offset {num(r['offset_counts'])})" if r.get("offset_counts") else "")
        ),
    )
    return EXIT_OK


def _reset(c: AicdClient, out: Output) -> int:
    before = c.call("status").get("fault")  # for daemons that do not say was_fault
    r = c.call("reset")
    was_fault = r.get("was_fault", before is not None)

    def human(v: dict[str, Any]) -> str:
        if not v.get("confirmed"):
            return "reset not confirmed"
        return "fault cleared" if was_fault else "no fault to clear"

    out.result(r, human)
    return EXIT_OK if r.get("confirmed") else EXIT_NOT_MET


def _record(c: AicdClient, args: argparse.Namespace, out: Output) -> int:
    if args.action == "start":
        params = {"name": args.name, "samples": not args.no_samples, "events": not args.no_events}
        r = c.call("record.start", params)
        out.result(
            r,
            lambda v: (
                f"recording {v['name']}: {v['samples_file'] or ''} {v['events_file'] or ''}"
            ).rstrip(),
        )
        return EXIT_OK
    r = c.call("record.stop")
    out.result(
        r,
        lambda v: (
            f"stopped {v['name']}: {v['samples_written']} samples "
            f"({v['samples_dropped']} dropped), {v['events_written']} events"
            + (f"; error: {v['error']}" if v.get("error") else "")
        ),
    )
    return EXIT_OK if not r.get("error") else EXIT_NOT_MET


def _watch(c: AicdClient, args: argparse.Namespace, out: Output) -> int:
    params: dict[str, Any] = {}
    if args.events:
        params["events"] = [e.strip() for e in args.events.split(",") if e.strip()]
    c.call("subscribe", params)
    try:
        for ev in c.events(idle_s=args.timeout or None):
            out.result(ev, fmt_event)
    except KeyboardInterrupt:
        return EXIT_OK
    return EXIT_OK


def _map_command(c: AicdClient, args: argparse.Namespace, out: Output) -> int:
    if args.action == "show":
        out.result(c.call("map.get"), fmt_map)
        return EXIT_OK
    if args.action == "export":
        doc = c.call("map.export")
        text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
        if args.file == "-":
            out.out.write(text)
            return EXIT_OK
        try:
            Path(args.file).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"{args.file}: cannot write: {exc.strerror or exc}") from None
        out.result({"file": args.file}, lambda v: f"exported to {v['file']}")
        return EXIT_OK
    if args.file == "-":
        src = out.stdin.read()
    else:
        try:
            src = Path(args.file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"{args.file}: cannot read: {getattr(exc, 'strerror', exc)}") from None
    try:
        doc = json.loads(src)
    except ValueError as exc:
        raise UsageError(f"{args.file}: not JSON ({exc})") from None
    r = c.call("map.import", {"document": doc, "force": args.force})
    out.result(r, lambda v: f"imported; saved to {v.get('saved')}")
    return EXIT_OK


def main(
    argv: Sequence[str] | None = None,
    out: TextIO | None = None,
    err: TextIO | None = None,
    stdin: TextIO | None = None,
) -> int:
    out = out or sys.stdout
    err = err or sys.stderr
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    if args.command is None:
        parser.print_help(out)
        return EXIT_USAGE
    what = args.command + (f" {args.action}" if getattr(args, "action", None) else "")
    try:
        return run_command(args, Output(args.json, out, err, stdin or sys.stdin))
    except Interrupted as exc:
        return exc.code
    except UsageError as exc:
        err.write(f"aicctl: {what}: {one_prefix(str(exc))}\n")
        return EXIT_USAGE
    except NoAnswer as exc:
        waited = args.command in MOTIONS or what in ("map train", "map reset")
        hint = " (a motion may go on; aicctl stop stops it)" if waited else ""
        err.write(f"aicctl: {what}: {one_prefix(str(exc))}{hint}\n")
        return EXIT_USAGE
    except ConnectionFailed as exc:
        err.write(f"aicctl: {what}: {one_prefix(str(exc))}\n")
        return EXIT_USAGE
    except RemoteError as exc:
        err.write(f"aicctl: {one_prefix(exc.message)}\n")
        return EXIT_USAGE if -32700 <= exc.code <= -32600 else EXIT_NOT_MET
    except KeyboardInterrupt:
        err.write(f"aicctl: {what}: interrupted\n")
        return EXIT_INTERRUPTED
