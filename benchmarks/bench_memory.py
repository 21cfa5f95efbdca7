"""Peak memory of whole runs against the up-front estimate (satsynth.synthesis.resources).

Each case is a whole ``satsynth run SPEC --eta E --backend B --out DIR`` (what the guard
refuses by: abstraction, fixed points, controller, worst-case sets, certificate and the files)
in a fresh process (``ru_maxrss`` is a process's peak), and prints the measured
peak resident memory, the estimate and their ratio; the estimate must never be below the
measurement (it is what ``satsynth run`` refuses by). CPU seconds are the child's.

Usage::

    python benchmarks/bench_memory.py            # the default cases (about a minute of CPU)
    python benchmarks/bench_memory.py --quick    # the three smallest
    python benchmarks/bench_memory.py --large    # also VdP at η = 0.01 (10^6 cells, ~100 s CPU)
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASES = [("robot", 0.0125, "explicit"), ("robot", 0.00625, "explicit"),
         ("robot", 0.003125, "explicit"), ("vanderpol", 0.04, "explicit"),
         ("vanderpol", 0.02, "explicit"), ("vanderpol", 0.0125, "explicit"),
         ("dubins", 0.1, "explicit"), ("dubins", 0.07, "explicit"), ("dubins", 0.05, "explicit"),
         ("robot", 0.00625, "bdd"), ("dubins", 0.1, "bdd"), ("vanderpol", 0.05, "bdd"),
         ("robot", 0.05, "sat"), ("robot", 0.025, "sat")]

_CHILD = """
import json, resource, sys, tempfile, time
from satsynth.abstraction import load
from satsynth.cli.main import main
from satsynth.synthesis import resources
ex, eta, backend = sys.argv[1], float(sys.argv[2]), sys.argv[3]
s = load(f"examples/{ex}.toml").with_eta([eta])
c = time.process_time()
with tempfile.TemporaryDirectory() as d:
    rc = main(["run", f"examples/{ex}.toml", "--eta", str(eta), "--backend", backend,
               "--out", d + "/run", "-q"])
if rc != 0:
    sys.exit(f"satsynth run exited {rc}")
print(json.dumps({"cells": s.grid.size, "inputs": len(s.inputs),
                  "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "estimate": resources.estimate_system(s, [backend]),
                  "cpu": time.process_time() - c}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="only the three smallest cases")
    ap.add_argument("--large", action="store_true", help="also VdP at η = 0.01")
    args = ap.parse_args(argv)
    cases = CASES[:1] + CASES[3:4] + CASES[6:7] if args.quick else list(CASES)
    if args.large:
        cases.append(("vanderpol", 0.01, "explicit"))
    print(f"{'case':28} {'cells':>9} {'peak MB':>8} {'est MB':>8} {'est/peak':>8} {'CPU s':>7}")
    worst = float("inf")
    for ex, eta, backend in cases:
        p = subprocess.run([sys.executable, "-c", _CHILD, ex, str(eta), backend], cwd=ROOT,
                           capture_output=True, text=True, check=True)
        r = json.loads(p.stdout.strip().splitlines()[-1])
        ratio = r["estimate"] / r["peak"]
        worst = min(worst, ratio)
        print(f"{f'{ex} {eta} {backend}':28} {r['cells']:>9,} {r['peak'] / 2**20:>8.0f} "
              f"{r['estimate'] / 2**20:>8.0f} {ratio:>8.2f} {r['cpu']:>7.1f}")
    print(f"smallest estimate/peak: {worst:.2f} (must be >= 1)")
    return 0 if worst >= 1 else 1


if __name__ == "__main__":
    sys.exit(main())
