"""What every command shares: loading a spec with ``--eta`` (and the memory guard), the spec
arguments, progress on stderr (tqdm), logging, ``--json`` output, plain-text tables and the run
summary.
"""
from __future__ import annotations

import json
import logging
import math
import sys
from fractions import Fraction
from typing import Any, Callable

from tqdm import tqdm

from ..abstraction.finite import load
from ..algebra.protocol import backend_names
from ..errors import SpecError
from ..model.literals import exact_decimal, floor_text
from ..model.system import System
from ..synthesis.views import json_default
from ..verify.faces import z3_face_decider
from ..synthesis import resources


# -- progress ---------------------------------------------------------------------------------
#: seconds between two redraws of a progress line (a phase shorter than this shows nothing)
REFRESH_SECONDS = 0.2


def stderr_is_terminal() -> bool:
    """Is stderr a terminal? (progress is drawn only there)"""
    return sys.stderr.isatty()


class Progress:
    """Progress of long phases on stderr, drawn by :mod:`tqdm` — only when stderr is a terminal
    (or ``enabled=True``) and never under ``-q`` (``enabled=False``).

    Call shapes (kept from the hand-written class it replaces, so code written against it
    keeps working): ``bar(label)`` returns ``update(done, total)`` for a phase with a known
    amount of work (abstraction, z3 proofs, simulation); ``fixpoint(name, outer, inner, size)``
    reports a fixed point's outer iteration, inner (μ) level and current set size; ``done()``
    clears whatever is shown.
    """

    def __init__(self, enabled: bool | None = None, interval: float | None = None):
        self.enabled = stderr_is_terminal() if enabled is None else bool(enabled)
        self.interval = REFRESH_SECONDS if interval is None else interval
        self._bar: Any = None
        self._key: str | None = None

    def _open(self, key: str, total: int | None, unit: str):
        if self._key != key or self._bar is None:
            self.done()
            self._bar = tqdm(total=total, desc=key, unit=unit, file=sys.stderr, leave=False,
                             dynamic_ncols=True, mininterval=self.interval)
            self._key = key
        return self._bar

    def bar(self, label: str) -> Callable[[int, int], None]:
        """``update(done, total)`` for one phase called ``label``."""
        def update(done: int, total: int) -> None:
            if not self.enabled:
                return
            b = self._open(label, total, "it")
            if b.total != total:
                b.total = total
            b.update(max(0, done - b.n))
            if done >= total:
                self.done()
        return update

    def fixpoint(self, name: str, outer: int, inner: int, size: int) -> None:
        """A fixed point's progress: outer (ν) iteration, inner (μ) level, current size."""
        if not self.enabled:
            return
        b = self._open(name, None, "level")
        b.set_postfix_str(f"outer {outer}, inner {inner}, |Z| = {size}", refresh=False)
        b.update(max(0, inner - b.n))

    def done(self) -> None:
        """Clear the current line."""
        if self._bar is not None:
            self._bar.close()
        self._bar, self._key = None, None


class TqdmHandler(logging.Handler):
    """Log records on stderr through ``tqdm.write`` (a line above any progress bar)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:   # logging must never take the command down
            self.handleError(record)


LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def configure_logging(args) -> None:
    """The ``satsynth`` logger (one per floor below it, named after the package) at the level
    of ``--log-level``, ``-v`` (INFO), ``-vv`` or ``--debug`` (DEBUG); WARNING by default."""
    level = logging.WARNING
    v = getattr(args, "verbose", 0) or 0
    if v == 1:
        level = logging.INFO
    elif v >= 2 or getattr(args, "debug", False):
        level = logging.DEBUG
    if getattr(args, "log_level", None):
        level = getattr(logging, args.log_level)
    root = logging.getLogger("satsynth")
    for h in list(root.handlers):
        if isinstance(h, TqdmHandler):
            root.removeHandler(h)
    h = TqdmHandler()
    h.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    root.addHandler(h)
    root.setLevel(level)


def progress_of(args) -> Progress:
    """The progress display of a command: off under ``-q`` (and when stderr is no terminal)."""
    return Progress(False if getattr(args, "quiet", False) else None)


def add_json_arg(p) -> None:
    """``--json``: one JSON document on stdout; the tables move to stderr."""
    p.add_argument("--json", action="store_true", help="write one JSON document to stdout "
                   "(the table's content); the tables go to stderr")


def print_json(doc) -> None:
    """One JSON document on stdout (numpy values and fractions converted)."""
    print(json.dumps(doc, indent=1, default=json_default))


def print_verdict(rep, as_json: bool) -> int:
    """Print a check report (``check``, ``check --storm``: anything with ``to_json``,
    ``format`` and ``certified``) as JSON or text; the exit code, 0 only if certified."""
    if as_json:
        json.dump(rep.to_json(), sys.stdout, indent=2, default=str)
        print()
    else:
        print(rep.format())
    return 0 if rep.certified else 1


def table_stream(args):
    """Where a command's tables go: stderr under ``--json``, else stdout."""
    return sys.stderr if getattr(args, "json", False) else sys.stdout


