"""``oracle``: the fastest single pulse that lands in the band, found by replaying the future.

Not a controller one could build: at every decision it clones the engine and the simulated
plant (noise generator included, :mod:`aicd.bench.oracle_clone`) and replays candidate
pulses through the engine's own compiled loop, under the same rules as every law (the
pulse lead, the pulse edges between samples, the settle detection). It is the limit of
any impulsive controller on this plant: the row every method's settling time is divided by.

Decision at error ``e = r - y`` [counts], tolerance ``tol`` [counts] (the move's, from the
cloned registers), ``s = sgn(e)``; ``out(p)`` = the replay of pulse ``s·p`` [µs, p >= 0],
classified by its final error ``e_f = r - y_f``::

    under:  s·e_f >  tol  (or the pulse did not move the axis far enough)
    lands:  |e_f| <= tol and the axis settled
    over:   s·e_f < -tol  (or a fault: e.g. past a soft limit)

1. bracket: ``p_lo = 0`` is under (no pulse, no motion). First guess ``p_0`` from the
   oracle's own earlier landings (log-log interpolation of |e| -> p; 3000 µs before
   any), then ×2 until over or lands, ÷2 until under or lands (``p <= max_pulse_us``).
2. land: regula falsi in (p, s·(y_f - y)) between the under and over ends, each new point
   kept at least a quarter of the bracket from both ends, until a pulse lands or the
   bracket is narrower than ``resolution_us`` (then the band is out of reach: the
   candidate with the smallest |e_f| is applied and the next decision tries again).
3. window: the landing set is one interval (d(p) is monotone near a target: measured,
   issue 14); each edge: from the landing pulse, steps of 2, 4, 8 ... µs outwards
   (never past the known under/over end) until one misses, then bisection to
   ``resolution_us``.
4. scan: ``scan_points`` pulses evenly over the window, edges included. The chosen
   pulse is the landing one with the earliest ``t_in`` (start of the final unbroken run
   inside the band: the engine's settling time), ties to the smallest |e_f|, then the
   shortest pulse.

Cost per decision: ``replays`` (in :meth:`OracleLaw.status`; typically 20-40) replays of
one pulse and its settle, each ~0.2-3 ms of wall time on the compiled loop. The applied
pulse's outcome is kept as a :class:`Prediction`; ``observe`` checks the real ``e_f``
against it (``prediction_matches`` / ``prediction_misses``).
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from aicd.bench.oracle_clone import Outcome
from aicd.control.protocols import LawContext

FIRST_GUESS_US = 3000.0


class CloneSource(Protocol):
    """What the oracle needs of the engine (implemented by ``EngineCloneSource``)."""

    @property
    def max_pulse_us(self) -> float: ...

    def snapshot(self) -> int:
        """Copy the state at this decision; return the decision sample [ns]."""
        ...

    def tolerance_counts(self) -> float:
        """The active move's tolerance in the snapshot [counts]."""
        ...

    def reference_applied_ns(self) -> int:
        """The sample at which the snapshot's reference was applied [ns]."""
        ...

    def replay(self, p_us: float) -> Outcome: ...


@dataclass(frozen=True, slots=True)
class Prediction:
    """The oracle's forecast of the pulse it applied (what the engine will report)."""

    r_counts: int
    y_i_counts: int
    outcome: Outcome
    lands: bool
    settling_s: float | None  # t_in - t_ref when it lands [s]
    replays: int  # replays this decision took
    window_us: tuple[float, float] | None  # the landing window [a, b] of |p| [µs]; None: none


