"""The order and extent of the open-loop training pulses, bounded by the soft limits.

The source applies its training vector (eq. 22) blindly. On a machine with soft limits a
1 s full-voltage pulse can carry the axis thousands of counts past them, so the engine
asks this plan for each next pulse instead of walking the list.

Algorithm, for the training vector ``P`` [µs]:

0. Pulses are applied in the order of ``P`` (the source's order when every pulse fits).

1. Predict the travel of a candidate pulse ``p`` [counts], from the pairs measured so far
   that moved (``|d| >= 1``), those of ``p``'s sign when there are any, else all:

   * a measured pair of the same magnitude: its ``|d|``;
   * two or more smaller pairs ``(p_k, d_k), (p_j, d_j)`` (the two largest):
     geometric growth from them, ``|d_j| · (|d_j|/|d_k|)^(log(|p|/|p_j|)/log(|p_j|/|p_k|))``
     times ``safety`` (1.25). A pulse from rest moves ``∝ p²`` while friction dominates and
     ``∝ p`` once the speed saturates, so the growth per decade falls with ``|p|`` and the
     last measured growth bounds the next one;
   * one smaller pair: ``|d_j| · (p/p_j)²`` (the friction-dominated bound);
   * none that moved: ``b_bound · p²`` (``b_bound`` [counts/µs²], the most a pulse from rest
     can move per µs², a property of the machine; ``0`` = no bound: pulses that have not
     been preceded by a moving one are applied unchecked).

2. The pulse fits when ``y + sgn(p)·travel`` lies within ``[lo + margin, hi - margin]``,
   or, from outside that band, when it goes back toward it without passing its far side.
   When the next pulse of ``P`` does not fit, the first later pulse of the same magnitude
   and the other sign that fits goes first (the vector alternates signs, so the axis
   zig-zags back toward where it started).

3. Training stops early, with the pulses measured so far, at the first pulse for which
   neither sign fits, or when the engine cut a pulse short (:meth:`stop`). With
   ``cut_guard`` (the engine's travel cut is in force) the first pulse that does not fit
   still runs once, in the direction with more room: the cut ends it near the limit, so
   it measures a pair there instead of leaving that decade to extrapolation. :attr:`stopped`
   then says why and :attr:`skipped` lists the pulses left out.

The prediction is not a bound in the break-away region (the growth per decade rises
there), so the engine also cuts a training pulse once the load has covered
``1/(1 + training_coast_ratio)`` of its room to the limit ahead (kernel ``TRAVEL_CUT``):
the prediction keeps the pulses that clearly do not fit from starting at all, the cut
catches the ones it underestimated.

``margin`` [counts] keeps the prediction's error away from the limits (0 = none). A limit
of ``None`` is no limit. Nothing here moves anything: the engine applies the pulse and
reports ``(p, d)`` back with :meth:`record`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

SAFETY = 1.25


@dataclass
class TrainingPlan:
    """The training pulses left to apply, chosen one at a time (see the module doc)."""

    pulses_us: Sequence[float]
    lo_counts: float | None = None
    hi_counts: float | None = None
    margin_counts: float = 0.0
    b_bound: float = 0.0
    cut_guard: bool = False
    measured: list[tuple[float, float]] = field(default_factory=list)
    skipped: list[float] = field(default_factory=list)
    stopped: str | None = None

    def __post_init__(self) -> None:
        for p in self.pulses_us:
            if not math.isfinite(p) or p == 0.0:
                raise ValueError(f"training pulses must be finite and nonzero, got {p!r}")
        if not math.isfinite(self.margin_counts) or self.margin_counts < 0:
            raise ValueError(f"margin_counts must be >= 0, got {self.margin_counts!r}")
        if not math.isfinite(self.b_bound) or self.b_bound < 0:
            raise ValueError(f"b_bound must be >= 0 counts/µs², got {self.b_bound!r}")
        self._remaining = [float(p) for p in self.pulses_us]
        self._guarded = False

    @property
    def total(self) -> int:
        return len(self.pulses_us)

    def predict_travel(self, p_us: float) -> float | None:
        """Predicted ``|d|`` [counts] of pulse ``p_us`` from rest; None = no bound known."""
        moved = [(p, d) for p, d in self.measured if abs(d) >= 1.0]
        same = [(p, d) for p, d in moved if (p > 0) == (p_us > 0)]
        pairs = same or moved
        m = abs(p_us)
        equal = [abs(d) for p, d in pairs if abs(p) == m]
        if equal:
            return max(equal)
        smaller = sorted(
            ((abs(p), abs(d)) for p, d in pairs if abs(p) < m), key=lambda pd: (pd[0], pd[1])
        )
        # one pair per magnitude (the largest travel of it)
        best: dict[float, float] = {}
        for pm, dm in smaller:
            best[pm] = max(dm, best.get(pm, 0.0))
        mags = sorted(best)
        if len(mags) >= 2:
            pk, pj = mags[-2], mags[-1]
            dk, dj = best[pk], best[pj]
            growth = max(dj / dk, 1.0) if dk > 0 else (pj / pk) ** 2
            exponent = math.log(m / pj) / math.log(pj / pk)
            return float(dj * growth**exponent * SAFETY)
        if len(mags) == 1:
            pj = mags[0]
            return best[pj] * (m / pj) ** 2
        if self.b_bound > 0:
            return self.b_bound * m * m
        return None

    def _fits(self, y: float, p_us: float) -> bool:
        travel = self.predict_travel(p_us)
        if travel is None:
            return True
        lo = -math.inf if self.lo_counts is None else self.lo_counts + self.margin_counts
        hi = math.inf if self.hi_counts is None else self.hi_counts - self.margin_counts
        end = y + math.copysign(travel, p_us)
        if lo <= end <= hi:
            return True
        # outside the band already: a pulse back toward it fits if it does not overshoot
        toward = (y > hi and p_us < 0) or (y < lo and p_us > 0)
        return toward and lo <= end if p_us < 0 else toward and end <= hi

    def next_pulse(self, y_counts: float) -> float | None:
        """The next pulse [µs] to apply from position ``y_counts``, or None: done/stopped."""
        if self.stopped is not None or not self._remaining:
            return None
        first = self._remaining[0]
        candidates = [first] + [
            p for p in self._remaining[1:] if abs(p) == abs(first) and (p > 0) != (first > 0)
        ]
        for p in candidates:
            if self._fits(y_counts, p):
                self._remaining.remove(p)
                return p
        travel = self.predict_travel(first)
        if self.cut_guard and not self._guarded:
            # the engine cuts a pulse at its travel bound: the first pulse predicted not to
            # fit still runs, toward the side with more room, and measures a (shorter)
            # pulse near the limit; if it is cut, the engine ends the plan (stop)
            self._guarded = True
            up = math.inf if self.hi_counts is None else self.hi_counts - y_counts
            down = math.inf if self.lo_counts is None else y_counts - self.lo_counts
            p = max(candidates, key=lambda c: up if c > 0 else down)
            self._remaining.remove(p)
            return p
        self.skipped.extend(self._remaining)
        self._remaining.clear()
        self.stopped = (
            f"training stopped at the soft limits before the ±{abs(first):g} µs pulses: "
            f"their predicted travel ({travel:.0f} counts) does not fit between "
            f"y = {y_counts:.0f} and the limits [{self.lo_counts}, {self.hi_counts}] "
            f"less a margin of {self.margin_counts:g}"
        )
        return None

    def stop(self, why: str) -> None:
        """End the plan now (the engine cut a pulse at the travel bound): the pulses left
        would only go further."""
        if self.stopped is None:
            self.stopped = why
            self.skipped.extend(self._remaining)
            self._remaining.clear()

    def record(self, p_us: float, d_counts: float) -> None:
        """Pulse ``p_us`` moved the load ``d_counts``."""
        self.measured.append((float(p_us), float(d_counts)))

    def status(self) -> dict[str, Any]:
        return {
            "applied": len(self.measured),
            "total": self.total,
            "skipped_us": list(self.skipped),
            "stopped": self.stopped,
        }