# -- shared loading ----------------------------------------------------------------------------
def load_spec(args, memory: bool = True):
    """The spec of ``args.spec`` with ``--eta`` applied and, for a system, its memory estimate
    checked against the budget (``memory``; :func:`check_memory`)."""
    s = load(args.spec)
    eta = getattr(args, "eta", None)
    if eta:
        if not isinstance(s, System):
            raise SpecError("--eta", "a finite abstraction has no grid", "drop --eta")
        s = s.with_eta(eta)
    if memory and isinstance(s, System):
        check_memory(args, s)
    return s


def as_double(q: Fraction, text: str, option: str) -> float:
    """The nearest double of an exactly read option value ``q`` (its ``text``): refused (exit 2
    naming ``option``) when the rounding makes a non-zero value 0 (``1e-400``), which would
    change what it means — a tolerance or a timeout of 0."""
    f = float(q)
    if q != 0 and f == 0:
        raise SpecError(option, f"{text.strip()} is below the smallest double "
                        f"({math.ulp(0.0):.3g}): it would become 0", "give a larger value")
    return f


def double_option(option: str) -> Callable[[str], float]:
    """An argparse ``type`` for a numeric option the work uses as a double (``--timeout``,
    ``--tolerance``): read exactly (:func:`~satsynth.model.literals.exact_decimal`: inf, NaN,
    a literal beyond the double range are exit 2 naming the option), then its double
    (:func:`as_double`: ``1e-400`` is not silently 0); the command checks its range."""
    def convert(text: str) -> float:
        try:
            return as_double(exact_decimal(text, option), text, option)
        except SpecError as exc:
            raise OptionError(exc) from None
    convert.__name__ = "number"
    return convert


def check_trajectories(args, dim: int, count: int, steps: int, count_option: str,
                       steps_option: str | None = "--steps", per: int = 1) -> None:
    """Refuse, before any work, ``count`` simulated trajectories of ``steps`` steps that will
    not fit in memory (``--memory-limit``, default the available memory); the message names
    whichever of the two options is the large one. ``count`` is ``per`` × the value of
    ``count_option`` (the advice is for that option); ``steps_option`` None: the steps are
    fixed, the count is the only option to name."""
    text = getattr(args, "memory_limit", None)
    budget = resources.parse_size(text) if text is not None else resources.available_memory()
    need = resources.trajectory_bytes(steps, count, dim)
    if budget is None or need <= budget:
        return
    per_step = resources.trajectory_bytes(1, count, dim)
    per_run = resources.trajectory_bytes(steps, 1, dim)
    where = "allowed" if text is not None else "available"
    what = (f"{steps:,} steps of {count:,} trajectories need about {resources.fmt_bytes(need)}, "
            f"more than the {resources.fmt_bytes(budget)} {where}")
    if per_step > budget or steps_option is None:     # the count is the problem
        raise SpecError(count_option, what, f"give at most about {count_option} "
                        f"{max(1, budget // max(1, per_run) // max(1, per)):,}, or "
                        "--memory-limit")
    raise SpecError(steps_option, what, f"give at most about {steps_option} "
                    f"{max(1, budget // max(1, per_step)):,}, fewer trajectories, or "
                    "--memory-limit")


