"""``aicd web [--socket PATH] [--listen HOST:PORT] [--token-file PATH] [--allow-remote]``:
the live view in the browser, a process of its own (a client of the daemon's socket).

Read-only unless ``--token-file`` is given (see aicd.web.access). Listens on
127.0.0.1:8080 by default; an address beyond loopback needs ``--allow-remote`` and is
logged as a warning. Runs until SIGTERM/SIGINT (exit 0); bad options exit 2; a port that
cannot be bound exits 1. The daemon need not be up: the view says so and reconnects.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from typing import TYPE_CHECKING

from aicd.client import DEFAULT_SOCKET

if TYPE_CHECKING:
    from aicd.web.access import Access


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--socket", default=DEFAULT_SOCKET, help="the daemon's socket")
    parser.add_argument(
        "--listen", default="127.0.0.1:8080", help="HOST:PORT to serve on (default loopback)"
    )
    parser.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a --listen address other machines can reach (logged as a warning)",
    )
    parser.add_argument(
        "--token-file",
        default=None,
        help="enable control: a file holding the token the page must present "
        "(readable by the socket's group only)",
    )
    parser.add_argument(
        "--samples-hz",
        type=float,
        default=1000.0,
        help="scope bins per second asked of the daemon (min/max per bin)",
    )
    parser.add_argument(
        "--log-format", choices=("auto", "json", "console"), default="auto", help="log format"
    )


def run(args: argparse.Namespace) -> int:
    from aicd.daemon.logsetup import configure_logging
    from aicd.web.access import AccessError, is_loopback, load_access, parse_listen

    configure_logging(args.log_format, "info")
    import structlog

    log = structlog.get_logger("aicd.web")
    try:
        host, port = parse_listen(args.listen, args.allow_remote)
        access = load_access(args.token_file, args.socket)
    except AccessError as exc:
        print(f"aicd web: {exc}", file=sys.stderr)
        return 2
    if not 1.0 <= args.samples_hz <= 100_000:
        print(f"aicd web: --samples-hz {args.samples_hz}: expected 1..100000", file=sys.stderr)
        return 2
    if not is_loopback(host):
        log.warning(
            "listening beyond loopback: anyone who can reach this address sees the axis",
            listen=f"{host}:{port}",
            mode=access.mode,
        )
    if access.group_warning:
        log.warning(access.group_warning)
    try:
        return asyncio.run(_serve(args, host, port, access))
    except OSError as exc:
        print(f"aicd web: cannot listen on {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return 1


async def _serve(args: argparse.Namespace, host: str, port: int, access: Access) -> int:
    import structlog
    from aiohttp import web

    from aicd.web.access import is_loopback
    from aicd.web.app import make_app
    from aicd.web.daemonlink import DaemonLink
    from aicd.web.hub import Hub

    log = structlog.get_logger("aicd.web")
    hub = Hub()
    link = DaemonLink(args.socket, hub.publish, samples_hz=args.samples_hz)
    app = make_app(link, hub, access, loopback_only=is_loopback(host))
    runner = web.AppRunner(app, handle_signals=False, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    try:
        await site.start()
    except OSError:
        await runner.cleanup()
        raise
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    bound = runner.addresses[0][1] if runner.addresses else port  # --listen HOST:0
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    url = f"http://{'[' + shown + ']' if ':' in shown else shown}:{bound}/"
    log.info("serving", url=url, mode=access.mode, socket=args.socket)
    print(f"aicd web: {url} ({access.mode})", flush=True)
    await stop.wait()
    log.info("stopping")
    await runner.cleanup()
    return 0
