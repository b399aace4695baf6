"""Shared data: the source's training session (eq. 22–23) and initial map (eq. 24–25)."""

from __future__ import annotations

# eq. 22 pulses [µs] with the consistent pairing of displacements [counts] (SPEC.md):
# negative pulses -> -1, -32, -800, -9336, -99185; positive -> 1, 46, 806, 9109, 96848.
TRAIN_PULSES = [-100, 100, 1000, -1000, 10000, -10000, 100000, -100000, 1000000, -1000000]
TRAIN_DISPL = [-1, 1, 46, -32, 806, -800, 9109, -9336, 96848, -99185]

D25 = [-1e5, -1e4, -1e3, -100, -10, -1, 0, 1, 10, 100, 1e3, 1e4, 1e5]
P25 = [-1008164, -106651, -12109, -1797, -361, -100, 0, 100, 280, 1639, 12103, 109140, 1032332]
