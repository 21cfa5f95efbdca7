"""``satsynth crosscheck``: one abstraction, every backend, every set and the controllers compared.

The backends must agree exactly — on every set of SPEC §4 and on the canonical controller of
SPEC §5 (not merely on validity). The command prints the set sizes and the time of each phase
per backend, then one agreement line per set; it exits 1 on any disagreement (or a backend
that fails) and names the first differing cells.
"""
from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from .algebra import backend_names
from .errors import SpecError
from .pipeline import SET_NAMES, synthesize

SHOW_CELLS = 5


@dataclass
class Disagreement:
    what: str                   # a set name or "controller"
    reference: str              # backend names
    other: str
    cells: np.ndarray           # the first differing cell ids
    n_cells: int                # how many differ in all
    detail: list = field(default_factory=list)   # per shown cell: text


@dataclass
class Report:
    abstraction: object
    abstraction_seconds: float
    backends: list
    results: dict = field(default_factory=dict)      # name -> RunResult
    failures: dict = field(default_factory=dict)     # name -> error text
    skipped: dict = field(default_factory=dict)      # name -> reason
    wall: dict = field(default_factory=dict)         # name -> seconds
    disagreements: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.disagreements and not self.failures and len(self.results) >= 1


def describe_cell(a, cell: int) -> str:
    if a.cell_names:
        return f"{a.cell_names[cell]} (id {cell})"
    if a.grid is not None:
        idx = a.grid.unflat(cell).tolist()
        c = a.grid.cell_center(np.array([cell]))[0]
        return f"id {cell} index {idx} centre ({', '.join(f'{v:.4g}' for v in c)})"
    return f"id {cell}"


def _input_name(a, k: int) -> str:
    if k < 0:
        return "none"
    if a.inputs is not None and k < len(a.inputs):
        return f"{k} {a.inputs[k]}"
    return str(k)


def compare(a, results: dict) -> list[Disagreement]:
    """Every set and the controller of each result against the first one."""
    names = list(results)
    out = []
    if len(names) < 2:
        return out
    ref = names[0]
    r0 = results[ref]
    for other in names[1:]:
        r1 = results[other]
        for k in sorted(set(r0.sets) | set(r1.sets), key=lambda s: (s not in SET_NAMES, s)):
            if k not in r0.sets or k not in r1.sets:
                out.append(Disagreement(k, ref, other, np.zeros(0, np.int64), 0,
                                        [f"only {ref if k in r0.sets else other} computed it"]))
                continue
            diff = np.flatnonzero(r0.sets[k] != r1.sets[k])
            if len(diff):
                det = [f"{describe_cell(a, c)}: in {ref if r0.sets[k][c] else other}, "
                       f"not in {other if r0.sets[k][c] else ref}" for c in diff[:SHOW_CELLS]]
                out.append(Disagreement(k, ref, other, diff[:SHOW_CELLS], len(diff), det))
        t0, t1 = r0.controller.table, r1.controller.table
        diff = np.flatnonzero(t0 != t1)
        if len(diff):
            det = [f"{describe_cell(a, c)}: {ref} gives input {_input_name(a, int(t0[c]))}, "
                   f"{other} gives {_input_name(a, int(t1[c]))}" for c in diff[:SHOW_CELLS]]
            out.append(Disagreement("controller", ref, other, diff[:SHOW_CELLS], len(diff), det))
    return out


def crosscheck(abstraction, backends, abstraction_seconds: float = 0.0, warm_start: bool = True,
               extras: bool = True, name: str = "system", log=None) -> Report:
    """Run every registered backend of ``backends`` on ``abstraction`` and compare."""
    registered = backend_names()
    rep = Report(abstraction, abstraction_seconds, list(backends))
    for b in backends:
        if b not in registered:
            rep.skipped[b] = f"not registered (registered backends: {', '.join(registered)})"
            if log:
                log(f"crosscheck: skipping backend {b!r}: {rep.skipped[b]}")
            continue
        if log:
            log(f"crosscheck: running backend {b!r} ...")
        t0 = time.perf_counter()
        try:
            rep.results[b] = synthesize(abstraction, backend=b, warm_start=warm_start, name=name,
                                        extras=extras)
        except SpecError:
            raise
        except Exception as exc:  # a failing backend is a finding, not a crash of the check
            rep.failures[b] = f"{type(exc).__name__}: {exc}"
            if log:
                log(traceback.format_exc())
        rep.wall[b] = time.perf_counter() - t0
    rep.disagreements = compare(abstraction, rep.results)
    return rep


