"""``aicctl``: the command client for a running aicd (Unix socket, JSON-RPC 2.0).

The implementation is :mod:`aicd.client.cli`; this entry point stays thin.
"""

from __future__ import annotations

from aicd.client.cli import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
