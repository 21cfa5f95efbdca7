"""UNSOUND ceiling for the benchmarks: Φ as the hull of f over sample points of each cell.

No sound Φ can be tighter than f's true image, and the hull of dense samples lies inside that
image (up to the float error of the samples), so an abstraction built on it bounds what any
sound tightening could buy (benchmarks/tighten_gain.py). It is **not** sound — a sampled hull
misses f's extremes between the points — and so it is not part of satsynth: never use it for
synthesis. It rests on the library's public :func:`satsynth.verify.sample_range`.
"""
from __future__ import annotations

import numpy as np

from satsynth.model.system import System
from satsynth.verify.sampling import PhiFn, sample_range


def hull_phi(system: System, per_dim: int = 9, random: int = 0, seed: int = 0) -> PhiFn:
    """A ``phi_override`` (``(k, ids, lo, hi) -> (Φ_lo, Φ_hi)``) whose boxes are the hull of f
    over a grid of ``per_dim`` points per dimension of each cell plus ``random`` seeded random
    points. UNSOUND (the module docstring)."""
    def override(k: int, ids: np.ndarray, lo: np.ndarray, hi: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        return sample_range(system, k, ids, per_dim=per_dim, random=random, seed=seed)
    return override
