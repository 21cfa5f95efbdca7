"""``satsynth crosscheck``: one abstraction, every named backend, every set and the controllers
compared cell by cell (:mod:`satsynth.synthesis.crosscheck`)."""
from __future__ import annotations

import difflib
import json
import sys
import time

import numpy as np

from ..abstraction.refine import LevelCache, partition_abstraction
from ..algebra.protocol import backend_names
from ..errors import SpecError
from ..formats import manifest
from ..formats.atomic import atomic_file
from ..model.system import System
from ..synthesis.crosscheck import (Report, compared, crosscheck, product_arrays,
                                    product_state_count)
from ..synthesis.pipeline import SET_NAMES, build_abstraction
from ..synthesis.views import json_default
from .paths import check_output_dir
from .common import (add_face_args, add_json_arg, add_spec_args, face_decider, fmt_table,
                     load_spec, print_json, progress_of, table_stream)


def format_report(rep: Report) -> str:
    """The report as the table ``satsynth crosscheck`` prints."""
    a = rep.abstraction
    lines: list[str] = []
    grid = f" grid {list(a.grid.n)}" if a.grid is not None else ""
    lines.append(f"abstraction: {int(a.valid.sum())} cells{grid}, {a.n_inputs} inputs, "
                 f"{rep.abstraction_seconds:.2f}s")
    for b, why in rep.skipped.items():
        lines.append(f"skipped {b}: {why}")
    for b, why in rep.failures.items():
        lines.append(f"FAILED {b}: {why}")
    names = list(rep.results)
    if names:
        sets = [k for k in SET_NAMES if any(k in rep.results[b].sets for b in names)]
        rows: list[list] = [[k] + [int(np.count_nonzero(rep.results[b].sets[k])) if k in rep.results[b].sets
                       else "-" for b in names] for k in sets]
        rows.append(["controller cells"] + [int(rep.results[b].controller.domain.sum()) for b in names])
        product = product_counts(rep)
        rows += [[f"{k} (x, q)"] + [product[b].get(k, "-") for b in names]
                 for k in dict.fromkeys(k for b in names for k in product[b])]
        lines.append("")
        lines.append(fmt_table(rows, ["set (cells)"] + names))
        phases = []
        for b in names:
            for k in rep.results[b].times:
                if k not in phases:
                    phases.append(k)
        rows = [[k] + [f"{rep.results[b].times[k]:.3f}" if k in rep.results[b].times else "-"
                       for b in names] for k in phases]
        rows.append(["total (wall)"] + [f"{rep.wall[b]:.3f}" for b in names])
        lines.append("")
        lines.append(fmt_table(rows, ["phase (s)"] + names))
    lines.append("")
    if len(names) < 2:
        lines.append(f"only {len(names)} backend ran: nothing to compare")
    else:
        bad = {d.what for d in rep.disagreements}
        for k in compared(rep):
            if k not in bad:
                lines.append(f"{k:18s} agree ({', '.join(names)})")
        for d in rep.disagreements:
            lines.append(f"{d.what:18s} DISAGREE: {d.reference} vs {d.other}, {d.n_cells} cells "
                         f"differ; first:")
            lines += [f"    {t}" for t in d.detail]
    lines.append(f"crosscheck: {verdict_of(rep)}")
    return "\n".join(lines)


def product_counts(rep: Report) -> dict[str, dict[str, int]]:
    """Per backend, the product states (x, q) of each product array it computed (SPEC §11;
    empty without an automaton)."""
    return {b: {k: product_state_count(k, m) for k, m in product_arrays(r)}
            for b, r in rep.results.items()}


def verdict_of(rep: Report) -> str:
    """AGREE, DISAGREE, FAILED or INCOMPLETE (fewer than two backends ran)."""
    names = list(rep.results)
    return "AGREE" if rep.ok and len(names) >= 2 else "DISAGREE" if rep.disagreements else \
        "FAILED" if rep.failures else "INCOMPLETE"


def report_json(rep: Report) -> dict:
    """``crosscheck --json`` and ``crosscheck.json``: what the table says, as data."""
    a = rep.abstraction
    names = list(rep.results)
    sets = [k for k in SET_NAMES if any(k in rep.results[b].sets for b in names)]
    bad = {d.what for d in rep.disagreements}
    return {
        "command": "crosscheck", "format": "satsynth-crosscheck", "version": 1,
        "abstraction": {"cells": int(a.valid.sum()),
                        "grid": list(a.grid.n) if a.grid is not None else None,
                        "inputs": int(a.n_inputs), "seconds": rep.abstraction_seconds},
        "backends": list(rep.backends),
        "sets": {b: {k: int(np.count_nonzero(rep.results[b].sets[k]))
                     for k in sets if k in rep.results[b].sets} for b in names},
        "controller_cells": {b: int(rep.results[b].controller.domain.sum()) for b in names},
        "product_states": product_counts(rep),
        "times": {b: dict(rep.results[b].times) for b in names},
        "cpu_times": {b: dict(rep.results[b].cpu_times) for b in names},
        "wall": dict(rep.wall),
        "agree": {k: k not in bad for k in compared(rep)},
        "disagreements": [{"what": d.what, "reference": d.reference, "other": d.other,
                           "cells_differing": d.n_cells, "first_cells": d.cells.tolist(),
                           "detail": list(d.detail)} for d in rep.disagreements],
        "failures": dict(rep.failures), "skipped": dict(rep.skipped),
        "verdict": verdict_of(rep),
    }


