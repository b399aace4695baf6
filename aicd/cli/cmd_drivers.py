"""``aicd drivers``: list the drivers registered in the entry-point group ``aicd.drivers``."""

from __future__ import annotations

import argparse

from drivers.registry import DriverLoadError, available, load


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--load", action="store_true", help="also import each one")


def run(args: argparse.Namespace) -> int:
    status = 0
    for name in available():
        if not args.load:
            print(name)
            continue
        try:
            cls = load(name)
            print(f"{name}: {cls.__module__}.{cls.__qualname__}")
        except DriverLoadError as exc:
            print(f"{name}: FAILED: {exc}")
            status = 1
    return status
