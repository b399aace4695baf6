"""Shared fixtures of the hardware-driver tests: a virtual clock and emulated ISA rigs."""

from __future__ import annotations

import pytest


class VClock:
    """Virtual time: only ``advance`` moves it."""

    def __init__(self, t_ns: int = 0) -> None:
        self.t_ns = t_ns

    def now_ns(self) -> int:
        return self.t_ns

    def advance_us(self, us: float) -> None:
        self.t_ns += round(us * 1000)


@pytest.fixture
def vclock() -> VClock:
    return VClock(1_000_000)
