"""Shared fixtures for the engine tests: configs, the toy plant, recording laws."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from enginekit import FixedLaw, make_config, toy_link

__all__ = ["FixedLaw", "make_config", "toy_link"]


@pytest.fixture(params=[True, False], ids=["compiled", "python"])
def fast(request: pytest.FixtureRequest) -> bool:
    return bool(request.param)
