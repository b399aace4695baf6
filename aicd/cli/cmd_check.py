"""``aicd check --config PATH``: validate a config file and exit (0 valid, 1 invalid)."""

from __future__ import annotations

import argparse
import sys

from aicd.config import DEFAULT_CONFIG, load_config
from aicd.configfile import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config file")


def run(args: argparse.Namespace) -> int:
    try:
        loaded = load_config(args.config)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        print(f"aicd check: {args.config}: invalid", file=sys.stderr)
        return 1
    cfg = loaded.config
    print(
        f"aicd check: {loaded.source}: ok (driver {cfg.driver.name}, "
        f"method {cfg.controller.method}, {cfg.engine.sample_rate_hz} Hz)"
    )
    return 0
