"""The engine's two clocks. Both are :class:`drivers.base.TimeSource` implementations.

``MonotonicClock`` (real time): ``now_ns`` is ``CLOCK_MONOTONIC`` in ns. ``wait_until(t)``
is the hybrid wait measured on this VM to give p50 ≈ 0 µs: sleep (``clock_nanosleep``
through ``time.sleep``) until ``spin_ns`` before ``t``, then spin on the clock until
``t``. A pure sleep wakes ≈ 19 µs late (timer slack and wake-up); a pure spin at
SCHED_FIFO is throttled by the kernel's RT bandwidth limit (950 ms per 1 s).
``spin_until(t)`` spins only: the engine uses it for a pulse end inside the current
period (at most 100 µs of spinning, only in periods where a pulse ends).

``VirtualClock`` (tests, the study): time only moves when the engine waits; ``wait_until(t)``
jumps to ``t`` at once (never backwards). A simulated plant that reads this clock advances
exactly to the times the engine reads and writes.
"""

from __future__ import annotations

import time


class MonotonicClock:
    virtual = False

    def __init__(self, spin_us: float = 60.0) -> None:
        if not spin_us >= 0:
            raise ValueError(f"spin_us must be >= 0, got {spin_us!r}")
        self.spin_ns = int(spin_us * 1000)

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def wait_until(self, t_ns: int) -> None:
        mono = time.monotonic_ns
        d = t_ns - mono() - self.spin_ns
        if d > 0:
            time.sleep(d * 1e-9)
        while mono() < t_ns:
            pass

    def spin_until(self, t_ns: int) -> None:
        """Spin (no sleep) until ``t_ns``: for pulse ends, at most one period away."""
        mono = time.monotonic_ns
        while mono() < t_ns:
            pass


class VirtualClock:
    virtual = True

    def __init__(self, start_ns: int = 0) -> None:
        if start_ns < 0:
            raise ValueError(f"start_ns must be >= 0, got {start_ns!r}")
        self._t = int(start_ns)

    def now_ns(self) -> int:
        return self._t

    def wait_until(self, t_ns: int) -> None:
        if t_ns > self._t:
            self._t = int(t_ns)

    def spin_until(self, t_ns: int) -> None:
        self.wait_until(t_ns)

    def set_ns(self, t_ns: int) -> None:
        """Move the clock forward to ``t_ns`` (a compiled loop ran the time elsewhere)."""
        if t_ns < self._t:
            raise ValueError(f"virtual clock cannot go back from {self._t} to {t_ns} ns")
        self._t = int(t_ns)