def check_backend_names(backends: list[str]) -> None:
    """Every named backend is registered; a misspelt one stops the command (exit 2)."""
    known = backend_names()
    for b in backends:
        if b not in known:
            close = difflib.get_close_matches(b, known, n=1)
            raise SpecError("--backends", f"unknown backend {b!r}",
                            (f"did you mean {close[0]!r}? " if close else "")
                            + f"registered backends: {', '.join(known)}")


def _run_abstraction(args, spec):
    """The abstraction on the cells of ``--run DIR`` (verified through its manifest, of this
    spec, η taken from the run): a refined run's partition (issue 21; its level boxes, which
    explicit reads as they are and bdd and sat encode over the finest grid,
    :mod:`satsynth.algebra.partition_encoding`), else the run's uniform grid; and its wall
    seconds. A refined abstraction carries its partition, whose cells' labels (SPEC §11 per
    cell) a product run reads from it."""
    if not isinstance(spec, System):
        raise SpecError("--run", "crosscheck --run takes a run of a system (a grid), not of a "
                        "finite abstraction", "drop --run")
    run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run", refined=True)
    system = run.system or spec
    part = run.partition()
    t0 = time.perf_counter()
    if part is None:
        return build_abstraction(system, face_decider=face_decider(system, args))
    a = partition_abstraction(system, part, LevelCache(system,
                                                       face_decider=face_decider(system, args)))
    return a, time.perf_counter() - t0


def cmd_crosscheck(args) -> int:
    """Run the named backends on one abstraction; exit 1 on any disagreement or failure."""
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    if not backends:
        raise SpecError("--backends", "no backend named", "e.g. --backends explicit,bdd,sat")
    check_backend_names(backends)
    out_dir = check_output_dir(args.out, "--out", [args.spec]) if args.out else None
    spec = load_spec(args, memory=not args.run)
    prog = progress_of(args)
    if args.run:      # the cells of a run: a refined run's partition (issue 21)
        a, t_abs = _run_abstraction(args, spec)
    else:
        a, t_abs = build_abstraction(spec, progress=prog.bar("abstraction"),
                                     face_decider=face_decider(spec, args))
    prog.done()
    name = getattr(spec, "name", None) or a.info.get("name", "system")
    rep = crosscheck(a, backends, t_abs, warm_start=not args.cold, extras=not args.no_extras,
                     name=name, log=None if args.quiet else lambda m: print(m, file=sys.stderr),
                     progress=prog.fixpoint, omega=spec.omega)
    prog.done()
    print(format_report(rep), file=table_stream(args))
    doc = report_json(rep)
    if out_dir is not None:
        target = out_dir / "crosscheck.json"
        with atomic_file(target) as tmp:
            tmp.write_text(json.dumps(doc, indent=1, default=json_default))
        print(f"wrote {target}", file=sys.stderr)
    if args.json:
        print_json(doc)
    if rep.failures or rep.disagreements:
        return 1
    if len(rep.results) < 2:
        print("satsynth: error: --backends: fewer than two registered backends ran, nothing was "
              "compared — name at least two of " + ", ".join(backend_names()), file=sys.stderr)
        return 2
    return 0


def register(sub) -> None:
    """The ``crosscheck`` command."""
    p = sub.add_parser("crosscheck", help="run several backends on one abstraction and compare",
                       description="Compute one abstraction, run every named backend on it, "
                       "compare every set and the controllers cell by cell; print sizes, "
                       "times per phase and agreement; exit 1 on any disagreement.")
    add_spec_args(p, backend=False)
    add_face_args(p)
    p.add_argument("--backends", default="explicit,bdd,sat",
                   help="comma-separated backends (default explicit,bdd,sat); an unknown name "
                   "is an error (exit 2)")
    p.add_argument("--out", metavar="DIR", help="also write DIR/crosscheck.json")
    p.add_argument("--run", metavar="DIR", help="on the cells of this run of the spec: a "
                   "refined run's partition (run --refine), its η")
    add_json_arg(p)
    p.add_argument("--cold", action="store_true", help="W_over and W_under from all cells, "
                   "not from supersets")
    p.add_argument("--no-extras", action="store_true",
                   help="skip the almost-sure and worst-case reach sets")
    p.set_defaults(func=cmd_crosscheck)