class OracleLaw:
    """The oracle as an impulse law (see the module header). Build with ``build_oracle``."""

    name = "oracle"

    def __init__(
        self, source: CloneSource, *, resolution_us: float = 0.5, scan_points: int = 12
    ) -> None:
        if not resolution_us > 0:
            raise ValueError(f"resolution_us must be > 0 µs, got {resolution_us!r}")
        if scan_points < 2:
            raise ValueError(f"scan_points must be >= 2, got {scan_points!r}")
        self.source = source
        self.resolution_us = float(resolution_us)
        self.scan_points = int(scan_points)
        self.predictions: list[Prediction] = []
        self.decisions = 0
        self.replays = 0
        self.unreachable = 0  # decisions where no pulse landed
        self.prediction_matches = 0
        self.prediction_misses = 0
        #: wall time of each decision [s] (cost accounting; the first includes compiling
        #: the engine's loop when the engine had not run yet)
        self.decision_wall_s: list[float] = []
        self._landed: list[tuple[float, float]] = []  # (|e| counts, p µs), sorted by |e|

    # -- ImpulseLaw ------------------------------------------------------------------------
    def next_pulse(self, ctx: LawContext) -> float:
        t0 = time.perf_counter()
        src = self.source
        src.snapshot()
        tol = src.tolerance_counts()
        r, y = int(ctx.r_counts), int(ctx.y_counts)
        s = 1.0 if ctx.e_i_counts > 0 else -1.0
        target = abs(ctx.e_i_counts)
        seen: dict[float, Outcome] = {}

        def run(p: float) -> Outcome:
            p = min(max(p, 0.0), src.max_pulse_us)
            if p not in seen:
                seen[p] = src.replay(s * p)
            return seen[p]

        def kind(o: Outcome) -> int:
            """-1 under, 0 lands, +1 over."""
            if o.event == "fault":
                return 1
            e_f = s * (r - o.y_f_counts)
            if abs(e_f) <= tol and o.event == "settled":
                return 0
            return -1 if e_f >= 0 else 1

        def moved(o: Outcome) -> float:
            return s * (o.y_f_counts - y)

        land = self._bracket_and_land(run, kind, moved, target)
        best: Outcome
        window: tuple[float, float] | None = None
        if land is None:
            self.unreachable += 1
            best = min(seen.values(), key=lambda o: (abs(r - o.y_f_counts), abs(o.p_us)))
        else:
            best, window = self._earliest_in_window(run, kind, r, *land)
            self._remember(target, abs(best.p_us))
        t_ref = src.reference_applied_ns()
        lands = kind(best) == 0
        settling = (best.t_in_ns - t_ref) * 1e-9 if lands and best.t_in_ns >= 0 else None
        self.decisions += 1
        self.replays += len(seen)
        self.predictions.append(Prediction(r, y, best, lands, settling, len(seen), window))
        self.decision_wall_s.append(time.perf_counter() - t0)
        return best.p_us

    def observe(self, ctx: LawContext, p_us: float, e_f: float) -> None:
        if not self.predictions:
            return
        pred = self.predictions[-1]
        same = pred.outcome.p_us == p_us and float(pred.r_counts - pred.outcome.y_f_counts) == e_f
        if same:
            self.prediction_matches += 1
        else:
            self.prediction_misses += 1

    def status(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "decisions": self.decisions,
            "replays": self.replays,
            "replays_per_decision": self.replays / self.decisions if self.decisions else 0.0,
            "unreachable": self.unreachable,
            "decision_wall_ms_median": 1e3 * float(np.median(self.decision_wall_s[1:]))
            if len(self.decision_wall_s) > 1
            else math.nan,
            "prediction_matches": self.prediction_matches,
            "prediction_misses": self.prediction_misses,
            "resolution_us": self.resolution_us,
            "scan_points": self.scan_points,
        }

    # -- the search ------------------------------------------------------------------------
    def _first_guess(self, target: float) -> float:
        pts = self._landed
        if not pts:
            return FIRST_GUESS_US
        i = bisect.bisect_left(pts, (target, -math.inf))
        if i == 0:
            (e1, p1) = pts[0]
            return p1 * math.sqrt(target / e1) if e1 > 0 else p1
        if i >= len(pts):
            (e1, p1) = pts[-1]
            return p1 * math.sqrt(target / e1) if e1 > 0 else p1
        (e0, p0), (e1, p1) = pts[i - 1], pts[i]
        if e1 <= e0 or e0 <= 0:
            return p0
        w = math.log(target / e0) / math.log(e1 / e0)
        return math.exp(math.log(p0) + w * (math.log(p1) - math.log(p0)))

    def _remember(self, target: float, p_us: float) -> None:
        if target > 0 and p_us > 0:
            bisect.insort(self._landed, (target, p_us))
            if len(self._landed) > 4096:  # keep it bounded: drop every other point
                self._landed = self._landed[::2]

    def _bracket_and_land(
        self, run: Any, kind: Any, moved: Any, target: float
    ) -> tuple[float, float, float] | None:
        """(under end, a landing pulse, over end) [µs], or None if nothing lands."""
        cap = self.source.max_pulse_us
        lo, d_lo = 0.0, 0.0
        hi: float | None = None
        d_hi = 0.0
        p = min(self._first_guess(target), cap)
        while True:  # 1. bracket
            o = run(p)
            k = kind(o)
            if k == 0:
                break
            if k < 0:
                lo, d_lo = p, moved(o)
                if hi is not None:
                    break
                if p >= cap:
                    return None  # even the longest pulse falls short
                p = min(2.0 * p, cap)
            else:
                hi, d_hi = p, moved(o)
                if lo > 0 or p <= self.resolution_us:
                    break
                p = 0.5 * p
        if k == 0:
            land = p
            # the ends of the bracket around it: the nearest known under and over pulses
            # (found on the way, or at 0 and the cap)
            return lo, land, hi if hi is not None else cap
        assert hi is not None
        while hi - lo > self.resolution_us:  # 2. land
            span = d_hi - d_lo
            frac = (target - d_lo) / span if span > 0 else 0.5
            frac = min(max(frac, 0.25), 0.75)
            p = lo + frac * (hi - lo)
            o = run(p)
            k = kind(o)
            if k == 0:
                return lo, p, hi
            if k < 0:
                lo, d_lo = p, moved(o)
            else:
                hi, d_hi = p, moved(o)
        return None

    def _edge(self, run: Any, kind: Any, land: float, bound: float) -> float:
        """The last landing pulse from ``land`` towards ``bound`` (a non-landing end),
        to ``resolution_us``: steps doubling from 2 µs until one misses, then bisection."""
        res = self.resolution_us
        inside, step = land, 2.0
        while True:
            q = land + math.copysign(step, bound - land)
            if (q - bound) * (land - bound) <= 0:  # at or past the known end
                outside = bound
                break
            if kind(run(q)) != 0:
                outside = q
                break
            inside, step = q, 2.0 * step
        while abs(outside - inside) > res:
            m = 0.5 * (inside + outside)
            if kind(run(m)) == 0:
                inside = m
            else:
                outside = m
        return inside

    def _earliest_in_window(
        self, run: Any, kind: Any, r: int, lo: float, land: float, hi: float
    ) -> tuple[Outcome, tuple[float, float]]:
        a = self._edge(run, kind, land, lo)  # 3. the window [a, b]
        b = self._edge(run, kind, land, hi)
        n = self.scan_points  # 4. scan
        pts = [a + (b - a) * i / (n - 1) for i in range(n)] + [land]
        best: Outcome | None = None
        best_key: tuple[int, int, float] | None = None
        for p in pts:
            o = run(p)
            if kind(o) != 0 or o.t_in_ns < 0:
                continue
            key = (o.t_in_ns, abs(r - o.y_f_counts), abs(o.p_us))
            if best_key is None or key < best_key:
                best, best_key = o, key
        assert best is not None  # ``land`` itself lands
        return best, (a, b)


def build_oracle(engine: Any, *, resolution_us: float = 0.5, scan_points: int = 12) -> OracleLaw:
    """The oracle over ``engine``'s state. Raises ``OracleUnavailable`` (a ValueError naming
    the driver) when the driver has no compiled simulated plant to clone."""
    from aicd.bench.oracle_clone import clone_source_for

    return OracleLaw(clone_source_for(engine), resolution_us=resolution_us, scan_points=scan_points)
