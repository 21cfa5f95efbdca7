"""z3 verification benchmark (issue 4): VdP at η = 0.1 fully verified, per-query times.

    python benchmarks/bench_z3.py [--jobs N] [--dubins-sample K] [--timeout S] [--seed S]

Prints one table row per run: boxes, queries, proved / refuted / unknown, wall time, and z3 time
per query (mean / median / max). Exit 1 if any query was not proved.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import z3                                                   # noqa: E402

from satsynth.abstraction import load                       # noqa: E402
from satsynth.verify.pool import resolve_jobs               # noqa: E402
from satsynth.verify.reach import verify                    # noqa: E402


def row(label, rep):
    t, c = rep.query_times(), rep.query_times(cpu=True)
    return (label, rep.boxes, len(rep.results), rep.proved, rep.refuted, rep.unknown,
            f"{rep.seconds:.1f}", f"{1000 * statistics.fmean(t):.2f}",
            f"{1000 * statistics.median(t):.2f}", f"{1000 * max(t):.1f}",
            f"{1000 * statistics.fmean(c):.2f}", f"{1000 * statistics.median(c):.2f}",
            f"{1000 * max(c):.1f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--dubins-sample", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    ex = ROOT / "examples"
    runs = [
        ("vanderpol eta=0.1, all", load(ex / "vanderpol.toml").with_eta([0.1]), None),
        (f"dubins eta=0.1, sample {args.dubins_sample}", load(ex / "dubins.toml"),
         args.dubins_sample),
        (f"dubins-paper eta=0.1, sample {args.dubins_sample}",
         load(ex / "dubins-paper.toml"), args.dubins_sample),
        ("robot eta=0.1, all", load(ex / "robot.toml"), None),
    ]
    rows, ok = [], True
    for label, system, sample in runs:
        rep = verify(system, sample=sample, seed=args.seed, timeout=args.timeout,
                     jobs=args.jobs)
        rows.append(row(label, rep))
        ok &= rep.all_proved
        if not rep.all_proved:
            print(rep.format(system.state_names), file=sys.stderr)
        print(" | ".join(str(v) for v in rows[-1]), file=sys.stderr, flush=True)
    headers = ("run", "boxes", "queries", "proved", "refuted", "unknown", "wall s",
               "z3 mean ms", "median ms", "max ms", "z3 CPU mean ms", "median ms", "max ms")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"jobs {resolve_jobs(args.jobs)}, z3 {z3.get_version_string()}, "
          f"timeout {args.timeout} s, "
          f"load average at the end {os.getloadavg()[0]:.1f}")
    print("| " + " | ".join(headers) + " |")
    print("|" + "|".join("---" for _ in headers) + "|")
    for r in rows:
        print("| " + " | ".join(str(v) for v in r) + " |")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