def _table(rows, headers) -> str:
    from .cli import _fmt_table
    return _fmt_table(rows, headers)


def format_report(rep: Report) -> str:
    a = rep.abstraction
    lines = []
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
        rows = [[k] + [int(np.count_nonzero(rep.results[b].sets[k])) if k in rep.results[b].sets
                       else "-" for b in names] for k in sets]
        rows.append(["controller cells"] + [int(rep.results[b].controller.domain.sum()) for b in names])
        lines.append("")
        lines.append(_table(rows, ["set (cells)"] + names))
        phases = []
        for b in names:
            for k in rep.results[b].times:
                if k not in phases:
                    phases.append(k)
        rows = [[k] + [f"{rep.results[b].times[k]:.3f}" if k in rep.results[b].times else "-"
                       for b in names] for k in phases]
        rows.append(["total (wall)"] + [f"{rep.wall[b]:.3f}" for b in names])
        lines.append("")
        lines.append(_table(rows, ["phase (s)"] + names))
    lines.append("")
    if len(names) < 2:
        lines.append(f"only {len(names)} backend ran: nothing to compare")
    else:
        bad = {d.what for d in rep.disagreements}
        what = [k for k in SET_NAMES if k in rep.results[names[0]].sets] + ["controller"]
        for k in what:
            if k not in bad:
                lines.append(f"{k:18s} agree ({', '.join(names)})")
        for d in rep.disagreements:
            lines.append(f"{d.what:18s} DISAGREE: {d.reference} vs {d.other}, {d.n_cells} cells "
                         f"differ; first:")
            lines += [f"    {t}" for t in d.detail]
    verdict = "AGREE" if rep.ok and len(names) >= 2 else "DISAGREE" if rep.disagreements else \
        "FAILED" if rep.failures else "INCOMPLETE"
    lines.append(f"crosscheck: {verdict}")
    return "\n".join(lines)


def _cmd(args) -> int:
    from .cli import load_spec
    from .pipeline import build_abstraction
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    if not backends:
        raise SpecError("--backends", "no backend named", "e.g. --backends explicit,bdd,sat")
    spec = load_spec(args)
    a, t_abs = build_abstraction(spec)
    name = getattr(spec, "name", None) or a.info.get("name", "system")
    rep = crosscheck(a, backends, t_abs, warm_start=not args.cold, extras=not args.no_extras,
                     name=name, log=lambda m: print(m, file=sys.stderr))
    print(format_report(rep))
    if rep.failures or rep.disagreements:
        return 1
    if len(rep.results) < 2:
        print("satsynth: error: --backends: fewer than two registered backends ran, nothing was "
              "compared — name at least two of " + ", ".join(backend_names()), file=sys.stderr)
        return 2
    return 0


def register_cli(sub) -> None:
    from .cli import add_spec_args
    p = sub.add_parser("crosscheck", help="run several backends on one abstraction and compare",
                       description="Compute one abstraction, run every named backend on it, "
                       "compare every set and the controllers cell by cell; print sizes, "
                       "times per phase and agreement; exit 1 on any disagreement.")
    add_spec_args(p, backend=False)
    p.add_argument("--backends", default="explicit,bdd,sat",
                   help="comma-separated backends (default explicit,bdd,sat); unregistered ones "
                   "are skipped with a message")
    p.add_argument("--cold", action="store_true", help="W_under from all cells, not from W_over")
    p.add_argument("--no-extras", action="store_true",
                   help="skip the almost-sure and worst-case reach sets")
    p.set_defaults(func=_cmd)
