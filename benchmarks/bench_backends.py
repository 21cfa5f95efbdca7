"""One backend beside its yardstick on the same abstraction, phase by phase (issue 20).

    python benchmarks/bench_backends.py robot:0.025 --backend sat --yardstick explicit
    python benchmarks/bench_backends.py vanderpol:0.05 --backend sat --yardstick bdd
    python benchmarks/bench_backends.py robot:0.1 --backend sat-qe --yardstick sat --cprofile
    python benchmarks/bench_backends.py robot:0.025 --backend sat --option prove=simulation

In one process: the abstraction is built once (not counted), then the yardstick and the backend
each run the phases of ``synthesis.pipeline.synthesize`` — setup (``make_backend`` and the
target sets), W̄, W̲ (warm-started from W̄), the controller replay, the worst-case Büchi set,
L̄ — and the table gives per phase the **CPU seconds** (``time.process_time``; the cores are
shared, wall time means nothing here), the ratio to the yardstick, and the backend's counters
in that phase: SAT calls (solutions + lifting/expansion trials) and CPU per call, literals
dropped by expansion, cubes, solver rebuilds, compactions, z3 QE calls, the CPU inside the
SAT solver's ``solve``. Each phase also prints one line on stderr as it ends (CPU seconds and
SAT calls), so a long case can be read under ``timeout``. ``--cprofile`` runs the backend a second time under cProfile (CPU
timer) and splits its time into library calls (pysat's solvers, z3's C API, CUDD) and the
Python rest. Every set and the controller are compared with the yardstick's (``agree``).
"""
from __future__ import annotations

import argparse
import ast
import cProfile
import pstats
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from satsynth.abstraction import abstract, load  # noqa: E402
from satsynth.algebra.protocol import backend_names, make_backend  # noqa: E402
from satsynth.synthesis import fixpoints as fp  # noqa: E402
from satsynth.synthesis.controller import Controller  # noqa: E402

PHASES = ("setup", "w_over", "w_under", "controller", "worst_case", "l_over")
#: backend counters shown per phase (those a backend has)
COUNTERS = ("sat_calls", "lift_calls", "expanded", "cubes", "solver_rebuilds", "compactions",
            "qe_calls", "solve_cpu_seconds", "qe_cpu_seconds")


