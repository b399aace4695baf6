"""aicctl's command line. ``--socket``, ``--json`` and ``--timeout`` work before or after
the subcommand: every subparser carries them with suppressed defaults, so a value given
after the subcommand overrides the top-level one and an absent one leaves it alone."""

from __future__ import annotations

import argparse
import math
import os
from typing import Any

from aicd.client import DEFAULT_SOCKET
from aicd.control.registry import law_names

#: the installed laws (the registry's entry points; nothing is imported)
METHODS: tuple[str, ...] = law_names()
DEFAULT_TIMEOUT_S = 10.0
#: a motion asked for right after ``aicd run`` waits this long for the daemon to come up
DEFAULT_WAIT_DAEMON_S = 60.0


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected seconds (a number >= 0), got {text!r}"
        ) from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected seconds (a number >= 0), got {text!r}")
    return value


def _nonzero_int(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a nonzero integer (counts), got {text!r}"
        ) from None
    if value == 0:
        raise argparse.ArgumentTypeError("expected a nonzero integer (counts), got 0")
    return value


def _common(top: bool) -> argparse.ArgumentParser:
    """The options every (sub)command takes; only the top level holds the defaults."""

    def default(value: Any) -> Any:
        return value if top else argparse.SUPPRESS

    p = argparse.ArgumentParser(add_help=False)
    p.add_argument(
        "--socket",
        default=default(os.environ.get("AICD_SOCKET") or DEFAULT_SOCKET),
        help=f"daemon socket path (default: $AICD_SOCKET or {DEFAULT_SOCKET})",
    )
    p.add_argument(
        "--json", action="store_true", default=default(False), help="machine-readable output"
    )
    p.add_argument(
        "--timeout",
        type=_timeout,
        default=default(DEFAULT_TIMEOUT_S),
        metavar="S",
        help=(
            f"seconds to wait for an answer (default {DEFAULT_TIMEOUT_S:g}; 0 = forever); "
            "a waiting motion waits as long as the daemon answers a probe after S s of silence"
        ),
    )
    p.add_argument(
        "--wait-daemon",
        type=_timeout,
        default=default(None),
        metavar="S",
        help=(
            "wait up to S s for a daemon still coming up (no socket yet, or starting); "
            f"default {DEFAULT_WAIT_DAEMON_S:g} s for a motion (move, run, jog, map train), "
            "0 otherwise"
        ),
    )
    return p


def _motion_options(p: argparse.ArgumentParser, tol_default: int | None = 0) -> None:
    p.add_argument(
        "--tol",
        type=int,
        default=tol_default,
        help="tolerance, counts (default "
        + ("the daemon's" if tol_default is None else str(tol_default))
        + ")",
    )
    _queue_options(p)


def _queue_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-wait", action="store_true", help="refuse (busy) instead of queueing behind a motion"
    )
    p.add_argument("--detach", action="store_true", help="return once accepted; the motion runs on")
    p.add_argument("--no-progress", action="store_true", help="no progress line on a terminal")


def build_parser() -> argparse.ArgumentParser:
    common = _common(top=False)
    parser = argparse.ArgumentParser(
        prog="aicctl",
        description="Command client for aicd.",
        epilog=(
            "exit codes: 0 met/done, 1 not met/fault/refused, 2 usage or connection error, "
            "130 interrupted (Ctrl-C stops a waiting motion)"
        ),
        parents=[_common(top=True)],
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    methods = law_names()  # now, not at import: a law installed since is a choice

    def add(container: Any, name: str, help_text: str) -> argparse.ArgumentParser:
        p: argparse.ArgumentParser = container.add_parser(name, help=help_text, parents=[common])
        return p

    add(sub, "status", "show the daemon's status")
    p = add(sub, "move", "move to a reference with a tolerance (waits its turn)")
    p.add_argument("reference", type=int, help="reference, load encoder counts")
    p.add_argument("--method", choices=methods, default=None, help="method for this move")
    _motion_options(p)
    p = add(sub, "run", "run a trajectory file (one reference per line) or stdin")
    p.add_argument("file", help="trajectory file, or - for stdin")
    p.add_argument("--method", choices=methods, default=None)
    _motion_options(p)
    p = add(sub, "jog", "move by N counts (small pulses or PID at reduced effort)")
    p.add_argument("counts", type=_nonzero_int, metavar="N", help="signed counts to move by")
    _motion_options(p, tol_default=None)
    p = add(sub, "position", "show, set or zero the position")
    psub = p.add_subparsers(dest="action", metavar="ACTION")
    q = add(psub, "set", "declare the current position to be N counts (an offset)")
    q.add_argument("position", type=int, metavar="N", help="counts")
    add(psub, "zero", "declare the current position to be 0")
    add(sub, "enable", "activate the driver (motion allowed again)")
    add(sub, "disable", "driver inactive, output zero, motion refused")
    p = add(sub, "map", "show, reset, train, export or import the learned map")
    msub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    add(msub, "show", "print the map")
    q = add(msub, "reset", "forget the learned map and retrain from cold (when idle)")
    q.add_argument("--yes", action="store_true", help="no confirmation prompt on a terminal")
    q.add_argument("--no-progress", action="store_true", help="no progress line on a terminal")
    q = add(msub, "train", "run the training pulses (waits its turn)")
    q.add_argument("--yes", action="store_true", help="no confirmation prompt on a terminal")
    q.add_argument(
        "--method", default=None, choices=methods, metavar="LAW",
        help="train this law's cold start instead of AIC's map (a trainable or hybrid law)",
    )  # fmt: skip
    _queue_options(q)
    q = add(msub, "export", "write the map document to FILE (- = stdout)")
    q.add_argument("file")
    q = add(msub, "import", "load a map document from FILE (- = stdin)")
    q.add_argument("file")
    q.add_argument("--force", action="store_true", help="accept a map of another config")
    p = add(sub, "method", "show or switch the control method")
    p.add_argument("name", nargs="?", choices=methods)
    p = add(sub, "law", "show a law's learned state (default: the current method's)")
    p.add_argument("name", nargs="?", choices=methods)
    p = add(sub, "record", "start or stop recording")
    rsub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    q = add(rsub, "start", "start a recording")
    q.add_argument("--name", default=None, help="recording name (default: rec-<UTC time>)")
    q.add_argument("--no-samples", action="store_true", help="no 10 kS/s HDF5 stream")
    q.add_argument("--no-events", action="store_true", help="no JSONL event records")
    add(rsub, "stop", "stop the recording")
    p = add(sub, "watch", "print live events until interrupted")
    p.add_argument("--events", default=None, help="comma-separated kinds (default all)")
    add(sub, "stop", "emergency stop: zero output, abort the queue")
    add(sub, "reset", "leave an engine fault (after fixing its cause)")
    return parser
