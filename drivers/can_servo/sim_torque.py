"""Applied torque of the simulated drive: a step, or a ramp at the torque slope 0x6087.

A new target at t0 starts a segment from the torque applied at t0 (per-mille)::

    torque(t) = v0 + sign(target - v0) * slope * (t - t0) / 1e9, held at target once reached

with ``slope`` in per-mille of rated torque per second (0x6087's unit). Slope 0 means a step:
CiA 402 gives 0 no meaning, and this model's choice (UNSOURCED) is "no limit". Every
segment is kept so that the delivered impulse can be integrated exactly afterwards
(:func:`impulse`), whatever the plant's sampling.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple


class Segment(NamedTuple):
    t0_ns: int
    v0: float  # per-mille
    target: int  # per-mille
    slope: int  # per-mille per second, 0 = step


def value_at(seg: Segment, t_ns: int) -> float:
    if seg.slope <= 0 or t_ns >= end_ns(seg):
        return float(seg.target)
    d = seg.slope * (t_ns - seg.t0_ns) / 1e9
    return seg.v0 + d if seg.target > seg.v0 else seg.v0 - d


def end_ns(seg: Segment) -> int:
    """When the segment reaches its target (its start for a step)."""
    if seg.slope <= 0:
        return seg.t0_ns
    return seg.t0_ns + round(abs(seg.target - seg.v0) / seg.slope * 1e9)


class TorqueRamp:
    """The drive's applied torque; ``segments`` is its whole history."""

    def __init__(self) -> None:
        self.segments: list[Segment] = [Segment(0, 0.0, 0, 0)]

    def at(self, t_ns: int) -> float:
        return value_at(self.segments[-1], t_ns)

    def set(self, t_ns: int, target: int, slope: int) -> None:
        last = self.segments[-1]
        if target == last.target and slope == last.slope:
            return
        self.segments.append(Segment(t_ns, self.at(t_ns), target, slope))

    def stop(self, t_ns: int) -> None:
        """Torque off at once (disable, fault, quick stop done): no ramp."""
        self.segments.append(Segment(t_ns, 0.0, 0, 0))


def impulse(segments: list[Segment], t_a: int, t_b: int) -> float:
    """Integral of the torque over [t_a, t_b] in per-mille x seconds (exact: trapezoids)."""
    total = 0.0
    for k, seg in enumerate(segments):
        s_end = segments[k + 1].t0_ns if k + 1 < len(segments) else t_b
        lo, hi = max(seg.t0_ns, t_a), min(s_end, t_b)
        if hi <= lo:
            continue
        knee = end_ns(seg)
        points = [lo] + ([knee] if lo < knee < hi else []) + [hi]
        for x0, x1 in itertools.pairwise(points):
            total += (value_at(seg, x0) + value_at(seg, x1)) / 2 * (x1 - x0) / 1e9
    return total
