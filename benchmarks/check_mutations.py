"""The four mutations of issue 14 §4 on a large example (default VdP η = 0.02; robot and a small
line system run in tests/test_check.py): each mutant certificate must be refuted, naming the
mutated cell.

    python benchmarks/check_mutations.py [--example vanderpol] [--eta 0.02]

1. one controller entry flipped to an input whose Fo leaves W̲ (only for |U| > 1: VdP is
   autonomous, so there the flip is replaced by removing a successor of the cell from W̲ —
   "W̲ shrunk under C(x)", which breaks closure at that cell);
2. one rank lowered to 1 (a cell whose Fu does not meet B̲);
3. a cell outside W̲ added to W̲ (one whose every input leaves W̲);
4. one Φ face shrunk just inside f's range (z3 on that cell only: a refutation needs no more).

Prints one row per mutation: condition, cell named, expected cell, CPU seconds of the check.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np                                          # noqa: E402

from satsynth.abstraction import load                       # noqa: E402
from satsynth.abstraction.phi import phi                    # noqa: E402
from satsynth.synthesis import pipeline                     # noqa: E402
from satsynth.verify.check import check                     # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--example", default="vanderpol")
    ap.add_argument("--eta", type=float, default=0.02)
    args = ap.parse_args(argv)
    s = load(ROOT / "examples" / f"{args.example}.toml").with_eta([args.eta])
    r = pipeline.run(s, extras=False)
    a, c = r.abstraction, r.certificate
    U = a.n_inputs
    w, rank = c.w_under.copy(), c.rank.astype(np.int64)
    A = c.allowed_inputs(U)
    muts = []
    ids = np.flatnonzero(w)
    mid = ids[len(ids) // 2:]
    if U > 1:
        for x in mid:
            bad = [u for u in range(U) if u != c.table[x] and
                   (a.f_over.sink[x * U + u] or not w[a.f_over.members(x * U + u)].all())]
            if bad:
                A1 = A.copy()
                A1[x] = False
                A1[x, bad[0]] = True
                muts.append(("controller entry flipped", w, A1, rank, None, "closure", int(x)))
                break
    else:
        # a cell y of W̲ removed: the lowest cell whose Fo contains y breaks closure
        y = int(mid[0])
        w1, A1, r1 = w.copy(), A.copy(), rank.copy()
        w1[y], A1[y], r1[y] = False, False, -1
        holders = [int(x) for x in ids if x != y and y in a.f_over.members(x * U + c.table[x])]
        muts.append((f"cell {y} removed from W̲", w1, A1, r1, None, "closure", min(holders)))
    for x in mid:
        if rank[x] >= 3 and not (rank[a.f_under.members(x * U + c.table[x])] == 0).any():
            r2 = rank.copy()
            r2[x] = 1
            muts.append(("rank lowered to 1", w, A, r2, None, "progress", int(x)))
            break
    allw = np.arange(len(w))
    for y in np.flatnonzero(a.valid & ~w):
        if all(a.f_over.sink[y * U + u] or not (w | (allw == y))[a.f_over.members(y * U + u)]
               .all() for u in range(U)):
            w3, A3, r3 = w.copy(), A.copy(), rank.copy()
            w3[y], A3[y, 0], r3[y] = True, True, rank.max() + 1
            muts.append(("cell outside W̲ added", w3, A3, r3, None, "closure", int(y)))
            break
    x4 = int(mid[0])
    u4 = int(c.table[x4])

    def shrunk(k, cells, lo, hi):
        p_lo, p_hi = phi(s, k, lo, hi)
        hit = np.flatnonzero(cells == x4)
        if k == u4 and len(hit):
            p_hi[hit, 0] -= 1e-9 * max(1.0, abs(float(p_hi[hit[0], 0])))
        return p_lo, p_hi
    muts.append(("Φ face shrunk (x1 upper)", w, A, rank, shrunk, "boxes", x4))
    rows = []
    for what, w_, A_, r_, ov, cond, cell in muts:
        t = time.process_time()
        rep = check(s, w_, A_, r_, z3=ov is not None, phi_override=ov,
                    z3_cells=[cell] if ov is not None else None)
        cpu = time.process_time() - t
        f = rep.first_failure
        got = (f.condition, f.failure.get("cell")) if f is not None and rep.refuted else None
        ok = got == (cond, cell)
        rows.append((what, cond, cell, "refuted: %s, cell %s" % got if got else "NOT REFUTED",
                     "ok" if ok else "FAIL", f"{cpu:.1f}"))
        print(" | ".join(map(str, rows[-1])), file=sys.stderr, flush=True)
    print(f"{args.example} η = {args.eta}: |W̲| = {int(w.sum())}")
    head = ("mutation", "expected condition", "expected cell", "verdict", "", "CPU s")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for row in rows:
        print("| " + " | ".join(map(str, row)) + " |")
    return 0 if all(row[4] == "ok" for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
