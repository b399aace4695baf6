"""Argument types shared by the bench commands."""

from __future__ import annotations

import argparse

from drivers.sim.presets import load_preset


def preset_arg(name: str) -> str:
    """argparse ``type=`` for ``--preset``: a preset that loads, else a usage error (exit 2)."""
    try:
        load_preset(name)
    except (OSError, ValueError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return name
