"""Issue 21's goals: refinement against uniform grids, in CPU seconds and peak memory.

    python benchmarks/bench_refine.py [--only vanderpol,dubins,robot-reach-avoid]
                                      [--rounds K] [--band B] [--no-half] [--quick]

Each configuration runs in a fresh child process (fork), so that its peak resident memory is
its own; times are the child's CPU seconds (process_time), whole run (abstraction, every
round's fixed points, the last round's controller), explicit backend, no z3 face decider (the
same on both sides). Per spec three rows: uniform at the base η, refined from the base η (K
rounds), uniform at η/2 (``--no-half`` leaves that one out). λ(W̲) and λ(W̄) are **volumes** in
the region's units and the ratio is theirs, never a cell count's.

* Van der Pol, base η = 0.02 (goals: ratio ≥ 85 % within 2.5× the uniform time and 2× its
  memory; uniform η = 0.01's ratio within 4×);
* Dubins, base η = 0.1 (goal: uniform η = 0.05's ratio at ≤ 1/3 of its time);
* robot with the reach-avoid automaton of the parity issue (``robot-reach-avoid.toml``), the
  product refined per partition cell
  (:func:`~satsynth.synthesis.refine_product.refine_product_run`);
  its rows also count the split cells on a label boundary (a cell whose closure meets a
  proposition's set without lying inside it, on the grid of the cell's level) and elsewhere.

``--quick`` runs the robot (η = 0.2) instead, for a smoke test.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: spec → (base η, η/2, default rounds)
SPECS = {"vanderpol": ("0.02", "0.01", 1), "dubins": ("0.1", "0.05", 1),
         "robot-reach-avoid": ("0.1", "0.05", 1), "robot": ("0.2", "0.1", 2)}


def label_splits(system, partition) -> dict[int, dict]:
    """Per level l below the finest, over the valid level-l cells the run reached (the level-l
    ancestors of its cells): how many were split; per proposition p, how many of the cells on
    p's boundary (p may be true and may be false there: SPEC §11 "Labels" on the level-l grid)
    there are and how many were split; and how many split cells lie on no boundary, and of
    those how many share a face or a corner with a boundary cell."""
    import numpy as np
    from satsynth.abstraction.labels import Labels
    p, out = partition, {}
    props = system.omega.label_map()
    for lv in range(p.depth):
        g = p.grid(lv)
        deep = p.level >= lv
        shift = (p.level[deep].astype(np.int64) - lv)[:, None] * np.asarray(p.dims, np.int64)
        anc = g.flat(p.index[deep] >> shift)
        reached = np.zeros(g.size, dtype=bool)
        reached[anc] = True
        reached &= level_valid(system, p, lv)
        split = np.zeros(g.size, dtype=bool)
        split[anc[p.level[deep] > lv]] = True
        lab = Labels.from_boxes(g, np.ones(g.size, dtype=bool), props)
        edge = {k: lab.may_true[k] & lab.may_false[k] & reached for k in sorted(props)}
        anywhere = np.logical_or.reduce(list(edge.values()))
        near = g.to_grid(anywhere).copy()
        for d in range(g.dim):           # one layer of neighbours (faces and corners)
            for sh in (1, -1):
                moved = np.roll(g.to_grid(near), sh, axis=d)
                if not g.periodic[d]:
                    moved[(slice(None),) * d + ((0 if sh == 1 else -1),)] = False
                near = near | moved
        off = split & ~anywhere
        out[lv] = {"split": int(split.sum()),
                   "edges": {k: (int(e.sum()), int((e & split).sum())) for k, e in edge.items()},
                   "elsewhere": int(off.sum()),
                   "next_to_edge": int((off & g.from_grid(near)).sum())}
    return out


def level_valid(system, partition, level):
    """The state cells of the level-``level`` grid (SPEC §2)."""
    from satsynth.abstraction.refine import level_system
    return level_system(system, partition, level).valid_mask()


def _child(conn, spec, eta, rounds, band):
    from satsynth.abstraction.finite import load
    from satsynth.errors import SpecError
    from satsynth.synthesis import pipeline
    from satsynth.synthesis.refine import refine_run
    from satsynth.synthesis.refine_product import refine_product_run
    s = load(ROOT / "examples" / f"{spec}.toml").with_eta([eta])
    c = time.process_time()
    extra = None
    try:
        if rounds is None:
            r = pipeline.run(s, extras=False)
            v, cells = r.summary()["volume"], {0: s.grid.size}
        else:
            loop = refine_run if s.omega is None else refine_product_run
            rr = loop(s, rounds, band=band)
            v, cells = rr.summary()["volume"], rr.partition.counts()
    except SpecError as e:
        conn.send(("refused", str(e)))
        return
    cpu = time.process_time() - c
    if rounds is not None and s.omega is not None:     # (not timed)
        extra = label_splits(s, rr.partition)
    conn.send((cpu, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
               v["w_under"], v["w_over"], cells, extra))


def measure(spec, eta, rounds=None, band=0):
    """(cpu seconds, peak MB, λ(W̲), λ(W̄), cells by level) of one configuration in a child,
    or ("refused", message)."""
    ctx = mp.get_context("fork")
    a, b = ctx.Pipe()
    p = ctx.Process(target=_child, args=(b, spec, eta, rounds, band))
    p.start()
    out = a.recv()
    p.join()
    return out


def table(spec: str, rounds: int, band: int, half: bool) -> None:
    """Measure and print the rows of one spec."""
    base, eta2, _ = SPECS[spec]
    rows = [(f"uniform η = {base}", measure(spec, base)),
            (f"refined from {base}, K = {rounds}, band {band}",
             measure(spec, base, rounds, band))]
    if half:
        rows.append((f"uniform η = {eta2}", measure(spec, eta2)))
    print(f"\n{spec}: CPU s, peak MB, volumes λ(W̲), λ(W̄) and their ratio; × the uniform "
          f"{base} run")
    print("| run | cells by level | CPU s | × | peak MB | × | λ(W̲) | λ(W̄) | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    ref = rows[0][1]
    notes = []
    for name, got in rows:
        if got[0] == "refused":
            print(f"| {name} | refused: {got[1]} | | | | | | | |")
            continue
        cpu, mb, wu, wo, cells, extra = got
        for lv, d in sorted((extra or {}).items()):
            edges = "; ".join(f"{e[1]:,} of the {e[0]:,} cells on {k}'s boundary"
                              for k, e in d["edges"].items())
            notes.append(f"{name}: level {lv}: {d['split']:,} cells split: {edges}; "
                         f"{d['elsewhere']:,} on no label boundary, {d['next_to_edge']:,} of "
                         f"them next to one")
        lv = " ".join(f"L{k}: {v:,}" for k, v in sorted(cells.items()))
        x_cpu = f"{cpu / ref[0]:.2f}" if ref[0] != "refused" else "—"
        x_mb = f"{mb / ref[1]:.2f}" if ref[0] != "refused" else "—"
        ratio = f"{100 * wu / wo:.2f} %" if wo else "—"
        print(f"| {name} | {lv} | {cpu:.1f} | {x_cpu} | {mb:.0f} | {x_mb} | {wu:.4f} | "
              f"{wo:.4f} | {ratio} |", flush=True)
    for line in notes:
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default="vanderpol,dubins,robot-reach-avoid")
    ap.add_argument("--rounds", type=int)
    ap.add_argument("--band", type=int, default=0)
    ap.add_argument("--no-half", action="store_true")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    specs = ["robot"] if args.quick else args.only.split(",")
    for spec in specs:
        if spec not in SPECS:
            ap.error(f"--only: {spec!r} is not one of {sorted(SPECS)}")
        rounds = args.rounds if args.rounds is not None else SPECS[spec][2]
        table(spec, rounds, args.band, not args.no_half)


if __name__ == "__main__":
    main()