def face_decider(spec, args=None):
    """The z3 decider of the faces exact evaluation cannot decide (SPEC §3;
    :mod:`satsynth.verify.faces`) for a system spec — every command that builds an abstraction
    passes it, so that they all build the same one; ``None`` for a finite abstraction or with
    ``--no-face-z3``."""
    if not isinstance(spec, System) or getattr(args, "no_face_z3", False):
        return None
    return z3_face_decider(spec)


def _backends(args) -> list[str]:
    many = getattr(args, "backends", None)
    if isinstance(many, str):
        return [b for b in many.split(",") if b] or ["explicit"]
    return [getattr(args, "backend", None) or "explicit"]


def check_memory(args, system: System) -> None:
    """Refuse, before any allocation, a run of ``system`` whose estimated memory exceeds the
    budget (``--memory-limit``, default the available memory: :mod:`~satsynth.synthesis.resources`);
    remember the system on ``args`` so that a :class:`MemoryError` later gets the same advice
    (``main``)."""
    text = getattr(args, "memory_limit", None)
    limit = resources.parse_size(text) if text is not None else None
    field = "--eta" if getattr(args, "eta", None) else "grid.eta"
    budget = resources.check_memory(system, _backends(args), limit, field)
    args.memory_context = (system, _backends(args), budget or None, field)


def memory_error_message(args) -> str:
    """The advice for a :class:`MemoryError` of a command (the estimate was too low)."""
    ctx = getattr(args, "memory_context", None)
    if ctx is None:
        return "out of memory — give a coarser grid, fewer steps or samples, or --memory-limit"
    system, backends, budget, field = ctx
    need = resources.estimate_system(system, backends)
    return (f"{field}: out of memory (estimated {resources.fmt_bytes(need)}"
            + (f" of {resources.fmt_bytes(budget)}" if budget else "") + ") — "
            + resources.memory_advice(system, budget, backends))


def add_spec_args(p, eta=True, backend=True):
    """The positional spec and, optionally, ``--eta`` and ``--backend``; ``--memory-limit``."""
    p.add_argument("spec", help="a system or finite-abstraction TOML file (see examples/)")
    if eta:
        add_eta_arg(p, "cell size: one value for every dimension, or one per dimension")
    if backend:
        p.add_argument("--backend", default="explicit", choices=backend_names(),
                       help="set-algebra backend (default: explicit)")
    add_memory_arg(p)


class OptionError(Exception):
    """A numeric option's value refused while parsing the command line: carries the
    :class:`SpecError` past argparse (which would turn a ``ValueError`` into a usage message),
    and ``main`` prints it as the usual one line (exit 2)."""

    def __init__(self, error: SpecError):
        super().__init__(str(error))
        self.error = error


def exact_number(option: str) -> Callable[[str], Fraction]:
    """An argparse ``type`` for ``option``: the exact rational of the value's text (``1e-400``
    is not 0, never through a double; :func:`satsynth.model.expr.exact_decimal`)."""
    def convert(text: str) -> Fraction:
        try:
            return exact_decimal(text, option)
        except SpecError as exc:
            raise OptionError(exc) from None
    convert.__name__ = "number"
    return convert


def add_eta_arg(p, help_text: str) -> None:
    """``--eta E ...``, the one definition of the option: exact rationals (:func:`exact_number`)."""
    p.add_argument("--eta", type=exact_number("--eta"), nargs="+", metavar="E", help=help_text)


def add_memory_arg(p) -> None:
    """``--memory-limit SIZE``: the memory budget of the command."""
    p.add_argument("--memory-limit", metavar="SIZE", help="memory budget, e.g. 4G or 512M "
                   "(default: the memory available); a run estimated to need more is refused "
                   "before it starts")

