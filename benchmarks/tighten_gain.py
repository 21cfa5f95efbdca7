"""What z3 tightening buys (issues 4 and 11): λ(W̲)/λ(W̄) and |W̲| for several Φ, against a
tie-exact ceiling.

    python benchmarks/tighten_gain.py [--only vdp|dubins] [--limit N] [--steps S] [--jobs N]

Rows, for VdP at η = 0.02 and dubins at η = 0.1:

* natural, centred, natural∩centred — one or two enclosure methods (faces decided exactly)
* default, float faces — natural ∩ centred ∩ mixed-monotone with every face near a grid line
  left to the float rule: the abstraction before issue 11 (its Fu already per point)
* default — what ``satsynth run`` builds: faces decided exactly (SPEC §3)
* z3-tightened — the default Φ, each face shrunk by certified bisection on the cells of the
  region R (below); every shrunk bound is an unsat proof; faces decided exactly
* tie-exact hull (UNSOUND) — the ceiling: the hull of f over a lattice of points per cell,
  evaluated in exact rationals, its faces decided on its exact extremes
  (``benchmarks/_hull.py``, ExactHull)
* float hull (UNSOUND) — the ceiling as measured before issue 11: the same lattice in floats,
  faces by the float rule — it carries the rounding the abstraction had, so it was wrong in the
  same places

Tightening every cell is too slow for these grids, so it is done on R = the cells whose successor
sets (Fo, Fu, sink flags, any input) differ between the default and the tie-exact hull. On any
other cell a tightened Φ lies between the hull and the default box (hull ⊆ f(cell) ⊆ tightened ⊆
default), and successor boxes are monotone in Φ, so its successors cannot change. If R has more
than ``--limit`` cells, a seeded sample of R is tightened and the row says so. A further row
tightens a seeded sample of cells (``--vdp-sample``, ``--dubins-sample``) to show the cost and
the width gain where the region is small or empty.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _hull import ExactHull, hull_phi                       # noqa: E402
from satsynth.abstraction import abstract, load, phi        # noqa: E402
from satsynth.synthesis.pipeline import synthesize          # noqa: E402
from satsynth.verify.tighten import tightened_phi           # noqa: E402


def log(*a):
    print(*a, file=sys.stderr, flush=True)


def measure(label, a):
    t = time.perf_counter()
    r = synthesize(a, extras=False)
    s = r.summary()
    log(f"  {label}: |W_under| {s['w_under']}, |W_over| {s['w_over']}, synthesis "
        f"{time.perf_counter() - t:.1f} s")
    return {"label": label, "w_under": s["w_under"], "w_over": s["w_over"],
            "ratio": s["ratio"], "abstraction_s": a.info.get("seconds", 0.0),
            "faces": a.info.get("faces")}


def successor_diff(a, b):
    """Valid cells whose Fo / Fu boxes or sink flags differ between two abstractions."""
    U = a.n_inputs
    diff = np.zeros(a.n_cells * U, dtype=bool)
    for ra, rb in ((a.f_over, b.f_over), (a.f_under, b.f_under)):
        for x, y in ((ra.lo, rb.lo), (ra.hi, rb.hi)):
            diff |= (np.asarray(x) != np.asarray(y)).any(axis=1)
        diff |= np.asarray(ra.sink) != np.asarray(rb.sink)
    # (two empty boxes stored with different bounds count as different: R only grows)
    cells = np.unique(np.flatnonzero(diff) // U)
    return cells[a.valid[cells]]


def run(name, system, hull_points, limit, steps, jobs, timeout, seed, sample_cells=0):
    log(f"{name}: {int(system.valid_mask().sum())} cells, {len(system.inputs)} inputs")
    rows, abstr = [], {}
    for label, kw in (("natural", dict(methods=("natural",))),
                      ("centred", dict(methods=("centred",))),
                      ("natural∩centred", dict(methods=("natural", "centred"))),
                      ("default (∩ monotone), float faces (before issue 11)",
                       dict(phi_override=lambda k, ids, lo, hi: (*phi(system, k, lo, hi), {}))),
                      ("default (∩ monotone), faces decided exactly", {})):
        abstr[label] = a = abstract(system, **kw)
        rows.append(measure(label, a))
    hull = abstract(system, phi_override=ExactHull(system, per_dim=hull_points))
    hull_row = measure(f"tie-exact hull of {hull_points}^{system.dim} points (UNSOUND ceiling)",
                       hull)
    fhull = abstract(system, phi_override=lambda k, ids, lo, hi: (
        *hull_phi(system, per_dim=hull_points)(k, ids, lo, hi), {}))
    fhull_row = measure(f"float hull of {hull_points}^{system.dim} points, float faces "
                        "(UNSOUND; the ceiling before issue 11)", fhull)
    default = abstr["default (∩ monotone), faces decided exactly"]
    region = successor_diff(default, hull)
    n_region = len(region)
    if n_region > limit:
        rng = np.random.default_rng(seed)
        cells = np.sort(rng.choice(region, size=limit, replace=False))
        what = f"seeded sample of {limit} of the {n_region} region cells"
    else:
        cells = region
        what = f"all {n_region} region cells"
    log(f"  region R: {n_region} cells; tightening {what}, {steps} bisection steps per face")
    stats = []
    if len(cells):
        ov = tightened_phi(system, cells=cells, steps=steps, jobs=jobs, timeout=timeout,
                           seed=seed)
        tight, row = _tightened_row(system, ov, f"z3-tightened ({what})")
        rows.append(row)
        stats.append(_tightening_stats(system, ov, default, tight, fhull,
                                       f"region R ({n_region} cells)"))
    else:
        rows.append(dict(measure("z3-tightened (region R is empty: nothing to tighten)",
                                 default), abstraction_s=0.0))
    if sample_cells:
        ov2 = tightened_phi(system, sample=sample_cells, steps=steps, jobs=jobs,
                            timeout=timeout, seed=seed)
        label = f"seeded sample of {sample_cells} cells (all inputs)"
        log(f"  tightening a {label}")
        tight2, row2 = _tightened_row(system, ov2, f"z3-tightened ({label})")
        rows.append(row2)
        stats.append(_tightening_stats(system, ov2, default, tight2, fhull, label))
    rows += [hull_row, fhull_row]
    return rows, stats


def _tightened_row(system, ov, label):
    t = time.perf_counter()
    tight = abstract(system, phi_override=ov)
    row = measure(label, tight)
    row["abstraction_s"] = time.perf_counter() - t
    return tight, row


def _tightening_stats(system, ov, default, tight, hull, label):
    """How far the tightened faces moved from the default towards the hull (tightened cells)."""
    m = ov.chosen & system.valid_mask()
    wd = (default.phi_hi - default.phi_lo)[m]
    wt = (tight.phi_hi - tight.phi_lo)[m]
    wh = (hull.phi_hi - hull.phi_lo)[m]
    gap = wd - wh
    use = gap > 0
    st = dict(ov.stats)
    st.update(label=label, tightened_cells=int(m.sum()),
              gap_closed=float(np.sum(wd - wt) / np.sum(gap[use])) if use.any() else None,
              gap_default=float(np.mean(gap)) if m.any() else None,
              gap_tight=float(np.mean(wt - wh)) if m.any() else None)
    return st


def table(name, rows, stats):
    out = [f"### {name}", "",
           "| Φ | abstraction s | W̲ cells | W̄ cells | λ(W̲)/λ(W̄) |", "|---|---|---|---|---|"]
    for r in rows:
        ratio = "n/a" if r["ratio"] is None else f"{100 * r['ratio']:.1f} %"
        out.append(f"| {r['label']} | {r['abstraction_s']:.1f} | {r['w_under']} | "
                   f"{r['w_over']} | {ratio} |")
    out.append("")
    for st in stats:
        line = (f"Tightening, {st['label']}: {st['tightened_cells']} cells, {st['pairs']} boxes, "
                f"{st['faces']} faces with a gap over the samples bisected, "
                f"{st['queries']} z3 queries, {st['proofs']} accepted (unsat) steps, "
                f"z3 time {st['z3_seconds']:.0f} s, wall {st['seconds']:.0f} s.")
        if st["gap_default"] is not None:
            line += (f" Per (cell, input, dimension) the mean excess width of Φ over the hull "
                     f"went from {st['gap_default']:.3g} (default) to {st['gap_tight']:.3g} "
                     "(tightened)")
            line += (f": {100 * st['gap_closed']:.1f} % of the summed gap closed."
                     if st["gap_closed"] is not None else ".")
        out += [line, ""]
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("vdp", "dubins"))
    ap.add_argument("--limit", type=int, default=4000, help="max cells to tighten per system")
    ap.add_argument("--dubins-limit", type=int, default=150)
    ap.add_argument("--vdp-sample", type=int, default=0,
                    help="also tighten a seeded sample of this many VdP cells")
    ap.add_argument("--dubins-sample", type=int, default=40,
                    help="also tighten a seeded sample of this many dubins cells")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    ex = ROOT / "examples"
    todo = []
    if args.only in (None, "vdp"):
        todo.append(("Van der Pol, η = 0.02", load(ex / "vanderpol.toml").with_eta([0.02]),
                     9, args.limit, args.vdp_sample))
    if args.only in (None, "dubins"):
        todo.append(("dubins (V = 0.2, periodic heading), η = 0.1",
                     load(ex / "dubins.toml").with_eta([0.1]), 7, args.dubins_limit,
                     args.dubins_sample))
    for name, system, pts, limit, sample in todo:
        rows, st = run(name, system, pts, limit, args.steps, args.jobs, args.timeout, args.seed,
                       sample)
        print(table(name, rows, st), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
