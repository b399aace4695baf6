"""``aicd``: the daemon and its standalone tools. Subcommands live in ``aicd.cli.cmd_*``.

Each command module provides ``add_arguments(parser)`` and ``run(args) -> int``; it is
imported only when it runs (``safe-stop`` must start fast and depend on little).
"""

from __future__ import annotations

from collections.abc import Sequence

from aicd.cli.lazy import dispatch

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("cmd_run", "run the daemon in the foreground (what systemd starts)"),
    "check": ("cmd_check", "validate a config file without starting anything (like nginx -t)"),
    "demo": ("cmd_demo", "a simulated AIC move from a cold start, in virtual time"),
    "safe-stop": ("cmd_safe_stop", "zero the actuator now, even with the daemon dead"),
    "probe": ("cmd_probe", "check the configured hardware and print what was found"),
    "drivers": ("cmd_drivers", "list the registered drivers"),
    "laws": ("cmd_laws", "list the registered control laws, their params and origin"),
    "web": ("cmd_web", "the live view in the browser (a client of the daemon's socket)"),
}


def main(argv: Sequence[str] | None = None) -> int:
    return dispatch(
        "aicd",
        "Adaptive Impulse Control daemon for fine positioning.",
        "aicd.cli",
        SUBCOMMANDS,
        argv,
    )


if __name__ == "__main__":
    raise SystemExit(main())
