"""Step two (SPEC §9) on this machine: CPU seconds, memory, iterations (docs/performance.md).

    python benchmarks/bench_probability.py budget            # VdP η=0.02 and dubins η=0.05
    python benchmarks/bench_probability.py budget --method bucket
    python benchmarks/bench_probability.py sim               # VdP: frequency against the bound
    python benchmarks/bench_probability.py sim --example dubins --eta 0.05
    python benchmarks/bench_probability.py sweep             # spiral: η sweep of the bound

Times are CPU seconds of this process (``time.process_time``): the machine is shared. Memory
of step two alone is the peak of numpy's allocations during it (``tracemalloc``, which numpy
reports to), beside the process's peak resident size.
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from satsynth import load                                          # noqa: E402
from satsynth.synthesis import pipeline                            # noqa: E402
from satsynth.synthesis.reach_check import reach_frequency, start_states   # noqa: E402

EX = Path(__file__).resolve().parents[1] / "examples"


def step_one(name, eta):
    s = load(EX / f"{name}.toml")
    if eta:
        s = s.with_eta([eta])
    return s, pipeline.run(s, extras=False)


def step_two(s, r, method="sort", tolerance=1e-6):
    tracemalloc.start()
    c = time.process_time()
    pr = pipeline.step_two(r, s.noise_model, tolerance=tolerance, method=method)
    cpu = time.process_time() - c
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return pr, cpu, peak


def budget(args):
    rows = []
    for name, eta in (("vanderpol", 0.02), ("dubins", 0.05)):
        s, r = step_one(name, eta)
        for m in args.method:
            pr, cpu, peak = step_two(s, r, m)
            st = pr.stats
            rows.append((name, eta, r.abstraction.n_cells, r.abstraction.n_inputs,
                         r.abstraction.f_over.n_edges(), st["band_pairs"],
                         st["band_fo_successors"], st["variable_edges"], m, pr.iterations,
                         f"{pr.residual:.1e}", f"{pr.cpu_times['bounds']:.2f}",
                         f"{pr.cpu_times['iterate']:.2f}",
                         f"{1000 * st['cpu_per_iteration']:.1f}", f"{cpu:.2f}", f"{peak:.0f}",
                         f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f}"))
            print(rows[-1], flush=True)
    head = ("example", "eta", "cells", "inputs", "Fo successors", "band pairs",
            "band Fo successors", "variable edges", "method", "iterations", "residual",
            "bounds CPU s", "iterate CPU s", "ms/iteration", "step two CPU s",
            "step two peak MB", "process peak MB")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for row in rows:
        print("| " + " | ".join(str(v) for v in row) + " |")


def sim(args):
    s, r = step_one(args.example, args.eta)
    pr, cpu, _ = step_two(s, r)
    x0 = start_states(s, pr.v_lower, args.states, np.random.default_rng(0))
    c = time.process_time()
    chk = reach_frequency(s, r.controller, r.sets["w_under"], pr.v_lower, x0,
                          runs=args.runs, horizon=args.horizon)
    print(f"{args.example} eta {args.eta}: step two {cpu:.1f} s CPU; simulation "
          f"{time.process_time() - c:.1f} s CPU")
    print(chk.summary())
    v, f = chk.v, chk.frequency
    for lo, hi in ((0, 0.01), (0.01, 0.5), (0.5, 0.99), (0.99, 1)):
        m = (v > lo) & (v <= hi)
        if m.any():
            print(f"  V in ({lo}, {hi}]: {m.sum()} states, mean V {v[m].mean():.4f}, "
                  f"mean frequency {f[m].mean():.4f}, below V-3σ {int(chk.below[m].sum())}")


def sweep(args):
    rng = np.random.default_rng(11)
    pts = rng.uniform(-1.5, 1.5, size=(args.states, 2))
    print("| η | cells | noise box in cells | W̲ cells | band cells | iterations | step two CPU s "
          "| median V (band) | q90 V (band) | points with 0<V<1 | mean V there | mean frequency there "
          "| mean gap | below V−3σ |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for eta in args.etas:
        s, r = step_one(args.example, eta)
        pr, cpu, _ = step_two(s, r)
        summ = r.summary()["probability"]
        ids = s.grid.cell_of(pts)
        v = pr.v_lower[ids]
        keep = (v > 0) & (v < 1)
        chk = reach_frequency(s, r.controller, r.sets["w_under"], pr.v_lower, pts[keep],
                              runs=args.runs, horizon=args.horizon, seed=1)
        gap = chk.frequency - chk.v
        print(f"| {eta} | {r.abstraction.n_cells} | {summ['noise_width_in_cells'][0]:g} "
              f"| {int(r.sets['w_under'].sum())} | {summ['band_cells']} | {pr.iterations} "
              f"| {cpu:.2f} | {summ['quantiles_band']['q50']:.4f} "
              f"| {summ['quantiles_band']['q90']:.4f} | {int(keep.sum())} | {chk.v.mean():.4f} "
              f"| {chk.frequency.mean():.4f} | {gap.mean():.4f} | {int(chk.below.sum())} |",
              flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("budget")
    b.add_argument("--method", nargs="+", default=["sort", "bucket"])
    v = sub.add_parser("sim")
    v.add_argument("--example", default="vanderpol")
    v.add_argument("--eta", type=float, default=0.02)
    v.add_argument("--states", type=int, default=300)
    v.add_argument("--runs", type=int, default=200)
    v.add_argument("--horizon", type=int, default=2000)
    w = sub.add_parser("sweep")
    w.add_argument("--example", default="spiral")
    w.add_argument("--etas", type=float, nargs="+", default=[0.05, 0.04, 0.025, 0.02, 0.0125, 0.01])
    w.add_argument("--states", type=int, default=400)
    w.add_argument("--runs", type=int, default=200)
    w.add_argument("--horizon", type=int, default=1000)
    args = p.parse_args()
    {"budget": budget, "sim": sim, "sweep": sweep}[args.cmd](args)


if __name__ == "__main__":
    main()
