"""``aicd check --config PATH [--unit PATH]``: validate a config file and check it
against this host and the systemd unit (:mod:`aicd.cli.preflight`: sim presets, the
engine's CPU, priorities vs ``LimitRTPRIO``, disabled trips), then exit: 0 valid
(warnings are printed), 1 invalid. ``aicd run`` makes the same checks at start-up."""

from __future__ import annotations

import argparse
import sys

from aicd.cli.preflight import UNIT_SEARCH, preflight, print_findings
from aicd.config import DEFAULT_CONFIG, load_config
from aicd.configfile import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config file")
    parser.add_argument(
        "--unit",
        default=None,
        help="systemd unit whose LimitRTPRIO bounds the priorities (default: the first of "
        + ", ".join(str(p) for p in UNIT_SEARCH)
        + ")",
    )


def run(args: argparse.Namespace) -> int:
    try:
        loaded = load_config(args.config)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        print(f"aicd check: {args.config}: invalid", file=sys.stderr)
        return 1
    findings = preflight(loaded, args.unit)
    print_findings("aicd check", findings)
    if findings.errors:
        print(f"aicd check: {loaded.source}: invalid", file=sys.stderr)
        return 1
    cfg = loaded.config
    warned = f", {len(findings.warnings)} warning(s)" if findings.warnings else ""
    print(
        f"aicd check: {loaded.source}: ok (driver {cfg.driver.name}, "
        f"method {cfg.controller.method}, {cfg.engine.sample_rate_hz} Hz{warned})"
    )
    return 0
