"""`satsynth check` benchmarks (issue 14): the budgets and the Dask throughput.

    python benchmarks/bench_check.py budgets            # robot η=0.05 whole; VdP η=0.02 SAT/numpy
    python benchmarks/bench_check.py throughput [--pairs K] [--eta E]   # z3 on VdP: Dask 1/2, pool

`budgets` runs `check` in-process (z3 inline for robot; VdP with z3 off) on the run's certificate
and on a mutant (one rank lowered), printing CPU seconds (this process; the machine is shared)
and wall. `throughput` proves the Φ faces of a seeded sample of K used pairs of VdP's
certificate with a Dask LocalCluster of 1 and 2 workers and with the process pool of 2, and
prints queries/s, the z3 CPU per query and the overhead against the pool.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np                                          # noqa: E402

from satsynth.abstraction import load                       # noqa: E402
from satsynth.abstraction.core import abstract              # noqa: E402
from satsynth.synthesis import pipeline                     # noqa: E402
from satsynth.verify.check import check                     # noqa: E402
from satsynth.verify.check_boxes import phi_tasks           # noqa: E402
from satsynth.verify.runners import DaskRunner, PoolRunner  # noqa: E402


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def budgets(args):
    rows = []
    for name, eta, z3 in (("robot", 0.05, True), ("vanderpol", 0.02, False)):
        s = load(ROOT / "examples" / f"{name}.toml").with_eta([eta])
        r = pipeline.run(s, extras=False)
        c = r.certificate
        A = c.allowed_inputs(len(s.inputs))
        rep, wall, cpu = timed(lambda: check(s, c.w_under, A, c.rank, z3=z3))
        rows.append((name, eta, "certificate", "z3 inline" if z3 else "SAT+numpy (no z3)",
                     "certified" if rep.certified or (not z3 and not rep.refuted) else "?",
                     f"{cpu:.1f}", f"{wall:.1f}", rep.stats.get("sat", {}).get("sat_calls")))
        # a mutant: the rank of the median-ranked cell lowered to 1
        rk = c.rank.astype(np.int64).copy()
        cand = np.flatnonzero(rk >= 3)
        x = int(cand[len(cand) // 2])
        rk[x] = 1
        rep, wall, cpu = timed(lambda: check(s, c.w_under, A, rk, z3=z3))
        f = rep.first_failure
        rows.append((name, eta, f"rank of cell {x} lowered", "z3 inline" if z3 else
                     "SAT+numpy (no z3)", f"refuted: {f.condition} cell {f.failure['cell']}"
                     if rep.refuted else "NOT REFUTED", f"{cpu:.1f}", f"{wall:.1f}",
                     rep.stats.get("sat", {}).get("sat_calls")))
        print(" | ".join(map(str, rows[-2])), "\n" + " | ".join(map(str, rows[-1])),
              file=sys.stderr, flush=True)
    head = ("example", "η", "certificate", "part", "verdict", "CPU s", "wall s", "SAT calls")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(map(str, r)) + " |")


def throughput(args):
    s = load(ROOT / "examples" / "vanderpol.toml").with_eta([args.eta])
    r = pipeline.run(s, extras=False)
    c = r.certificate
    a = abstract(s)
    cells = np.flatnonzero(c.w_under)
    rng = np.random.default_rng(args.seed)
    pick = np.sort(rng.choice(len(cells), size=min(args.pairs, len(cells)), replace=False))
    pairs = cells[pick] * a.n_inputs + c.table[cells[pick]]
    tasks, _ = phi_tasks(s, a, pairs.astype(np.int64), args.timeout)
    n_q = sum(len(t[2]) for t in tasks)
    full = int(c.w_under.sum()) * 2 * s.dim
    rows = []
    for label, make in (("Dask LocalCluster, 1 worker", lambda: DaskRunner(1)),
                        ("Dask LocalCluster, 2 workers", lambda: DaskRunner(2)),
                        ("process pool, 2 processes", lambda: PoolRunner(2))):
        walls = []
        for rep in range(args.repeat):     # the minimum of the repeats (a shared machine)
            runner = make()
            if isinstance(runner, DaskRunner):   # start-up and imports not counted
                runner.client().run(lambda: __import__("satsynth.verify.reach"))
            t0 = time.perf_counter()
            res = runner(s, tasks)
            walls.append(time.perf_counter() - t0)
            runner.close()
        wall = min(walls)
        z3cpu = sum(q.cpu for rs in res for q in rs)
        ok = all(q.ok for rs in res for q in rs)
        rows.append((label, len(tasks), n_q, f"{wall:.1f}", f"{n_q / wall:.0f}",
                     f"{1000 * z3cpu / n_q:.2f}", runner.stats.get("batch", "-"),
                     "all proved" if ok else "NOT all proved",
                     f"{full / (n_q / wall) / 60:.0f} min"))
        print(" | ".join(map(str, rows[-1])), file=sys.stderr, flush=True)
    pool = float(rows[2][3])
    head = ("runner", "boxes", "queries", "wall s", "queries/s", "z3 CPU ms/query", "batch",
            "result", f"extrapolated to all {full} queries")
    print(f"VdP η = {args.eta}: {len(tasks)} of {int(c.w_under.sum())} used pairs (seed "
          f"{args.seed}); load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(map(str, r)) + " |")
    print(f"Dask (2 workers) overhead against the pool: {100 * (float(rows[1][3]) - pool) / pool:+.1f} % "
          "of the pool's wall time")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("budgets", "throughput"))
    ap.add_argument("--pairs", type=int, default=4000)
    ap.add_argument("--eta", type=float, default=0.02)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    (budgets if args.what == "budgets" else throughput)(args)


if __name__ == "__main__":
    main()