def add_proof_args(p, unit: str, checkpoint_help: str) -> None:
    """The z3 proof options of ``check`` and ``verify-reach`` (docs/checking.md, "Scaling
    out"): ``--timeout``, ``--jobs``, ``--no-dask``, ``--scheduler``, ``--batch`` (``unit``:
    what one Dask task holds) and ``--checkpoint``."""
    p.add_argument("--timeout", type=double_option("--timeout"), default=10.0,
                   help="z3 seconds per query (default 10)")
    p.add_argument("--jobs", type=int, default=0, help="Dask workers or processes (default 0: "
                   "all cores; 1 runs inline)")
    p.add_argument("--no-dask", dest="dask", action="store_false",
                   help="run the z3 proofs in the process pool (--jobs) instead of a Dask "
                   "LocalCluster")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler "
                   "(default: a LocalCluster, one worker per core; docs/checking.md, "
                   "'Scaling out')")
    p.add_argument("--batch", type=int, default=0, help=f"{unit} per Dask task (default: "
                   "chosen so the per-task overhead stays small)")
    p.add_argument("--checkpoint", metavar="FILE", help=checkpoint_help)


def add_face_args(p) -> None:
    """``--no-face-z3`` for a command that builds an abstraction (:func:`face_decider`)."""
    p.add_argument("--no-face-z3", action="store_true",
                   help="decide grid-line faces by exact evaluation only: the faces it cannot "
                   "decide keep the float rule's answer instead of going to z3")


def fmt_table(rows, headers) -> str:
    """Rows under headers, columns padded to their widest entry."""
    cols = [max([len(str(h))] + [len(str(r[i])) for r in rows]) for i, h in enumerate(headers)]
    line = "  ".join(str(h).ljust(c) for h, c in zip(headers, cols))
    sep = "  ".join("-" * c for c in cols)
    body = "\n".join("  ".join(str(v).ljust(c) for v, c in zip(r, cols)) for r in rows)
    return f"{line}\n{sep}\n{body}"


def print_summary(s: dict, out=None):
    """The run summary (a ``summary.json`` dict) as the table ``satsynth run`` prints."""
    out = sys.stdout if out is None else out   # (a default of sys.stdout binds at import time)
    cells = s["cells"]
    rows = []
    spec = s.get("spec")
    names = ((("w_over", "W_over  (SPEC §11, cells)"), ("w_under", "W_under (SPEC §11, cells)"),
              ("l_over", "L_over  (SPEC §11, cells)"), ("worst_case", "worst-case parity"))
             if spec else
             (("b_under", "B_under (target, inside)"), ("b_over", "B_over (target, meets)"),
              ("w_over", "W_over  (eq. 5)"), ("w_over_tight", "W_over  (SPEC §11)"),
              ("w_under", "W_under (eq. 4)"),
                       ("l_over", "L_over  (Sec. 4.5)"), ("worst_case", "worst-case Büchi"),
              ("almost_sure_reach", "almost-sure reach"), ("worst_case_reach", "worst-case reach")))
    vols = s.get("volume", {}) if "refine" in s else {}   # (a refined run's cells differ in size)
    for key, label in names:
        if key in s:
            share = (vols[key] / vols["valid"] if vols.get("valid") and key in vols
                     else s[key] / cells if cells else None)
            rows.append((label, s[key], "-" if share is None else f"{100 * share:.1f}%"))
    print(f"{s['name']}: {cells} cells" + (f" (grid {s['grid_n']}, eta {s['eta']})"
                                           if s.get("grid_n") else "")
          + f", {s['inputs']} inputs, backend {s['backend']}", file=out)
    print(fmt_table(rows, ("set", "cells", "of the volume" if vols else "of all")), file=out)
    if spec:
        print_spec(spec, out)
    ratio = s["ratio"]
    print(f"lambda(W_under)/lambda(W_over) = {100 * ratio:.1f}%" if ratio is not None
          else "lambda(W_under)/lambda(W_over) = n/a (W_over is empty)", file=out)
    if s.get("ratio_tight") is not None:
        print(f"lambda(W_under)/lambda(W_over, SPEC §11) = {100 * s['ratio_tight']:.1f}%",
              file=out)
    if s["w_under"] == 0:
        print("W_under is EMPTY: no almost-sure winning controller was found at this grid "
              "(try a finer --eta)", file=out)
    if s["worst_case"] == 0 and not spec:
        print("the worst-case Büchi winning region is empty (noise treated as an adversary)",
              file=out)
    for key, what in (("faces", "faces on grid lines (SPEC §3)"),
                      ("faces_fine", "faces on the finest grid's lines (refined)")):
        faces = s.get("abstraction", {}).get(key)
        if not faces:
            continue
        kinds = [k for k in ("fo_layer", "fu_layer", "sink", "obstacle") if k in faces]
        tot = {c: sum(faces[k][c] for k in kinds) for c in ("faces", "exact", "z3", "undecided")}
        if key == "faces_fine" and not tot["faces"]:
            continue
        changed = ", ".join(f"{k.replace('_', ' ')} {faces[k]['changed']}" for k in kinds
                            if faces[k]["changed"])
        print(f"{what}: {tot['faces']} asked, {tot['exact']} decided "
              f"exactly, {tot['z3']} by z3, {tot['undecided']} undecided"
              + (f"; changed: {changed}" if changed else ""), file=out)
    print("L_over over-approximates the cells that reach W_under with probability 0 (Sec. 4.5): "
          "it may overlap W_over, and is every cell when W_under is empty", file=out)
    if "probability" in s:
        print_probability(s["probability"], out)
    t, c = s["times"], s.get("cpu_times", {})
    print("times (wall / CPU): " + ", ".join(
        f"{k} {v:.2f}s" + (f"/{c[k]:.2f}s" if k in c else "") for k, v in t.items())
          + f"; peak memory {s['peak_memory_mb']:.0f} MB", file=out)


