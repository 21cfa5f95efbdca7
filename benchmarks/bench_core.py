"""Core pipeline benchmark: abstraction + W̄ + warm-started W̲ (+ controller, L̄) per example.

"total" is abstraction + W̄ + W̲ (the issue's figure); times are CPU seconds unless --clock wall.

Each row runs `satsynth run` in its own process (so peak memory is per row) and reads its
summary.json. Usage:

    python benchmarks/bench_core.py                      # the issue's rows
    python benchmarks/bench_core.py vanderpol:0.02 dubins:0.05 --backend explicit
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ["vanderpol:0.05", "vanderpol:0.02", "dubins:0.1", "dubins-paper:0.1", "dubins:0.05",
           "dubins:0.04", "robot:0.1", "robot:0.05", "robot:0.025", "robot:0.0125"]


def run_row(example: str, eta: str, backend: str, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "satsynth.cli", "run", str(ROOT / "examples" / f"{example}.toml"),
               "--eta", eta, "--backend", backend, "--out", d, "--quiet"]
        t0 = time.perf_counter()
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"example": example, "eta": eta, "error": f"timeout {timeout:.0f}s"}
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            return {"example": example, "eta": eta, "error": p.stderr.strip()[-200:]}
        s = json.loads((Path(d) / "summary.json").read_text())
        s["wall"] = wall
        s["example"], s["eta_arg"] = example, eta
        return s


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rows", nargs="*", default=DEFAULT, help="EXAMPLE:ETA")
    ap.add_argument("--backend", default="explicit")
    ap.add_argument("--timeout", type=float, default=1800)
    ap.add_argument("--json", help="also write the rows as JSON")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="CPU seconds of the run (default; robust on a shared machine) or wall")
    args = ap.parse_args()
    head = ("example", "eta", "cells", "U", "Fo succ", "abstr s", "W_over s", "W_under s",
            "ctrl s", "total s", "peak MB", "|W_under|", "|W_over|", "ratio", "outer W_u")
    print(f"times: {args.clock} seconds")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    rows = []
    for r in args.rows:
        ex, eta = r.split(":")
        s = run_row(ex, eta, args.backend, args.timeout)
        rows.append(s)
        if "error" in s:
            print(f"{ex} | {eta} | error: {s['error']}")
            continue
        t = s["cpu_times"] if args.clock == "cpu" else s["times"]
        core = t["abstraction"] + t["w_over"] + t["w_under"]
        ratio = f"{100 * s['ratio']:.1f}%" if s["ratio"] is not None else "n/a"
        print(" | ".join(str(v) for v in (
            ex, eta, s["cells"], s["inputs"], s["abstraction"]["fo_successor_cells"],
            f"{t['abstraction']:.2f}", f"{t['w_over']:.2f}", f"{t['w_under']:.2f}",
            f"{t['controller']:.2f}", f"{core:.2f}", f"{s['peak_memory_mb']:.0f}",
            s["w_under"], s["w_over"], ratio, s["iterations"]["w_under"]["outer"])), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
