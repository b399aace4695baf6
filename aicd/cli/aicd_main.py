"""``aicd``: the daemon and its standalone tools. Subcommands live in ``aicd.cli.cmd_*``.

Each command module provides ``add_arguments(parser)`` and ``run(args) -> int``; it is
imported only when it runs (``safe-stop`` must start fast and depend on little).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("cmd_run", "run the daemon in the foreground (what systemd starts)"),
    "check": ("cmd_check", "validate a config file without starting anything (like nginx -t)"),
    "demo": ("cmd_demo", "a simulated AIC move from a cold start, in virtual time"),
    "safe-stop": ("cmd_safe_stop", "zero the actuator now, even with the daemon dead"),
    "probe": ("cmd_probe", "check the configured hardware and print what was found"),
    "drivers": ("cmd_drivers", "list the registered drivers"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aicd", description="Adaptive Impulse Control daemon for fine positioning."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in SUBCOMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args or args[0] in ("-h", "--help"):
        parser.print_help()
        return 0
    if args[0] not in SUBCOMMANDS:
        parser.print_usage(sys.stderr)
        print(f"aicd: unknown command {args[0]!r}", file=sys.stderr)
        return 2
    name = args[0]
    module_name, help_text = SUBCOMMANDS[name]
    try:
        module = importlib.import_module(f"aicd.cli.{module_name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"aicd.cli.{module_name}":
            print(f"aicd {name}: not implemented yet", file=sys.stderr)
            return 2
        raise
    sub = argparse.ArgumentParser(prog=f"aicd {name}", description=help_text)
    module.add_arguments(sub)
    return int(module.run(sub.parse_args(args[1:])))


if __name__ == "__main__":
    raise SystemExit(main())
