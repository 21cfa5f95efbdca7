"""Reproduce Table 1 of the paper (Majumdar, Mallik, Soudjani, HSCC 2020) — docs/table1.md.

Rows: the Van der Pol oscillator at η = 0.02 and the Dubins vehicle, both variants of SPEC §6.3
(``dubins-paper``: V = 0.1, heading not periodic, as printed; ``dubins``: V = 0.2, heading
periodic), at η = 0.1, 0.07, 0.05, 0.04. Per row: cells, volume of the worst-case Büchi winning
region, λ(W̲)/λ(W̄), and the time of the abstraction, of W̄ and of W̲ (warm-started from W̄, as
in the paper) for each backend, beside the paper's figures.

The abstraction is computed once per row (in this process, timed) and saved; each backend then
runs in its own process under a wall-clock limit (``--time-limit``) and an address-space limit
(``--memory-gb``), writing its figures after every phase, so a run cut off still reports the
phases it finished. Results accumulate in a JSON file (``--json``); ``--markdown`` prints the
table.

    python benchmarks/table1.py --rows all --backends explicit,bdd --time-limit 1800
    python benchmarks/table1.py --rows dubins-0.1,dubins-paper-0.1 --backends bdd
    python benchmarks/table1.py --markdown --json results/table1.json   # table only
"""
from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# the paper's Table 1 (minutes; V = 0.1 for the vehicle, as printed)
PAPER = {
    "vanderpol-0.02": {"worst_case": "empty", "ratio": 73.0, "abstraction": "<1", "w_over": 12,
                       "w_under": 416},
    "dubins-0.1": {"worst_case": "empty", "ratio": 80.0, "abstraction": 1, "w_over": 2, "w_under": 11},
    "dubins-0.07": {"worst_case": "empty", "ratio": 83.8, "abstraction": 4, "w_over": 23, "w_under": 35},
    "dubins-0.05": {"worst_case": "empty", "ratio": 87.2, "abstraction": 18, "w_over": 124,
                    "w_under": 140},
    "dubins-0.04": {"worst_case": "empty", "ratio": 88.9, "abstraction": 37, "w_over": 132,
                    "w_under": 128},
}

ROWS = ["vanderpol-0.02"] + [f"{v}-{e}" for v in ("dubins-paper", "dubins")
                             for e in ("0.1", "0.07", "0.05", "0.04")]


def row_spec(row: str):
    name, eta = row.rsplit("-", 1)
    return name, float(eta)


def paper_key(row: str) -> str:
    name, eta = row.rsplit("-", 1)
    return f"{'dubins' if name.startswith('dubins') else name}-{eta}"


def _digest(mask: np.ndarray) -> str:
    return hashlib.sha256(np.packbits(np.asarray(mask, dtype=bool)).tobytes()).hexdigest()[:16]