def _numbers(alg) -> dict:
    st = alg.stats()
    return {k: v for k, v in st.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def progress_line(label: str, phase: str, seconds: float, counts: dict) -> None:
    """One line on stderr as a phase ends (a long case can be read under ``timeout``)."""
    calls = counts.get("sat_calls", 0) + counts.get("lift_calls", 0)
    extra = f", {calls:,} SAT calls" if calls else ""
    if counts.get("qe_calls"):
        extra += f", {counts['qe_calls']:,} QE calls"
    print(f"  {label} {phase}: {seconds:.3f} s CPU{extra}", file=sys.stderr, flush=True)


def run_phases(a, backend: str, options: dict | None = None, label: str | None = None):
    """The phases of one synthesis on ``a``: (CPU seconds per phase, counter increments per
    phase, the sets as masks, the controller table, the backend's final stats). With
    ``label``, each phase prints a :func:`progress_line` as it ends."""
    cpu: dict[str, float] = {}
    counts: dict[str, dict] = {}
    c = time.process_time()
    alg = make_backend(backend, a, **(options or {}))
    bu, bo = alg.from_mask(a.b_under), alg.from_mask(a.b_over)
    cpu["setup"] = time.process_time() - c
    counts["setup"] = _numbers(alg)
    if label:
        progress_line(label, "setup", cpu["setup"], counts["setup"])
    state: dict = {}

    def phase(key, fn):
        before = _numbers(alg)
        c = time.process_time()
        state[key] = fn()
        cpu[key] = time.process_time() - c
        after = _numbers(alg)
        counts[key] = {k: after[k] - before.get(k, 0) for k in after}
        if label:
            progress_line(label, key, cpu[key], counts[key])

    phase("w_over", lambda: fp.w_over(alg, bo, start=fp.w_over_start(alg, bo)).set)
    phase("w_under", lambda: fp.w_under(alg, bu, start=fp.w_under_start(alg, state["w_over"])).set)
    phase("controller", lambda: fp.controller(alg, bu, state["w_under"], masks=True))
    phase("worst_case", lambda: fp.worst_case_buchi(alg, bu).set)
    phase("l_over", lambda: fp.l_over(alg, state["w_under"]).set)
    masks = {k: alg.to_mask(state[k]).copy() for k in ("w_over", "w_under", "worst_case", "l_over")}
    ctrl = Controller.from_sets(state["controller"], a.grid, a.inputs)
    return cpu, counts, masks, ctrl.table, alg.stats()


def library_split(a, backend: str, options: dict | None = None) -> tuple[float, float]:
    """(library CPU s, Python CPU s) of one more run of the backend, by cProfile: the tottime
    of pysat's solver calls, z3's C API and CUDD against everything else."""
    prof = cProfile.Profile(time.process_time)
    prof.enable()
    run_phases(a, backend, options)
    prof.disable()
    st = pstats.Stats(prof)
    lib = total = 0.0
    for (file, _line, func), (_cc, _nc, tt, _ct, _callers) in st.stats.items():
        total += tt
        name = f"{file}:{func}"
        if ("pysolvers" in name or "z3core" in name or "Z3_" in func or "cudd" in name
                or "pysat" in file and "solve" in func):
            lib += tt
    return lib, total - lib


def system_of(spec: str):
    """``NAME:ETA`` → the example system at that η (one η for every dimension)."""
    name, _, eta = spec.partition(":")
    s = load(ROOT / "examples" / f"{name}.toml")
    return s.with_eta([float(eta)]) if eta else s


def table(spec, a, backend, ycpu, cpu, counts) -> list[str]:
    """The markdown rows of one comparison."""
    rows = [f"{spec}, {int(a.valid.sum()):,} cells × {a.n_inputs} inputs — CPU seconds "
            "(time.process_time)", "",
            "| phase | yardstick | " + backend + " | ratio | SAT calls | ms/call | solver CPU | "
            "expanded | cubes | rebuilds | compactions | QE calls |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    tot_y = tot = 0.0
    agg: dict[str, float] = {}
    for ph in PHASES:
        k = counts[ph]
        calls = k.get("sat_calls", 0) + k.get("lift_calls", 0)
        for key in COUNTERS:
            agg[key] = agg.get(key, 0) + k.get(key, 0)
        tot_y += ycpu[ph]
        tot += cpu[ph]
        rows.append(_row(ph, ycpu[ph], cpu[ph], calls, k))
    calls = agg["sat_calls"] + agg["lift_calls"]
    rows.append(_row("**total**", tot_y, tot, calls, agg))
    base = sum(cpu[p] for p in ("setup", "w_over", "w_under", "controller"))
    base_y = sum(ycpu[p] for p in ("setup", "w_over", "w_under", "controller"))
    rows.append("")
    rows.append(f"setup + W̄ + W̲ + controller: yardstick {base_y:.3f} s, {backend} {base:.3f} s, "
                f"ratio {base / max(base_y, 1e-9):.1f}×")
    return rows


def _row(ph, y, t, calls, k) -> str:
    per = f"{1000 * t / calls:.3f}" if calls else "-"
    solver = k.get("solve_cpu_seconds", 0) + k.get("qe_cpu_seconds", 0)
    return (f"| {ph} | {y:.3f} | {t:.3f} | {t / max(y, 1e-4):.1f}× | {calls:,} | {per} | "
            f"{solver:.2f} | {k.get('expanded', 0):,} | {k.get('cubes', 0):,} | "
            f"{k.get('solver_rebuilds', 0)} | {k.get('compactions', 0)} | {k.get('qe_calls', 0)} |")


def _option(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` → (key, value): a Python literal, else the string."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise SystemExit(f"--option {text!r}: give KEY=VALUE, e.g. prove=simulation")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def main(argv=None) -> int:
    """Parse the arguments, run each case and print its table."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cases", nargs="+", help="EXAMPLE:ETA, e.g. robot:0.025 vanderpol:0.05")
    p.add_argument("--backend", default="sat")
    p.add_argument("--yardstick", default="explicit")
    p.add_argument("--cprofile", action="store_true", help="split the backend's time into "
                   "library calls and Python (a second run under cProfile)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a backend option (a Python literal, else a string), e.g. "
                   "prove=simulation or dead_vars=20000; repeatable")
    args = p.parse_args(argv)
    options = dict(_option(o) for o in args.option)
    backend_names()      # the backends' modules imported before any timing
    ok = True
    for spec in args.cases:
        a = abstract(system_of(spec))
        ycpu, _, ymasks, yctrl, ystats = run_phases(a, args.yardstick,
                                                    label=f"{spec} {args.yardstick}")
        cpu, counts, masks, ctrl, stats = run_phases(a, args.backend, options,
                                                     label=f"{spec} {args.backend}")
        agree = all(np.array_equal(ymasks[k], masks[k]) for k in ymasks) \
            and np.array_equal(yctrl, ctrl)
        ok &= agree
        print("\n".join(table(spec, a, args.backend, ycpu, cpu, counts)))
        print(f"agree (W̄, W̲, worst case, L̄, controller): {'yes' if agree else 'NO'}")
        for who, st in ((args.yardstick, ystats), (args.backend, stats)):
            for key in ("peak_nodes", "n_reorderings", "reordering_seconds", "sift_seconds",
                        "relation_nodes"):
                if key in st:
                    print(f"{who} {key}: {st[key]}")
        if args.cprofile:
            lib, py = library_split(a, args.backend, options)
            print(f"cProfile (CPU, a second run): library {lib:.2f} s, Python {py:.2f} s "
                  f"({100 * lib / max(lib + py, 1e-9):.0f} % in the library)")
        print(flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
