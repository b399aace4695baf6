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

4. ``extend_grid_counts`` (the map's d grid; empty = the source's vector only, the
   default). After the vector, where a table point ``g`` [counts] of the grid is not
   *bracketed* by what moved, the plan adds pulses instead of leaving ``g`` to the linear
   extrapolation toward (0, 0) that a pulse below break-away forces (issue 13: on the
   chapter-5 brake the ±100 and ±1000 µs pulses move nothing, so d = ±1 and ±10 came
   from 54 and 543 µs pulses that move nothing either). ``g`` is bracketed when a pair
   of its sign moved ``g/√10 <= |d| <= |g|`` (at or just below it) and one ``|d| >= |g|``.
   Points beyond the largest move of their sign are left to the vector. The next pulse
   for the smallest unbracketed point is the geometric mean of the longest pulse that
   moved less than ``g/√10`` (0 counts included) and the shortest that moved more than
   ``|g|``: a bisection in log p, one measured pulse at a time. It is applied if it fits
   (2.); a point whose bisection has closed to 2 % without bracketing it (the brake's
   position dependence) is given up. At most ``MAX_EXTENSION`` pulses are added. The
   signs alternate where both have a point left, so the axis zig-zags.
   Near break-away the brake's position dependence can make a longer extension pulse move
   less than a shorter one; :meth:`table_pairs` leaves such an extension pair out of the
   map's table (which must be monotone) and says so in the status. The source vector's
   own pairs are always passed on as measured.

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
#: the most pulses the extension adds to the training vector
MAX_EXTENSION = 16
#: a point is bracketed from below by a move within this factor under it (one half decade)
BRACKET_FACTOR = math.sqrt(10.0)


@dataclass
class TrainingPlan:
    """The training pulses left to apply, chosen one at a time (see the module doc)."""

    pulses_us: Sequence[float]
    lo_counts: float | None = None
    hi_counts: float | None = None
    margin_counts: float = 0.0
    b_bound: float = 0.0
    cut_guard: bool = False
    extend_grid_counts: Sequence[float] = ()
    measured: list[tuple[float, float]] = field(default_factory=list)
    skipped: list[float] = field(default_factory=list)
    stopped: str | None = None
    extension_us: list[float] = field(default_factory=list)
    given_up_counts: list[float] = field(default_factory=list)
    inconsistent_us: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        for p in self.pulses_us:
            if not math.isfinite(p) or p == 0.0:
                raise ValueError(f"training pulses must be finite and nonzero, got {p!r}")
        if not math.isfinite(self.margin_counts) or self.margin_counts < 0:
            raise ValueError(f"margin_counts must be >= 0, got {self.margin_counts!r}")
        if not math.isfinite(self.b_bound) or self.b_bound < 0:
            raise ValueError(f"b_bound must be >= 0 counts/µs², got {self.b_bound!r}")
        for g in self.extend_grid_counts:
            if not math.isfinite(g):
                raise ValueError(f"extend_grid_counts must be finite, got {g!r}")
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
        if self.stopped is not None:
            return None
        if not self._remaining:
            return self._next_extension(y_counts)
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

    def unbracketed(self, sign: float) -> list[float]:
        """The grid points of ``sign`` (±1) not bracketed by the moves so far (module doc,
        4.), smallest first, less those given up."""
        moves = [abs(d) for p, d in self.measured if (p > 0) == (sign > 0) and abs(d) >= 1.0]
        if not moves:
            return []
        out = []
        for g in sorted(abs(v) for v in self.extend_grid_counts if v * sign > 0):
            if g > max(moves) or math.copysign(g, sign) in self.given_up_counts:
                continue
            below = any(g / BRACKET_FACTOR <= d <= g for d in moves)
            if not (below and any(d >= g for d in moves)):
                out.append(g)
        return out

    def _bisect(self, sign: float, g: float) -> float | None:
        """The next pulse [µs] toward a move of about ``g`` (module doc, 4.), None if the
        bisection has closed."""
        mine = [(abs(p), abs(d)) for p, d in self.measured if (p > 0) == (sign > 0)]
        short = [p for p, d in mine if d < g / BRACKET_FACTOR]
        long = [p for p, d in mine if d > g]
        if not long:
            return None
        hi = min(long)
        lo = max((p for p in short if p < hi), default=hi / 10.0)
        if hi <= lo * 1.02:
            return None
        return math.copysign(math.sqrt(lo * hi), sign)

    def _next_extension(self, y_counts: float) -> float | None:
        if not self.extend_grid_counts or len(self.extension_us) >= MAX_EXTENSION:
            return None
        last = self.measured[-1][0] if self.measured else 1.0
        for sign in (-1.0, 1.0) if last > 0 else (1.0, -1.0):
            for g in self.unbracketed(sign):
                p = self._bisect(sign, g)
                if p is None:
                    self.given_up_counts.append(math.copysign(g, sign))
                    continue
                if self._fits(y_counts, p):
                    self.extension_us.append(p)
                    return p
                break  # no room that way: try the other sign
        return None

    def _extension_status(self) -> dict[str, Any]:
        return {
            "extension_us": list(self.extension_us),
            "given_up_counts": list(self.given_up_counts),
            "inconsistent_us": list(self.inconsistent_us),
        }

    def table_pairs(
        self, pulses_us: Sequence[float], displacements: Sequence[float]
    ) -> tuple[list[float], list[float]]:
        """The applied pulses and their moves for the law's table: all of them, less the
        extension pairs that would make it non-monotone (module doc, 4.)."""
        extension = set(self.extension_us)
        kept: list[tuple[float, float]] = []
        for p, d in zip(pulses_us, displacements, strict=True):
            if p not in extension or _consistent(kept, p, d):
                kept.append((float(p), float(d)))
            else:
                self.inconsistent_us.append(float(p))
        return [p for p, _ in kept], [d for _, d in kept]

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
        } | (self._extension_status() if self.extend_grid_counts else {})


def _consistent(pairs: list[tuple[float, float]], p_us: float, d_counts: float) -> bool:
    """(p, d) keeps the moves of its sign monotone in |p| (moves of 0 are not in a table)."""
    if d_counts == 0.0:
        return True
    for q, e in pairs:
        if (q > 0) != (p_us > 0) or e == 0.0:
            continue
        if (abs(q) < abs(p_us) and abs(e) > abs(d_counts)) or (
            abs(q) > abs(p_us) and abs(e) < abs(d_counts)
        ):
            return False
    return True
