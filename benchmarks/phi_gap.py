"""How tight is Φ? Each enclosure method against a dense-sampling hull (a lower bound of the
true image), on random cells of an example. Reports the excess width in units of η.

    python benchmarks/phi_gap.py vanderpol:0.02 dubins:0.1 --cells 2000
"""
from __future__ import annotations

import argparse

import numpy as np

from satsynth.abstraction import load
from satsynth.abstraction import phi

METHODS = [("natural",), ("centred",), ("monotone",), ("natural", "centred", "monotone")]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("rows", nargs="*", default=["vanderpol:0.02", "dubins:0.1"])
    ap.add_argument("--cells", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print("example | eta | method | max excess/η | mean excess/η | samples escaping Φ")
    print("--- | --- | --- | --- | --- | ---")
    for row in args.rows:
        ex, eta = row.split(":")
        s = load(f"examples/{ex}.toml").with_eta([float(eta)])
        g = s.grid
        rng = np.random.default_rng(args.seed)
        ids = rng.choice(np.flatnonzero(s.valid_mask()), size=args.cells)
        lo, hi = g.cell_box(ids)
        k = 21 if g.dim == 2 else 9
        axes = np.linspace(0, 1, k)
        G = np.stack(np.meshgrid(*[axes] * g.dim, indexing="ij"), -1).reshape(-1, g.dim)
        pts = lo[:, None, :] + (hi - lo)[:, None, :] * G[None]
        etas = np.array([float(e) for e in g.eta])
        for u in range(len(s.inputs)):
            f = s.f_float(u, pts)
            hl, hh = f.min(1), f.max(1)
            for m in METHODS:
                pl, ph = phi(s, u, lo, hi, m)
                excess = ((ph - pl) - (hh - hl)) / etas
                # float evaluation of f rounds: allow 1e-12 before calling a sample an escape
                esc = int((~((f >= pl[:, None] - 1e-12) & (f <= ph[:, None] + 1e-12))).sum())
                print(f"{ex} | {eta} | u{u} {'+'.join(m)} | {excess.max():.4f} | {excess.mean():.5f} | {esc}")


if __name__ == "__main__":
    main()
