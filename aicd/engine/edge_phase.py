"""Where on the clock a pulse end is safe: the host's interference is phase-locked.

Measured on this VM (``/tmp`` probe, 55 000 edges timed like the engine's pulse ends): the
chance that an edge is 5 µs or more late depends on where it falls modulo 4 ms of
``CLOCK_MONOTONIC``: ~8 % in the 200 µs after each multiple of 4 ms (the guest's 250 Hz
tick), 2-4 % in a few other windows, 0.1-0.2 % everywhere else; 1.1 % on average. A map
learned over 15 s predicted the next 15 s: choosing, among ten start samples 100 µs
apart, the one whose end falls where the map is lowest cut the expected share from ~1 %
to 0.02-0.1 %. A pulse may start a few samples later (it waits, output zero, in ARMED);
it may not end at a bad instant.

Algorithm (``T`` = ``period_ns``, ``B = T / bin_ns`` bins, ``L`` = ``late_ns``):

* calibration (:meth:`EdgePhaseMap.calibrate`): spin on the clock in windows placed like
  the engine's pulse ends (after a sleep and a sample's worth of spinning) for
  ``duration_ns``;
  wherever two consecutive readings ``x_i < x_j`` are more than ``L`` apart, an edge due
  at any ``t`` in ``[x_i, x_j - L)`` would have been at least ``L`` late: that interval's
  time is added to the bins its phases ``t mod T`` cover (``late_ns[b]``), and the whole
  spin to ``exposure_ns[b]`` the same way. Gaps longer than ``stall_ns`` (the host took
  the vCPU away: random in phase, measured) are counted as ``stalls``, not mapped.
  ``risk[b] = late_ns[b] / exposure_ns[b]`` is the probability that an edge in bin ``b``
  comes ``L`` or more late.
* online (:meth:`observe_edge`): after each real pulse end at nominal time ``t_e``:
  ``risk[b] += alpha * (late - risk[b])`` with ``late`` 1 or 0 (the host drifts); an
  end more than ``stall_ns`` late is a stall and not learned from.
* choice (:meth:`choose_delay`): for ``k = 0..K``, ``t_k = t_0 + k * step + p``; its cost
  is the largest ``risk`` of the bins within ``±guard_ns`` of ``t_k``; the smallest ``k``
  whose cost is within ``tie`` of the least cost wins (no delay when nothing is better).

All state is visible in :meth:`status`. Pure computation on a clock function: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

FArray = npt.NDArray[np.float64]


class EdgePhaseMap:
    """Risk of a late pulse end per phase bin of ``period_ns``; see the module header."""

    def __init__(
        self,
        period_ns: int,
        bin_ns: int,
        *,
        late_ns: int = 5_000,
        stall_ns: int = 200_000,
        guard_ns: int = 25_000,
        alpha: float = 0.05,
        tie: float = 0.002,
    ) -> None:
        if period_ns <= 0 or bin_ns <= 0 or period_ns % bin_ns:
            raise ValueError(
                f"edge phase map: period_ns {period_ns} must be a positive multiple of "
                f"bin_ns {bin_ns}"
            )
        if late_ns <= 0 or not 0 <= guard_ns <= bin_ns or not 0.0 < alpha <= 1.0 or tie < 0.0:
            raise ValueError(
                f"edge phase map: expected late_ns > 0, 0 <= guard_ns <= bin_ns, "
                f"0 < alpha <= 1, tie >= 0; got {late_ns}, {guard_ns}, {alpha}, {tie}"
            )
        self.period_ns = period_ns
        self.bin_ns = bin_ns
        self.nbins = period_ns // bin_ns
        self.late_ns = late_ns
        self.stall_ns = stall_ns
        self.guard_ns = guard_ns
        self.alpha = alpha
        self.tie = tie
        self.exposure_ns: FArray = np.zeros(self.nbins)
        self.late_time_ns: FArray = np.zeros(self.nbins)
        self.calibrated_ns = 0
        self.gaps = 0
        self.stalls = 0
        self.edges_observed = 0
        self.choices = 0
        self.delayed = 0
        self.delay_steps_total = 0
        self._edges = np.arange(self.nbins + 1, dtype=np.float64) * bin_ns
        # the map is a list: choose_delay and observe_edge run in the loop's spare time,
        # where list indexing is ~20x cheaper than numpy scalar access
        self._risk: list[float] = [0.0] * self.nbins

    # -- learning ----------------------------------------------------------------------
    def fold(self, start_ns: int, end_ns: int) -> FArray:
        """Time [ns] that ``[start_ns, end_ns)`` spends in each phase bin."""
        out = np.zeros(self.nbins)
        length = end_ns - start_ns
        if length <= 0:
            return out
        cycles, rest = divmod(length, self.period_ns)
        if cycles:
            out += cycles * self.bin_ns
        s = start_ns % self.period_ns
        for a, b in ((s, min(s + rest, self.period_ns)), (0, s + rest - self.period_ns)):
            if b > a:
                lo = np.maximum(self._edges[:-1], a)
                hi = np.minimum(self._edges[1:], b)
                out += np.clip(hi - lo, 0.0, None)
        return out

    def add_trace(self, start_ns: int, end_ns: int, gaps: list[tuple[int, int]]) -> None:
        """A spin from ``start_ns`` to ``end_ns`` whose clock readings jumped at ``gaps``
        (each ``(before, after)``, more than ``late_ns`` apart)."""
        self._fold_spin(start_ns, end_ns, gaps)
        self._refresh_risk()

    def _fold_spin(self, start_ns: int, end_ns: int, gaps: list[tuple[int, int]]) -> None:
        self.exposure_ns += self.fold(start_ns, end_ns)
        for before, after in gaps:
            if after - before > self.stall_ns:
                self.stalls += 1  # the host took the vCPU: at a random phase, no pattern
                continue
            self.late_time_ns += self.fold(before, after - self.late_ns)
            self.gaps += 1
        self.calibrated_ns += max(0, end_ns - start_ns)

    def _refresh_risk(self) -> None:
        seen = self.exposure_ns > 0
        risk = np.array(self._risk)
        risk[seen] = np.minimum(1.0, self.late_time_ns[seen] / self.exposure_ns[seen])
        self._risk = risk.tolist()

    def calibrate(
        self,
        now_ns: Callable[[], int],
        duration_ns: int,
        sleep_s: Callable[[float], None] | None = None,
        window_ns: int = 160_000,
    ) -> None:
        """Learn from the gaps of spins on ``now_ns`` for ``duration_ns`` of wall time.

        With ``sleep_s``, in the engine's regime: sleep, wake 60 µs before a deadline and
        spin to it (as the engine waits for a sample), spin 40 µs more (its sample's
        work), then record gaps over ``window_ns`` (where its pulse ends fall), rest a
        varying 100-300 µs (so the windows cover every phase) and repeat; about the
        engine's duty. Only the recorded windows count as exposure: a vCPU that spins
        flat out, or that has just woken, is interrupted more often than the engine's at
        a pulse end. Without ``sleep_s``, one continuous recorded spin.
        """
        if duration_ns <= 0:
            return
        late = self.late_ns
        t = now_ns()
        t_end = t + duration_ns
        seed = 12345
        # (start, end, gaps) per recorded window; folded after the last one, so that no
        # numpy work shifts the windows' timing
        spins: list[tuple[int, int, list[tuple[int, int]]]] = []
        while t < t_end:
            stop = t_end
            if sleep_s is not None:
                seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
                deadline = t + 160_000 + (seed % 200_000)
                sleep_s(max(0.0, (deadline - 60_000 - now_ns()) * 1e-9))
                while now_ns() < deadline + 40_000:
                    pass
                stop = deadline + 40_000 + window_ns
            gaps: list[tuple[int, int]] = []
            start = last = now_ns()
            while last < stop:
                x = now_ns()
                if x - last > late:
                    gaps.append((last, x))
                last = x
            spins.append((start, last, gaps))
            t = last
        for start, end, gaps in spins:
            self._fold_spin(start, end, gaps)
        self._refresh_risk()

    def load_risk(self, risk: Any) -> None:
        """Replace the map with ``risk`` (one probability per bin), e.g. a saved one."""
        r = np.asarray(risk, dtype=np.float64)
        if r.shape != (self.nbins,) or not np.all((r >= 0.0) & (r <= 1.0)):
            raise ValueError(
                f"edge phase map: expected {self.nbins} values in 0..1, got shape {r.shape}"
            )
        self._risk = r.tolist()

    @property
    def risk(self) -> FArray:
        """The map, one probability per bin (a copy)."""
        return np.array(self._risk)

    def bin_of(self, t_ns: int) -> int:
        return int((t_ns % self.period_ns) // self.bin_ns)

    def observe_edge(self, t_edge_ns: int, error_ns: int) -> None:
        """A real pulse end due at ``t_edge_ns`` came ``error_ns`` late."""
        if error_ns > self.stall_ns:
            self.stalls += 1
            return
        b = self.bin_of(t_edge_ns)
        hit = 1.0 if error_ns >= self.late_ns else 0.0
        r = self._risk[b] + self.alpha * (hit - self._risk[b])
        self._risk[b] = r
        self.edges_observed += 1

    # -- choosing ----------------------------------------------------------------------
    def cost(self, t_ns: int) -> float:
        """Largest risk among the bins within ``±guard_ns`` of ``t_ns`` (at most two, as
        ``guard_ns <= bin_ns``)."""
        n, w, r = self.nbins, self.bin_ns, self._risk
        a = r[((t_ns - self.guard_ns) // w) % n]
        b = r[((t_ns + self.guard_ns) // w) % n]
        return a if a > b else b

    def choose_delay(self, t0_ns: int, pulse_ns: int, step_ns: int, max_steps: int) -> int:
        """How many ``step_ns`` to delay a pulse due to start at ``t0_ns`` (0..max_steps)."""
        if max_steps <= 0 or pulse_ns <= 0:
            return 0
        # this runs in the engine's spare time between samples: plain ints and one list
        r, n, w, g = self._risk, self.nbins, self.bin_ns, self.guard_ns
        t = t0_ns + pulse_ns
        costs: list[float] = []
        for _ in range(max_steps + 1):
            a = r[((t - g) // w) % n]
            b = r[((t + g) // w) % n]
            costs.append(a if a > b else b)
            t += step_ns
        limit = min(costs) + self.tie
        k = 0
        while costs[k] > limit:
            k += 1
        self.choices += 1
        if k:
            self.delayed += 1
            self.delay_steps_total += k
        return k

    def status(self) -> dict[str, Any]:
        """Every counter; the map's summary is plain Python over the list (the engine
        publishes this between samples, where numpy calls cost ~100 µs in all)."""
        r = self._risk
        return {
            "period_us": self.period_ns / 1000.0,
            "bin_us": self.bin_ns / 1000.0,
            "calibrated_ms": self.calibrated_ns / 1e6,
            "gaps": self.gaps,
            "stalls": self.stalls,
            "risk_mean": sum(r) / len(r),
            "risk_max": max(r),
            "bins_over_1pc": sum(1 for x in r if x > 0.01),
            "edges_observed": self.edges_observed,
            "pulses_placed": self.choices,
            "pulses_delayed": self.delayed,
            "delay_steps_total": self.delay_steps_total,
        }
