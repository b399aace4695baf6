"""Subcommand dispatch that imports a subcommand's module only when it runs.

A command module provides ``add_arguments(parser)`` and ``run(args) -> int``. Keeping the
import lazy keeps ``--help`` fast and lets ``aicd safe-stop`` start with little loaded.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Mapping, Sequence


def dispatch(
    prog: str,
    description: str,
    package: str,
    subcommands: Mapping[str, tuple[str, str]],
    argv: Sequence[str] | None,
) -> int:
    """Run ``argv[0]`` (a key of ``subcommands``: name -> (module, help)) from ``package``."""
    args = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in subcommands.items():
        sub.add_parser(name, help=help_text, add_help=False)
    if not args or args[0] in ("-h", "--help"):
        parser.print_help()
        return 0
    if args[0] not in subcommands:
        parser.print_usage(sys.stderr)
        print(f"{prog}: unknown command {args[0]!r}", file=sys.stderr)
        return 2
    name = args[0]
    module_name, help_text = subcommands[name]
    try:
        module = importlib.import_module(f"{package}.{module_name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"{package}.{module_name}":
            print(f"{prog} {name}: not implemented yet", file=sys.stderr)
            return 2
        raise
    cmd = argparse.ArgumentParser(prog=f"{prog} {name}", description=help_text)
    module.add_arguments(cmd)
    return int(module.run(cmd.parse_args(args[1:])))
