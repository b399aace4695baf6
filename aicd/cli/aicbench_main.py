"""``aicbench``: offline studies and benchmarks. Each subcommand lives in ``aicd.bench``.

A bench module provides ``add_arguments(parser)`` and ``run(args) -> int``; it is
imported only when its subcommand runs, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: subcommand -> (module in aicd.bench, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "calibrate": ("calibrate", "measure the plant's calibration fingerprints against the source"),
    "fit": ("fit", "fit the plant parameters to the fingerprints (writes a preset)"),
    "tune-yt": ("tune_yt", "choose the Yang & Tomizuka laws' free parameters on the model"),
    "sim-speed": ("sim_speed", "simulated plant speed against scipy solve_ivp"),
    "lugre": ("lugre", "the LuGre element on the classic Canudas de Wit experiments"),
    "loop": ("loop", "real-time sampling loop latency against cyclictest"),
    "study": ("study", "the settling-time study of chapter 5"),
    "evolution": ("evolution", "the repetitive-trajectory parameter evolution experiment"),
    "response": ("response", "one step response, plotted like figures 28-37"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aicbench", description="aicd offline studies and benchmarks (virtual time)."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in SUBCOMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args or args[0] in ("-h", "--help") or args[0] not in SUBCOMMANDS:
        if args and args[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"aicbench: unknown command {args[0]!r}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    name = args[0]
    module_name, help_text = SUBCOMMANDS[name]
    try:
        module = importlib.import_module(f"aicd.bench.{module_name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"aicd.bench.{module_name}":
            print(f"aicbench {name}: not implemented yet", file=sys.stderr)
            return 2
        raise
    sub = argparse.ArgumentParser(prog=f"aicbench {name}", description=help_text)
    module.add_arguments(sub)
    return int(module.run(sub.parse_args(args[1:])))


if __name__ == "__main__":
    raise SystemExit(main())
