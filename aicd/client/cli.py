"""``aicctl``: the command client for a running aicd (Unix socket, JSON-RPC 2.0).

Exit codes scripts can rely on: 0 done / reference met; 1 not met, engine fault, or the
daemon refused the request (busy, no map, ...); 2 usage error (bad arguments, bad
trajectory file, a request the daemon calls invalid) or no connection. Every failure
prints one line ``aicctl: <command>: <reason>`` on stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from aicd.client import DEFAULT_SOCKET, AicdClient, ConnectionFailed, RemoteError

EXIT_OK, EXIT_NOT_MET, EXIT_USAGE = 0, 1, 2
METHODS = ("aic", "yt-output", "yt-input", "yt-mrac", "fixed", "pid")


class UsageError(Exception):
    pass


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aicctl",
        description="Command client for aicd.",
        epilog="exit codes: 0 met/done, 1 not met/fault/refused, 2 usage or connection error",
    )
    parser.add_argument(
        "--socket",
        default=os.environ.get("AICD_SOCKET") or DEFAULT_SOCKET,
        help=f"daemon socket path (default: $AICD_SOCKET or {DEFAULT_SOCKET})",
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("status", help="show the daemon's status")
    p = sub.add_parser("move", help="move to a reference with a tolerance")
    p.add_argument("reference", type=int, help="reference, load encoder counts")
    p.add_argument("--tol", type=int, default=0, help="tolerance, counts (default 0)")
    p.add_argument("--method", choices=METHODS, default=None, help="method for this move")
    p.add_argument("--no-wait", action="store_true", help="return once accepted")
    p = sub.add_parser("run", help="run a trajectory file (one reference per line) or stdin")
    p.add_argument("file", help="trajectory file, or - for stdin")
    p.add_argument("--tol", type=int, default=0, help="tolerance, counts (default 0)")
    p.add_argument("--method", choices=METHODS, default=None)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p = sub.add_parser("map", help="show, reset, train, export or import the learned map")
    msub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    msub.add_parser("show", help="print the map")
    msub.add_parser("reset", help="forget the learned map and retrain from cold")
    msub.add_parser("train", help="run the training pulses now")
    q = msub.add_parser("export", help="write the map document to FILE (- = stdout)")
    q.add_argument("file")
    q = msub.add_parser("import", help="load a map document from FILE (- = stdin)")
    q.add_argument("file")
    q.add_argument("--force", action="store_true", help="accept a map of another config")
    p = sub.add_parser("method", help="show or switch the control method")
    p.add_argument("name", nargs="?", choices=METHODS)
    p = sub.add_parser("record", help="start or stop recording")
    rsub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    q = rsub.add_parser("start")
    q.add_argument("--name", default=None, help="recording name (default: rec-<UTC time>)")
    q.add_argument("--no-samples", action="store_true", help="no 10 kS/s HDF5 stream")
    q.add_argument("--no-events", action="store_true", help="no JSONL event records")
    rsub.add_parser("stop")
    p = sub.add_parser("watch", help="print live events until interrupted")
    p.add_argument("--events", default=None, help="comma-separated kinds (default all)")
    sub.add_parser("stop", help="emergency stop: zero output, abort the queue")
    sub.add_parser("reset", help="leave an engine fault (after fixing its cause)")
    return parser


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


class Output:
    def __init__(self, as_json: bool, out: TextIO, err: TextIO) -> None:
        self.as_json = as_json
        self.out = out
        self.err = err

    def result(self, value: Any, human: Callable[[Any], str]) -> None:
        if self.as_json:
            self.out.write(json.dumps(value) + "\n")
        else:
            self.out.write(human(value) + "\n")
        self.out.flush()


def _fmt_done(r: dict[str, Any]) -> str:
    met = "met" if r.get("met") else f"NOT met ({r.get('reason')})"
    settle = r.get("settling_s")
    settle_txt = f", {settle:.3f} s" if isinstance(settle, int | float) else ""
    return f"{met}: y={r.get('y')} r={r.get('reference')} in {r.get('pulses')} pulses{settle_txt}"


def _fmt_status(s: dict[str, Any]) -> str:
    eng = s.get("engine") or {}
    mp = s.get("map") or {}
    rec = s.get("recording") or {}
    lines = [
        f"state      {s.get('state')} (engine {s.get('engine_state')})",
        f"method     {s.get('method')}",
        f"position   {s.get('position_counts')} counts",
    ]
    if s.get("fault"):
        f = s["fault"]
        lines.append(f"FAULT      {f.get('reason')}: {f.get('detail', '')}")
    m = s.get("motion")
    lines.append(
        "motion     "
        + ("idle" if not m else f"{m['kind']} #{m['cmd_id']} {m['done']}/{m['count']}")
    )
    age = mp.get("last_save_age_s")
    age_txt = f", saved {age:.1f} s ago" if isinstance(age, int | float) else ""
    lines.append(
        f"map        {mp.get('source')}{age_txt}"
        + (f", REFUSED: {mp['refused']}" if mp.get("refused") else "")
    )
    for problem in mp.get("problems") or []:
        lines.append(f"  problem  {problem}")
    lines.append(
        "recording  "
        + (
            f"{rec.get('name')} ({rec.get('samples_written')} samples, "
            f"{rec.get('samples_dropped')} dropped)"
            if rec.get("active")
            else "off"
        )
    )
    for key in ("late_fraction", "overruns", "sched", "drops"):
        if key in eng:
            lines.append(f"{key:<10} {eng[key]}")
    srv = s.get("server") or {}
    lines.append(f"clients    {srv.get('clients')}")
    reload = (s.get("config") or {}).get("reload") or {}
    if reload.get("ok") is False:
        lines.append(f"reload     FAILED: {str(reload.get('message')).splitlines()[0]}")
    return "\n".join(lines)


def _fmt_map(r: dict[str, Any]) -> str:
    m = r.get("map")
    if not m:
        return f"no map (source {r.get('source')})"
    rows = [f"map ({r.get('source')}, interp {m.get('interp')}, A={m.get('a'):.4g})"]
    rows.append(f"{'d [counts]':>14} {'p [us]':>14} {'d/p^2':>12}")
    for d, p in zip(m.get("d_counts", []), m.get("p_us", []), strict=False):
        ratio = d / (p * p) if p else 0.0
        rows.append(f"{d:>14.6g} {p:>14.6g} {ratio:>12.4g}")
    return "\n".join(rows)


def _fmt_event(ev: dict[str, Any]) -> str:
    kind = ev.get("kind")
    if kind == "pulse":
        late = " LATE" if ev.get("late") else ""
        return (
            f"pulse  r={ev.get('r')} y_i={ev.get('y_i')} e_i={ev.get('e_i')} "
            f"p={ev.get('p_us')}us e_f={ev.get('e_f')} t_f={ev.get('t_f_s')}s{late}"
        )
    if kind == "done":
        return "done   " + _fmt_done(ev)
    if kind == "fault":
        return f"FAULT  {ev.get('reason')}: {ev.get('detail')}"
    if kind == "status":
        return (
            f"status {ev.get('state')} engine={ev.get('engine_state')} "
            f"y={ev.get('position_counts')}"
        )
    rest = {k: v for k, v in ev.items() if k != "kind"}
    return f"{kind:<6} {json.dumps(rest)[:200]}"


class Progress:
    """A plain-text progress bar on a terminal (nothing when not a terminal)."""

    def __init__(self, total: int, stream: TextIO, enabled: bool) -> None:
        self.total = total
        self.stream = stream
        self.enabled = enabled and stream.isatty()
        self.done = 0
        self.met = 0

    def update(self, ev: dict[str, Any]) -> None:
        if ev.get("kind") != "done":
            return
        self.done += 1
        self.met += bool(ev.get("met"))
        if self.enabled:
            width = 30
            filled = width * self.done // max(self.total, 1)
            bar = "#" * filled + "-" * (width - filled)
            self.stream.write(
                f"\r[{bar}] {self.done}/{self.total} met {self.met} (y={ev.get('y')})"
            )
            self.stream.flush()

    def finish(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def run_command(args: argparse.Namespace, out: Output) -> int:
    cmd = args.command
    long = cmd in ("move", "run", "map", "watch")
    with AicdClient(args.socket, timeout_s=None if long else 30.0) as c:
        if cmd == "status":
            out.result(c.call("status"), _fmt_status)
            return EXIT_OK
        if cmd == "move":
            params: dict[str, Any] = {
                "reference": args.reference,
                "tolerance": args.tol,
                "wait": not args.no_wait,
            }
            if args.method:
                params["method"] = args.method
            r = c.call("move", params)
            if args.no_wait:
                out.result(r, lambda v: f"accepted: move #{v['cmd_id']}")
                return EXIT_OK
            out.result(r, _fmt_done)
            return EXIT_OK if r.get("met") else EXIT_NOT_MET
        if cmd == "run":
            refs = read_trajectory(args.file)
            c.call("subscribe", {"events": ["done", "fault"], "status_interval_s": 0})
            bar = Progress(len(refs), out.err, not args.no_progress and not out.as_json)
            params = {"references": refs, "tolerance": args.tol}
            if args.method:
                params["method"] = args.method
            try:
                r = c.call("run", params, on_event=bar.update)
            finally:
                bar.finish()
            out.result(
                r,
                lambda v: (
                    f"{v['met_count']}/{v['count']} met"
                    + (
                        ""
                        if v.get("met")
                        else f" (not all met{', ' + v['reason'] if v.get('reason') else ''})"
                    )
                ),
            )
            return EXIT_OK if r.get("met") else EXIT_NOT_MET
        if cmd == "map":
            return _map_command(c, args, out)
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
        if cmd == "record":
            if args.action == "start":
                r = c.call(
                    "record.start",
                    {
                        "name": args.name,
                        "samples": not args.no_samples,
                        "events": not args.no_events,
                    },
                )
                out.result(
                    r,
                    lambda v: (
                        f"recording {v['name']}: {v['samples_file'] or ''} "
                        f"{v['events_file'] or ''}".rstrip()
                    ),
                )
                return EXIT_OK
            r = c.call("record.stop")
            out.result(
                r,
                lambda v: (
                    f"stopped {v['name']}: {v['samples_written']} samples "
                    f"({v['samples_dropped']} dropped), {v['events_written']} events"
                ),
            )
            return EXIT_OK if not r.get("error") else EXIT_NOT_MET
        if cmd == "watch":
            params = {}
            if args.events:
                params["events"] = [e.strip() for e in args.events.split(",") if e.strip()]
            c.call("subscribe", params)
            try:
                for ev in c.events():
                    out.result(ev, _fmt_event)
            except KeyboardInterrupt:
                return EXIT_OK
            return EXIT_OK
        if cmd == "stop":
            r = c.call("stop")
            out.result(r, lambda v: "stopped (output zero, queue aborted)")
            return EXIT_OK
        if cmd == "reset":
            r = c.call("reset")
            out.result(
                r, lambda v: "fault cleared" if v.get("confirmed") else "reset not confirmed"
            )
            return EXIT_OK if r.get("confirmed") else EXIT_NOT_MET
    raise UsageError(f"unknown command {cmd!r}")


def _map_command(c: AicdClient, args: argparse.Namespace, out: Output) -> int:
    if args.action == "show":
        out.result(c.call("map.get"), _fmt_map)
        return EXIT_OK
    if args.action in ("reset", "train"):
        r = c.call(f"map.{args.action}")
        out.result(r, lambda v: f"map {args.action}: done (#{v.get('cmd_id')})")
        return EXIT_OK
    if args.action == "export":
        doc = c.call("map.export")
        text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
        if args.file == "-":
            out.out.write(text)
        else:
            try:
                Path(args.file).write_text(text, encoding="utf-8")
            except OSError as exc:
                raise UsageError(f"{args.file}: cannot write: {exc.strerror or exc}") from None
            if not out.as_json:
                out.out.write(f"exported to {args.file}\n")
            else:
                out.out.write(json.dumps({"file": args.file}) + "\n")
        return EXIT_OK
    src = sys.stdin.read() if args.file == "-" else None
    if src is None:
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
    argv: Sequence[str] | None = None, out: TextIO | None = None, err: TextIO | None = None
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
        return run_command(args, Output(args.json, out, err))
    except UsageError as exc:
        err.write(f"aicctl: {what}: {exc}\n")
        return EXIT_USAGE
    except ConnectionFailed as exc:
        err.write(f"aicctl: {what}: {exc}\n")
        return EXIT_USAGE
    except RemoteError as exc:
        err.write(f"aicctl: {what}: {exc.message}\n")
        return EXIT_USAGE if -32700 <= exc.code <= -32600 else EXIT_NOT_MET
    except KeyboardInterrupt:
        err.write(f"aicctl: {what}: interrupted (a motion goes on; aicctl stop stops it)\n")
        return EXIT_NOT_MET