def print_spec(spec: dict, out) -> None:
    """The automaton and product lines of a product run's summary (SPEC §11)."""
    p = spec["product"]
    print(f"automaton ({spec['origin']}): {spec['automaton_states']} states, priorities "
          f"{spec['priorities']}, propositions {spec['aps']}; product {spec['product_states']} "
          f"states: W_under {p.get('w_under')}, W_over {p.get('w_over')}, L_over "
          f"{p.get('l_over')}, worst-case {p.get('worst_case')}", file=out)


def print_probability(p: dict, out=None) -> None:
    """The step-two lines of the summary (SPEC §9): how the iteration ended, the bound's
    distribution outside W̲, and plainly whether it says anything."""
    out = sys.stdout if out is None else out
    dens = p.get("density") or {}
    name = dens.get("density", "given bounds") if isinstance(dens, dict) else "given bounds"
    per_it = p.get("cpu_per_iteration")
    print(f"step two (P(reach W_under) lower bound, SPEC §9): density {name}, "
          f"{p['iterations']} iterations (cap {p['max_iterations']}), residual "
          f"{p['residual']:.2e} {'<' if p['converged'] else '>='} tolerance {p['tolerance']:g}"
          + (f", {1000 * per_it:.1f} ms CPU per iteration" if per_it is not None else ""),
          file=out)
    if not p["converged"]:
        print("  the iteration cap stopped it before the tolerance: the bound is still sound, "
              "only less tight (raise --max-iterations)", file=out)
    q = p["quantiles_band"]
    if p["band_cells"]:
        print(f"  outside W_under and L_over ({p['band_cells']} cells): V quantiles "
              + ", ".join(f"{k} {floor_text(v)}" for k, v in q.items())   # (bounds: down)
              + f"; V > 0 on {p['cells_v_positive']} cells; volume with V >= 0.5: "
              f"{floor_text(p['volume_v_ge_0.5'])}, V >= 0.9: {floor_text(p['volume_v_ge_0.9'])}",
              file=out)
    else:
        print("  no cell outside W_under and L_over: nothing to bound", file=out)
    if p["band_cells"] and not p["informative"]:
        width = p.get("noise_width_in_cells")
        print(f"  the bound is NOT informative: its median outside W_under and L_over is "
              f"{floor_text(q['q50'])} < 0.01 — eta is too coarse for the noise"
              + (f" (the noise box is {width} cells wide; the bound needs eta much smaller "
                 "than D: try a smaller --eta)" if width else ""), file=out)