# -- the worker: one backend on one saved abstraction ------------------------------------------
def worker(abs_path: str, backend: str, out_path: str, cold: bool) -> int:
    from satsynth.synthesis import fixpoints as fp
    from satsynth.formats import runs
    from satsynth.algebra import make_backend

    rec = {"backend": backend, "phases": {}, "sets": {}, "digests": {}, "done": False}

    def dump():
        Path(out_path).write_text(json.dumps(rec))

    a = runs.load_abstraction(abs_path)
    rec["cpu"] = {}
    t0, c0 = time.perf_counter(), time.process_time()
    alg = make_backend(backend, a)
    rec["phases"]["setup"] = time.perf_counter() - t0
    rec["cpu"]["setup"] = time.process_time() - c0
    dump()
    bo, bu = alg.from_mask(a.b_over), alg.from_mask(a.b_under)
    for key, fn in (("w_over", lambda: fp.w_over(alg, bo)),
                    ("w_under", lambda: fp.w_under(alg, bu, start=None if cold else wo.set)),
                    ("worst_case", lambda: fp.worst_case_buchi(alg, bu))):
        t, c = time.perf_counter(), time.process_time()
        r = fn()
        rec["phases"][key] = time.perf_counter() - t
        rec["cpu"][key] = time.process_time() - c
        m = alg.to_mask(r.set)
        rec["sets"][key] = int(m.sum())
        rec["digests"][key] = _digest(m)
        rec.setdefault("iterations", {})[key] = [r.outer, r.inner]
        if key == "w_over":
            wo = r
        dump()
    rec["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    try:
        rec["stats"] = json.loads(json.dumps(alg.stats(), default=str))
    except Exception:  # statistics are a nicety
        pass
    rec["done"] = True
    dump()
    return 0


# -- the driver ----------------------------------------------------------------------------------
def run_row(row: str, backends, time_limit: float, memory_gb: float, cold: bool, results: dict,
            save) -> None:
    from satsynth.formats import runs
    from satsynth.abstraction import load
    from satsynth.synthesis.pipeline import build_abstraction
    name, eta = row_spec(row)
    s = load(EXAMPLES / f"{name}.toml").with_eta([eta])
    print(f"[{row}] abstraction ...", flush=True)
    c_abs = time.process_time()
    a, t_abs = build_abstraction(s)
    c_abs = time.process_time() - c_abs
    entry = results.setdefault(row, {})
    entry.update({"cells": int(a.valid.sum()), "grid_n": list(a.grid.n),
                  "cell_volume": a.grid.cell_volume, "abstraction_s": t_abs,
                  "abstraction_cpu_s": c_abs,
                  "eta_effective": [float(e) for e in a.grid.eta]})
    entry.setdefault("backends", {})
    save()
    print(f"[{row}] {entry['cells']} cells, abstraction {t_abs:.1f}s", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "abstraction.npz"
        runs.save_abstraction(dataclasses.replace(a, phi_lo=None, phi_hi=None), p)
        del a
        for b in backends:
            out = Path(tmp) / f"{b}.json"
            cmd = [sys.executable, __file__, "--worker", str(p), b, str(out)] + (["--cold"] if cold else [])

            def limits():
                if memory_gb:
                    lim = int(memory_gb * 2 ** 30)
                    resource.setrlimit(resource.RLIMIT_AS, (lim, lim))

            print(f"[{row}] {b} ...", flush=True)
            t0 = time.perf_counter()
            status = "ok"
            try:
                proc = subprocess.run(cmd, preexec_fn=limits, timeout=time_limit or None,
                                      capture_output=True, text=True)
                if proc.returncode != 0:
                    status = "failed"
                    tail = (proc.stderr or "").strip().splitlines()[-3:]
                    status += ": " + " | ".join(tail)
            except subprocess.TimeoutExpired:
                status = "timeout"
            rec = json.loads(out.read_text()) if out.exists() else {"phases": {}, "sets": {}}
            rec["status"] = status
            rec["wall_s"] = time.perf_counter() - t0
            rec["time_limit_s"] = time_limit
            entry["backends"][b] = rec
            save()
            ph = rec["phases"]
            print(f"[{row}] {b}: {status}; " + ", ".join(f"{k} {v:.1f}s" for k, v in ph.items())
                  + "; " + ", ".join(f"|{k}| = {v}" for k, v in rec["sets"].items()), flush=True)


def _fmt_s(v) -> str:
    if v is None:
        return "-"
    if v < 60:
        return f"{v:.1f} s"
    return f"{v / 60:.1f} min"


def _speedup(paper_min, ours_s) -> str:
    if not isinstance(paper_min, (int, float)) or ours_s is None or ours_s <= 0:
        return "-"
    return f"{paper_min * 60 / ours_s:.0f}×"


def markdown(results: dict, clock: str = "cpu") -> str:
    """The table; times are CPU seconds (``clock="cpu"``, where recorded) or wall-clock."""
    head = ("| row | cells | worst-case volume | λ(W̲)/λ(W̄) | abstraction | backend | setup | W̄ | W̲ "
            "| paper: worst-case | paper: ratio | paper: abstraction / W̄ / W̲ (min) "
            "| speed-up vs paper: abstraction / W̄ / W̲ |")
    lines = [head, "|---" * 13 + "|"]
    for row in ROWS:
        if row not in results:
            continue
        e = results[row]
        pk = PAPER.get(paper_key(row), {})
        first = True
        bs = e.get("backends", {}) or {"-": {"phases": {}, "sets": {}, "status": "not run"}}
        for b, r in bs.items():
            sets, ph = r.get("sets", {}), r.get("phases", {})
            if clock == "cpu" and r.get("cpu"):
                ph = {k: r["cpu"].get(k, v) for k, v in ph.items()}
            st = r.get("status", "?")
            lim = r.get("time_limit_s")

            order = ["setup", "w_over", "w_under", "worst_case"]
            first_missing = next((k for k in order if k not in ph), None)

            def t(k):
                if k in ph:
                    return _fmt_s(ph[k])
                if st == "timeout":
                    return f"> {_fmt_s(lim)} (cut off)" if k == first_missing else "not reached"
                if st.startswith("failed"):
                    return "failed"
                return "-"

            wc = sets.get("worst_case")
            wc_txt = t("worst_case") if wc is None else ("empty" if wc == 0 else
                                                         f"{wc * e['cell_volume']:.4g}")
            if "w_under" in sets and sets.get("w_over"):
                ratio = f"{100 * sets['w_under'] / sets['w_over']:.1f} %"
            elif sets.get("w_over") == 0:
                ratio = "n/a (W̄ empty)"
            else:
                ratio = "-"
            if sets.get("w_under") == 0:
                ratio += " (W̲ = ∅)"
            paper = ("/".join(str(pk.get(k, "-")) for k in ("abstraction", "w_over", "w_under"))
                     if pk else "-")
            t_abs = (e.get("abstraction_cpu_s", e["abstraction_s"]) if clock == "cpu"
                     else e["abstraction_s"])
            speed = " / ".join(_speedup(pk.get(k), v) for k, v in (
                ("abstraction", t_abs), ("w_over", ph.get("w_over")),
                ("w_under", ph.get("w_under")))) if pk else "-"
            lines.append(
                f"| {row if first else ''} | {e['cells'] if first else ''} | {wc_txt} | {ratio} | "
                f"{_fmt_s(t_abs) if first else ''} | {b} | {t('setup')} | {t('w_over')} | "
                f"{t('w_under')} | "
                f"{pk.get('worst_case', '-') if first else ''} | "
                f"{(str(pk['ratio']) + ' %') if first and pk else ''} | {paper if first else ''} | "
                f"{speed} |")
            first = False
    return "\n".join(lines)


def agreement(results: dict) -> list[str]:
    out = []
    for row in ROWS:
        e = results.get(row)
        if not e:
            continue
        bs = e.get("backends", {})
        for k in ("w_over", "w_under", "worst_case"):
            ds = {b: r["digests"][k] for b, r in bs.items() if k in r.get("digests", {})}
            if len(ds) >= 2:
                same = len(set(ds.values())) == 1
                out.append(f"{row} {k}: {'agree' if same else 'DISAGREE'} ({', '.join(ds)})")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rows", default="all", help="comma-separated rows or patterns "
                   f"(default all: {', '.join(ROWS)})")
    p.add_argument("--backends", default="explicit,bdd", help="comma-separated backends")
    p.add_argument("--time-limit", type=float, default=1800.0,
                   help="wall-clock seconds per backend run (0: none; default 1800)")
    p.add_argument("--memory-gb", type=float, default=16.0,
                   help="address-space limit per backend run in GiB (0: none; default 16)")
    p.add_argument("--cold", action="store_true", help="W̲ from all cells instead of from W̄")
    p.add_argument("--json", default="benchmarks/results/table1.json",
                   help="results file (read, updated, written)")
    p.add_argument("--markdown", action="store_true", help="only print the table from --json")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="times in the table: CPU seconds of the process (default; robust on a "
                        "shared machine) or wall-clock")
    p.add_argument("--worker", nargs=3, metavar=("ABS", "BACKEND", "OUT"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        return worker(*args.worker, cold=args.cold)
    jpath = Path(args.json)
    results = json.loads(jpath.read_text()) if jpath.exists() else {}

    def save():
        jpath.parent.mkdir(parents=True, exist_ok=True)
        jpath.write_text(json.dumps(results, indent=1))

    if not args.markdown:
        pats = [r.strip() for r in args.rows.split(",") if r.strip()]
        rows = [r for r in ROWS if any(fnmatch.fnmatch(r, pt) or pt == "all" for pt in pats)]
        unknown = [pt for pt in pats if pt != "all" and not any(fnmatch.fnmatch(r, pt) for r in ROWS)]
        if unknown:
            print(f"table1: unknown rows {unknown}; rows are {ROWS}", file=sys.stderr)
            return 2
        backends = [b.strip() for b in args.backends.split(",") if b.strip()]
        for row in rows:
            run_row(row, backends, args.time_limit, args.memory_gb, args.cold, results, save)
    print(markdown(results, args.clock))
    for line in agreement(results):
        print(line)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
