"""SAT backend beside the explicit one: robot η = 0.1 … 0.0125 and Van der Pol at η = 0.05.

    python benchmarks/bench_sat.py                      # robot 0.1, 0.05, 0.025 and VdP 0.05
    python benchmarks/bench_sat.py --robot 0.1 0.05 0.025 0.0125 --vdp 0.05
    python benchmarks/bench_sat.py --robot 0.025 --no-vdp

Each row: abstraction time, explicit pipeline time, SAT pipeline time (wall and CPU), whether
every set and the controller agree, SAT calls (solve + lifting + expansion trials), cubes
enumerated (of which target cubes: covers of predecessor targets and their complements),
semi-naive steps taken / checked, relation
circuit size (AND gates, CNF variables/clauses), largest solver, compactions. The pipeline is
the full one (W̄, W̲ warm-started, controller, L̄, worst-case Büchi, almost-sure and worst-case
reach) on both backends.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from satsynth.abstraction import abstract  # noqa: E402
from satsynth.synthesis.pipeline import synthesize  # noqa: E402
from satsynth.abstraction import load  # noqa: E402


def row(name, system, explicit=True):
    t = time.perf_counter()
    a = abstract(system)
    t_abs = time.perf_counter() - t
    out = {"name": name, "cells": int(a.valid.sum()), "abstraction_s": t_abs}
    if explicit:
        t = time.perf_counter()
        ref = synthesize(a, "explicit")
        out["explicit_s"] = time.perf_counter() - t
    t, c = time.perf_counter(), time.process_time()
    r = synthesize(a, "sat")
    out["sat_s"], out["sat_cpu_s"] = time.perf_counter() - t, time.process_time() - c
    st = r.stats
    if explicit:
        same = all(np.array_equal(ref.sets[k], r.sets[k]) for k in ref.sets)
        same &= np.array_equal(ref.controller.table, r.controller.table)
        out["agree"] = "yes" if same else "NO"
    else:
        out["agree"] = "-"
    out["w_under"], out["w_over"] = int(r.sets["w_under"].sum()), int(r.sets["w_over"].sum())
    out["sat_calls"] = st["sat_calls"] + st["lift_calls"]
    out["cubes"] = st["cubes"]
    out["target_cubes"] = st.get("cover_cubes", "-")
    out["seminaive"] = f'{st.get("seminaive", 0)}/{st.get("seminaive_checks", 0)}'

    rel = st["relation"]       # the relation circuits exist only where a run needed them
    out["rel_gates"] = rel.get("aig_gates", "-")
    out["rel_cnf"] = f'{rel["cnf_vars"]}/{rel["cnf_clauses"]}' if rel.get("built") else "-"
    out["max_solver_vars"] = max(v["vars"] for v in st["solvers"].values())
    out["compactions"] = st["compactions"]
    out["aig_nodes"] = st["aig_nodes"]
    ops = sorted(st["operators"].items(), key=lambda kv: -kv[1]["seconds"])
    out["top_ops"] = ", ".join(f'{k} {v["seconds"]:.1f}s' for k, v in ops[:3])
    return out


COLS = ["name", "cells", "abstraction_s", "explicit_s", "sat_s", "sat_cpu_s", "agree", "w_under",
        "w_over", "sat_calls", "cubes", "target_cubes", "seminaive", "rel_gates", "rel_cnf", "max_solver_vars", "compactions",
        "aig_nodes", "top_ops"]


def fmt(v):
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", type=float, nargs="*", default=[0.1, 0.05, 0.025])
    p.add_argument("--vdp", type=float, nargs="*", default=[0.05])
    p.add_argument("--no-vdp", action="store_true")
    p.add_argument("--no-explicit", action="store_true", help="skip the explicit runs")
    args = p.parse_args(argv)
    rows = []
    robot = load(ROOT / "examples" / "robot.toml")
    jobs = [(f"robot eta={e}", robot.with_eta([e])) for e in args.robot]
    if not args.no_vdp:
        vdp = load(ROOT / "examples" / "vanderpol.toml")
        jobs += [(f"vdp eta={e}", vdp.with_eta([e])) for e in args.vdp]
    for name, system in jobs:
        r = row(name, system, explicit=not args.no_explicit)
        rows.append(r)
        print(" | ".join(f"{c}={fmt(r.get(c, '-'))}" for c in COLS), flush=True)
    print()
    print("| " + " | ".join(COLS) + " |")
    print("|" + "---|" * len(COLS))
    for r in rows:
        print("| " + " | ".join(fmt(r.get(c, "-")) for c in COLS) + " |")


if __name__ == "__main__":
    main()
