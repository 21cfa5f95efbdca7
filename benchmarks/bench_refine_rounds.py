"""Issue 21: where a refined run's round-1 *abstraction* goes (not its solve), CPU seconds.

    python benchmarks/bench_refine_rounds.py [SPEC] [ETA] [--repeat R]

Builds round 0 as the loop does (the base abstraction, W̄ and W̲ on it: ``Solver.bounds``), splits
``W̄ ∖ W̲`` (band 0), then times ``partition_abstraction`` of the split partition — Φ and the
level boxes of the new cells, the fine boxes, the level relations — with the CPU seconds
(``process_time``) of its main steps. Explicit backend, no z3 face decider (as
``bench_refine.py``). Default: dubins at η = 0.1.
"""
from __future__ import annotations

import argparse
import functools
import importlib
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: (module, function) timed inside the round-1 abstraction
STEPS = (("satsynth.abstraction.refine", "level_results"),
         ("satsynth.abstraction.refine", "cells_phi"),
         ("satsynth.abstraction.refine", "pair_successors"),
         ("satsynth.abstraction.refine", "_level_box_arrays"),
         ("satsynth.abstraction.fine_faces", "successors"),
         ("satsynth.abstraction.refine", "level_boxes"),
         ("satsynth.abstraction.refine", "check_fu_in_fo"))


def _timed(acc: dict):
    for mod_name, name in STEPS:
        mod = importlib.import_module(mod_name)
        f = getattr(mod, name, None)
        if f is None:
            continue
        key = f"{mod_name.rsplit('.', 1)[1]}.{name}"

        @functools.wraps(f)
        def g(*a, _f=f, _key=key, **k):
            c = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                acc[_key] = acc.get(_key, 0.0) + time.process_time() - c
        setattr(mod, name, g)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("spec", nargs="?", default="dubins")
    ap.add_argument("eta", nargs="?", default="0.1")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    from satsynth.abstraction.finite import load
    from satsynth.abstraction.refine import LevelCache, partition_abstraction
    from satsynth.model.partition import Partition
    from satsynth.synthesis.refine import Solver
    s = load(ROOT / "examples" / f"{args.spec}.toml").with_eta([args.eta])
    part = Partition.uniform(s.grid)
    cache = LevelCache(s)
    c = time.process_time()
    a0 = partition_abstraction(s, part, cache)
    base = time.process_time() - c
    _, _, undecided = Solver(s).bounds(a0, part)
    part1, _ = part.split(part.neighbours(undecided, 0) & a0.valid)
    print(f"{args.spec} η = {args.eta}: base abstraction {base:.3f} s CPU; round 1 "
          f"{part1.counts()}")
    acc: dict = {}
    _timed(acc)
    for _ in range(args.repeat):
        fresh = LevelCache(s)
        partition_abstraction(s, part, fresh)      # level 0 seeded, as in the loop
        acc.clear()
        c = time.process_time()
        partition_abstraction(s, part1, fresh)
        total = time.process_time() - c
        steps = "  ".join(f"{k} {v:.3f}" for k, v in sorted(acc.items(), key=lambda kv: -kv[1]))
        print(f"round-1 abstraction {total:.3f} s CPU:  {steps}", flush=True)

if __name__ == "__main__":
    main()
