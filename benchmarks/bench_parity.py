"""ω-regular benchmark (issue 18 item 11): a product run against the Büchi run of the same system,
both in one process, on one backend. Times are CPU seconds (``time.process_time``) per phase.

Rows (``NAME`` below):

* ``robot-explicit`` / ``robot-bdd``: robot η = 0.025, the 3-state patrol automaton
  (examples/robot-patrol.toml) against the Büchi run of examples/robot.toml (goal ≤ 3×);
* ``vdp-explicit``: Van der Pol η = 0.02, ``ltl = "GF b"`` with b = the target box of
  examples/vanderpol.toml (2 states) against the Büchi run (goal ≤ 2×);
* ``robot-sat`` / ``robot-satqe``: robot η = 0.05 with the patrol automaton (reported);
  ``robot-satqe-0.1`` the same at η = 0.1 (sat-qe is the small-case check of the SAT engine).

The ratio compares the same phases on both sides: W̄ + W̲ + controller + L̄ + worst case. The
setup (backend; product: labels and the product algebra) is shown apart: the second backend
built on one abstraction reuses what the first cached on it, so its setup is not comparable.
The Büchi run's ``w_over_tight`` (itself a product run) and the step-one extras are left out.
The abstraction is built once per row and shared. Memory: the process's peak RSS after each
side (the product figure includes the Büchi run before it). Each row runs in its own process::

    python benchmarks/bench_parity.py                      # every row, one at a time
    python benchmarks/bench_parity.py robot-sat --timeout 900
    python benchmarks/bench_parity.py robot-bdd --repeat 5  # least CPU per phase over 5 runs

Below the table, one line per item of issue 18 item 11 says met, missed or reported.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"

#: name -> (Büchi spec, product spec or "vdp-gf", η, backend, goal ratio or None)
ROWS = {
    "robot-explicit": ("robot.toml", "robot-patrol.toml", "0.025", "explicit", 3.0),
    "robot-bdd": ("robot.toml", "robot-patrol.toml", "0.025", "bdd", 3.0),
    "vdp-explicit": ("vanderpol.toml", "vdp-gf", "0.02", "explicit", 2.0),
    "robot-sat": ("robot.toml", "robot-patrol.toml", "0.05", "sat", None),
    "robot-satqe": ("robot.toml", "robot-patrol.toml", "0.05", "sat-qe", None),
    "robot-satqe-0.1": ("robot.toml", "robot-patrol.toml", "0.1", "sat-qe", None),
}
PHASES = ("w_over", "w_under", "controller", "l_over", "worst_case")


def vdp_gf(tmp: Path) -> Path:
    """examples/vanderpol.toml with ``[target]`` replaced by ``[labels] b`` (the same box) and
    ``[spec] ltl = "GF b"``."""
    text = (EX / "vanderpol.toml").read_text()
    head, _, rest = text.partition("[target]")
    box, _, tail = rest.partition("[dynamics]")
    out = tmp / "vanderpol-gf.toml"
    out.write_text(head + "[labels]\nb = {" + ", ".join(
        line.strip() for line in box.strip().splitlines()).replace("] hi", "], hi") + "}\n\n"
        '[spec]\nltl = "GF b"\n\n[dynamics]' + tail)
    return out


def one_row(name: str, repeat: int = 1) -> dict:
    """Run one row in this process (called in a child process by :func:`main`); with
    ``repeat`` > 1 both sides run that many times, alternating, and each phase keeps its least
    CPU time."""
    from satsynth.abstraction.finite import load
    from satsynth.synthesis.pipeline import (build_abstraction, peak_memory_mb, synthesize,
                                             synthesize_omega)

    buchi_file, prod_file, eta, backend, goal = ROWS[name]
    with tempfile.TemporaryDirectory() as d:
        pf = vdp_gf(Path(d)) if prod_file == "vdp-gf" else EX / prod_file
        sb = load(EX / buchi_file).with_eta([eta])
        sp = load(pf).with_eta([eta])
    c0 = time.process_time()
    a, _ = build_abstraction(sb)
    t_abs = time.process_time() - c0
    # the product spec has the same grid, dynamics and noise: one abstraction serves both
    if not (sp.region == sb.region and sp.eta == sb.eta and sp.obstacles == sb.obstacles):
        raise SystemExit(f"{name}: the two specs differ in their grid")
    runs_b, runs_p = [synthesize(a, backend=backend, extras=False)], []
    mem_b = peak_memory_mb()
    runs_p.append(synthesize_omega(a, sp.omega, backend=backend))
    mem_p = peak_memory_mb()
    for _ in range(repeat - 1):   # alternating, so that the load hits both sides alike
        runs_b.append(synthesize(a, backend=backend, extras=False))
        runs_p.append(synthesize_omega(a, sp.omega, backend=backend))
    rb, rp = runs_b[0], runs_p[0]

    def side(runs, setup):
        """Per phase the least CPU time over the repeats (the least disturbed by the load)."""
        ph = {k: min(r.cpu_times.get(k, 0.0) for r in runs) for k in PHASES + setup}
        return ph, sum(ph[k] for k in PHASES)

    pb, tb = side(runs_b, ("backend_setup",))
    pp, tp = side(runs_p, ("backend_setup", "labels", "product_setup"))
    aut = sp.omega.automaton
    return {"row": name, "backend": backend, "eta": eta, "cells": int(a.valid.sum()),
            "q": int(aut.n_states), "product_states": int(aut.n_states * a.valid.sum()),
            "abstraction_cpu": t_abs, "buchi": pb, "buchi_total": tb, "product": pp,
            "product_total": tp, "ratio": tp / tb if tb else float("nan"), "goal": goal,
            "repeat": repeat,
            "mem_buchi_mb": mem_b, "mem_product_mb": mem_p,
            "w_under_cells": [int(rb.sets["w_under"].sum()), int(rp.sets["w_under"].sum())],
            "w_under_product": int(rp.product_sets["w_under_product"].sum()),
            "product_stats": rp.stats.get("product")}


def table(rows: list[dict]) -> str:
    """A markdown table of the rows."""
    head = ("| row | η | cells | product states | Büchi W̄ / W̲ / C / L̄+wc (s) | Büchi total | "
            "product W̄ / W̲ / C / L̄+wc (s) | product total | ratio (goal) | setup B / P (s) | "
            "peak MB B / P |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['row']} | | | | {r['error']} | | | | | | |")
            continue
        b, p = r["buchi"], r["product"]

        def ph(x):
            rest = x["l_over"] + x["worst_case"]
            return f"{x['w_over']:.2f} / {x['w_under']:.2f} / {x['controller']:.2f} / {rest:.2f}"
        goal = f" (≤ {r['goal']:g}×)" if r["goal"] else ""
        tb = sum(b[k] for k in PHASES)
        tp = sum(p[k] for k in PHASES)
        sb = b["backend_setup"]
        sp = p["backend_setup"] + p.get("labels", 0) + p.get("product_setup", 0)
        out.append(f"| {r['row']} | {r['eta']} | {r['cells']} | {r['product_states']} "
                   f"(|Q| = {r['q']}) | {ph(b)} | {tb:.2f} | {ph(p)} | "
                   f"{tp:.2f} | {tp / tb:.2f}×{goal} | {sb:.2f} / {sp:.2f} | "
                   f"{r['mem_buchi_mb']:.0f} / {r['mem_product_mb']:.0f} |")
    return "\n".join(out)


#: issue 18 item 11, one line per item: (the item's words, its row)
ITEMS = (("explicit, robot η = 0.025, patrol: ≤ 3× Büchi", "robot-explicit"),
         ("bdd, robot η = 0.025, patrol: ≤ 3× its Büchi", "robot-bdd"),
         ("VdP η = 0.02, GF b (2 states): ≤ 2× Büchi", "vdp-explicit"),
         ("sat and sat-qe, robot η = 0.05, patrol: reported",
          "robot-sat, robot-satqe, robot-satqe-0.1"))


def items(rows: list[dict]) -> str:
    """The four items of issue 18 item 11 against the rows measured (met / missed / reported)."""
    by = {r["row"]: r for r in rows}
    out = ["| item 11 | row | ratio | verdict |", "|---|---|---|---|"]
    for words, names in ITEMS:
        for name in names.split(", "):
            r = by.get(name)
            if r is None:
                out.append(f"| {words} | {name} | | not run |")
            elif "error" in r:
                out.append(f"| {words} | {name} | | {r['error']} |")
            else:
                goal = r["goal"]
                verdict = "reported" if not goal else ("met" if r["ratio"] <= goal else "missed")
                out.append(f"| {words} | {name} | {r['ratio']:.2f}× | {verdict} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("rows", nargs="*", default=list(ROWS), metavar="ROW",
                    help="rows to run: " + ", ".join(ROWS))
    ap.add_argument("--timeout", type=float, default=1800)
    ap.add_argument("--repeat", type=int, default=1,
                    help="run both sides N times per row, each phase's least CPU time")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--table", metavar="FILE.json", help="print the table of a --json file")
    args = ap.parse_args(argv)
    if args.table:
        rows = json.loads(Path(args.table).read_text())
        print(table(rows) + "\n\n" + items(rows))
        return 0
    if args.child:
        print(json.dumps(one_row(args.child, args.repeat)))
        return 0
    rows = []
    # the children import this checkout's satsynth, whatever the venv has installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    for name in args.rows:   # one at a time, each in its own process
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", name,
               "--repeat", str(args.repeat)]
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout,
                               cwd=ROOT, env=env)
            r = (json.loads(p.stdout.strip().splitlines()[-1]) if p.returncode == 0
                 else {"row": name, "error": p.stderr.strip()[-200:]})
        except subprocess.TimeoutExpired:
            r = {"row": name, "error": f"timeout {args.timeout:.0f} s"}
        rows.append(r)
        print(json.dumps(r), file=sys.stderr, flush=True)
    print(table(rows) + "\n\n" + items(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
