"""``aicctl``: the command client for a running aicd (Unix socket, JSON-RPC 2.0)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="aicctl", description="Command client for aicd.")
    parser.add_argument("--socket", default="/run/aicd/aicd.sock", help="daemon socket path")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in {
        "status": "show the daemon's status",
        "move": "move to a reference with a tolerance",
        "run": "run a trajectory file (one reference per line) or stdin",
        "map": "show, reset, train, export or import the learned map",
        "method": "show or switch the control method",
        "record": "start or stop recording",
        "watch": "print live events",
        "stop": "emergency stop: zero output, abort the queue",
    }.items():
        sub.add_parser(name, help=help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    print(f"aicctl {args.command}: not implemented yet", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
