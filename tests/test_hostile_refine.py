"""What a hostile review of ``run --refine K`` and the readers of a refined (product) run found
(each case failed before its fix)."""
from __future__ import annotations

import numpy as np

from satsynth.abstraction.finite import load
from satsynth.model.partition import Partition

from support import EXAMPLES


def test_a_huge_refine_band_stops_when_the_band_stops_growing(monkeypatch):
    """``--refine-band 1000000`` on robot looped a million dilations of an already full mask
    (minutes of CPU for 100 cells): the band is grown only while it grows."""
    s = load(EXAMPLES / "robot.toml").with_eta(["0.2"])
    p = Partition.uniform(s.grid)
    m = np.zeros(p.size, dtype=bool)
    m[s.grid.flat(np.array([4, 4]))] = True
    calls = [0]
    roll = np.roll

    def counted(*args, **kw):
        calls[0] += 1
        if calls[0] > 10_000:
            raise RuntimeError("the band kept growing a full mask")
        return roll(*args, **kw)

    monkeypatch.setattr(np, "roll", counted)
    grown = p.neighbours(m, 1_000_000)
    assert grown.all() and grown.sum() == 100     # 10 × 10 cells, all within 5 layers
    assert p.neighbours(m, 2).sum() == 25        # a band that still grows is unchanged
