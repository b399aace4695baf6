"""``aicd run --config PATH [--socket PATH] [--state-dir PATH]``: the daemon in the
foreground (what systemd starts: ``Type=notify``; logs go to stdout as JSON lines when
stdout is not a terminal, which is how the journal receives them).

Exit codes: 0 clean shutdown (SIGTERM/SIGINT), 1 start-up failure or a fatal engine
failure (systemd's ``Restart=on-failure`` then restarts it), 2 invalid config.
"""

from __future__ import annotations

import argparse
import asyncio
import sys

from aicd.config import DEFAULT_CONFIG, LoadedConfig, load_config
from aicd.configfile import ConfigError
from aicd.daemon.config import DaemonConfig
from aicd.engine.api import EngineLink


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="YAML config file")
    parser.add_argument("--socket", default=None, help="override daemon.socket_path")
    parser.add_argument("--state-dir", default=None, help="override daemon.state_dir")


def make_engine_link(loaded: LoadedConfig) -> EngineLink:
    """The real-time engine in its own process (``aicd.engine.link.ProcessEngineLink``)."""
    from aicd.engine.link import ProcessEngineLink

    return ProcessEngineLink(loaded, realtime=True)


def run(args: argparse.Namespace) -> int:
    from aicd.daemon.logsetup import configure_logging
    from aicd.daemon.supervisor import Supervisor

    try:
        loaded = load_config(args.config)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        print(f"aicd run: {args.config}: invalid config", file=sys.stderr)
        return 2
    from aicd.cli.preflight import preflight, print_findings

    findings = preflight(loaded)  # the checks of `aicd check`: what it passes, run starts
    print_findings("aicd run", findings)
    if findings.errors:
        print(f"aicd run: {args.config}: refused by the start-up checks", file=sys.stderr)
        return 2
    dcfg = loaded.config.daemon
    configure_logging(dcfg.log_format, dcfg.log_level)

    def relog(d: DaemonConfig) -> None:
        configure_logging(d.log_format, d.log_level)

    sup = Supervisor(
        loaded,
        make_engine_link,
        config_path=args.config,
        socket_path=args.socket,
        state_dir=args.state_dir,
        on_log_config=relog,
    )
    try:
        return asyncio.run(sup.run())
    except KeyboardInterrupt:  # a second Ctrl-C during shutdown
        return 1
