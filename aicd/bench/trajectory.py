"""Random test trajectories of the study (chapter 5.4.2).

References are drawn uniformly from ``[-span, span]`` counts (span 8000 = half a load
revolution each way), so targets scatter evenly over one revolution and the commanded
steps ``d_n = r_n - r_{n-1}`` are mostly under a third of a revolution. The start
position is itself random (the first reference is reached before measuring).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def random_references(n: int, seed: int, span_counts: int = 8000) -> npt.NDArray[np.int64]:
    """``n + 1`` references: the first is the random start, then ``n`` measured targets."""
    if n < 1:
        raise ValueError(f"trajectory length must be >= 1, got {n}")
    if span_counts < 1:
        raise ValueError(f"span must be >= 1 count, got {span_counts}")
    rng = np.random.default_rng(seed)
    return rng.integers(-span_counts, span_counts, size=n + 1, endpoint=True, dtype=np.int64)
