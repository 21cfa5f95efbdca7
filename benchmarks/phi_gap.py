"""How tight is Φ? Each enclosure method against the tie-exact sampled hull (a lower bound of the
true image, evaluated in exact rationals at a lattice of points per cell, corners included;
benchmarks/_hull.py), on random cells of an example.

Per (example, η, input, method): the excess width of Φ over the hull in units of η (max and
mean over cells and dimensions, exact), the number of exact hull values outside Φ (must be 0:
Φ is sound), and the number of (cell, input) pairs whose successors (SPEC §3: Fo, Fu boxes,
sink flags) differ from the hull's — with the faces near a grid line left to the float rule
(before issue 11) and decided exactly (now; no z3). The hull's successors are themselves
decided on its exact extremes, so a corner extreme on a line counts as on the line.

    python benchmarks/phi_gap.py vanderpol:0.02 dubins:0.1 --cells 2000
"""
from __future__ import annotations

import argparse
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
ROOT = Path(__file__).resolve().parent.parent

from _hull import ExactHull                                      # noqa: E402
from satsynth.abstraction import load, phi                       # noqa: E402
from satsynth.abstraction.core import pair_successors            # noqa: E402
from satsynth.abstraction.index_boxes import removed_boxes  # noqa: E402
from satsynth.abstraction.successors import successor_boxes  # noqa: E402

METHODS = [("natural",), ("centred",), ("monotone",), ("natural", "centred", "monotone")]


def _differ(a, b) -> np.ndarray:
    out = np.zeros(len(a[0]), dtype=bool)
    for x, y in zip(a, b):
        x, y = np.asarray(x), np.asarray(y)
        out |= (x != y).any(axis=1) if x.ndim > 1 else (x != y)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="*", default=["vanderpol:0.02", "dubins:0.1"])
    ap.add_argument("--cells", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print("example | eta | input, method | max excess/η | mean excess/η | exact samples "
          "escaping Φ | successors ≠ hull's: float faces | exact faces")
    print("--- | --- | --- | --- | --- | --- | --- | ---")
    for row in args.rows:
        ex, eta = row.split(":")
        s = load(ROOT / "examples" / f"{ex}.toml").with_eta([float(eta)])
        g = s.grid
        rng = np.random.default_rng(args.seed)
        ids = np.sort(rng.choice(np.flatnonzero(s.valid_mask()), size=args.cells,
                                 replace=False))
        lo, hi = g.cell_box(ids)
        hull = ExactHull(s, per_dim=21 if g.dim == 2 else 9)
        removed = ~s.valid_mask()
        boxes = removed_boxes(s, g, removed) if removed.any() else []
        etas = [Fraction(e) for e in g.eta]
        for u in range(len(s.inputs)):
            h_lo, h_hi, ext = hull(u, ids, lo, hi)
            ref = pair_successors(s, u, ids, h_lo, h_hi, extremes=ext)
            exact = {}
            for d in range(g.dim):
                for side in ("lo", "hi"):
                    known, q = hull.exact_extreme(u, ids, d, side)
                    exact[(d, side)] = (q.lo.fractions(len(ids)), q.hi.fractions(len(ids)))
            for m in METHODS:
                pl, ph = phi(s, u, lo, hi, m)
                excess, escape = [], 0
                for d in range(g.dim):
                    hl_lo, hl_hi = exact[(d, "lo")]
                    hh_lo, hh_hi = exact[(d, "hi")]
                    for i in range(len(ids)):
                        a, b = Fraction(float(pl[i, d])), Fraction(float(ph[i, d]))
                        escape += (hl_lo[i] < a) + (hh_hi[i] > b)
                        excess.append(float(((b - a) - (hh_lo[i] - hl_hi[i])) / etas[d]))
                before = _differ(successor_boxes(s, pl, ph, None, boxes), ref)
                now = _differ(pair_successors(s, u, ids, pl, ph, m), ref)
                print(f"{ex} | {eta} | u{u} {'+'.join(m)} | {max(excess):.4f} | "
                      f"{np.mean(excess):.5f} | {escape} | {int(before.sum())} | "
                      f"{int(now.sum())}", flush=True)


if __name__ == "__main__":
    main()
