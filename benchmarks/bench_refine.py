"""Issue 21's goals: refinement against uniform grids, in CPU seconds and peak memory.

    python benchmarks/bench_refine.py [--quick] [--rounds K] [--band B]

Each configuration runs in a fresh child process (fork), so that its peak resident memory is
its own; times are the child's CPU seconds (process_time), whole run (abstraction, every
round's fixed points). Rows: uniform η = 0.02, refined from 0.02 (K rounds), uniform η = 0.01,
for Van der Pol (explicit backend). Ratios are λ(W̲)/λ(W̄) by volume. ``--quick`` uses η = 0.05
on the robot instead (seconds, for a smoke test).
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


def _child(conn, spec, eta, rounds, band):
    from satsynth.abstraction.finite import load
    from satsynth.synthesis import pipeline
    from satsynth.synthesis.refine import refine_run
    s = load(ROOT / "examples" / spec).with_eta([eta])
    c = time.process_time()
    if rounds is None:
        r = pipeline.run(s, extras=False)
        v = r.summary()["volume"]
        ratio, cells = v["w_under"] / v["w_over"] if v["w_over"] else 0.0, {0: s.grid.size}
    else:
        rr = refine_run(s, rounds, band=band)
        ratio, cells = rr.rounds[-1].ratio or 0.0, rr.partition.counts()
    cpu = time.process_time() - c
    conn.send((cpu, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, ratio, cells))


def measure(spec, eta, rounds=None, band=0):
    """(cpu seconds, peak MB, ratio, cells by level) of one configuration in a child."""
    ctx = mp.get_context("fork")
    a, b = ctx.Pipe()
    p = ctx.Process(target=_child, args=(b, spec, eta, rounds, band))
    p.start()
    out = a.recv()
    p.join()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--band", type=int, default=0)
    args = ap.parse_args()
    spec, base, half = ("robot.toml", "0.1", "0.05") if args.quick else \
        ("vanderpol.toml", "0.02", "0.01")
    rows = [("uniform η = " + base, measure(spec, base)),
            (f"refined from {base}, K = {args.rounds}, band {args.band}",
             measure(spec, base, args.rounds, args.band)),
            ("uniform η = " + half, measure(spec, half))]
    ref_cpu, ref_mb = rows[0][1][0], rows[0][1][1]
    print(f"{spec}: CPU s, peak MB, ratio λ(W̲)/λ(W̄), × the uniform {base} run")
    print("| run | cells by level | CPU s | × | peak MB | × | ratio |")
    print("|---|---|---|---|---|---|---|")
    for name, (cpu, mb, ratio, cells) in rows:
        lv = " ".join(f"L{k}: {v:,}" for k, v in sorted(cells.items()))
        print(f"| {name} | {lv} | {cpu:.1f} | {cpu / ref_cpu:.2f} | {mb:.0f} | "
              f"{mb / ref_mb:.2f} | {100 * ratio:.2f} % |")


if __name__ == "__main__":
    main()
