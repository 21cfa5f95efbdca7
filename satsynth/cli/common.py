"""What every command shares: loading a spec with ``--eta`` (and the memory guard), the spec
arguments, progress on stderr, plain-text tables and the run summary.
"""
from __future__ import annotations

import sys
import time

from ..abstraction.finite import load
from ..algebra.protocol import backend_names
from ..errors import SpecError
from ..model.system import System
from ..synthesis import resources


# -- progress ---------------------------------------------------------------------------------
class Progress:
    """A one-line progress display on stderr, only when it is a terminal."""

    def __init__(self, enabled: bool | None = None):
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = 0.0

    def bar(self, label: str):
        def update(done, total):
            if not self.enabled:
                return
            now = time.monotonic()
            if done < total and now - self._last < 0.1:
                return
            self._last = now
            width = 30
            frac = done / total if total else 1.0
            fill = int(frac * width)
            sys.stderr.write(f"\r{label} [{'#' * fill}{'.' * (width - fill)}] {100 * frac:5.1f}%")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        return update

    def fixpoint(self, name, outer, inner, size):
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1:
            return
        self._last = now
        sys.stderr.write(f"\r{name}: outer {outer}, inner {inner}, |Y| = {size}          ")
        sys.stderr.flush()

    def done(self):
        if self.enabled:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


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
        p.add_argument("--eta", type=float, nargs="+", metavar="E",
                       help="cell size: one value for every dimension, or one per dimension")
    if backend:
        p.add_argument("--backend", default="explicit", choices=backend_names(),
                       help="set-algebra backend (default: explicit)")
    add_memory_arg(p)


def add_memory_arg(p) -> None:
    """``--memory-limit SIZE``: the memory budget of the command."""
    p.add_argument("--memory-limit", metavar="SIZE", help="memory budget, e.g. 4G or 512M "
                   "(default: the memory available); a run estimated to need more is refused "
                   "before it starts")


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
    for key, label in (("b_under", "B_under (target, inside)"), ("b_over", "B_over (target, meets)"),
                       ("w_over", "W_over  (eq. 5)"), ("w_under", "W_under (eq. 4)"),
                       ("l_over", "L_over  (Sec. 4.5)"), ("worst_case", "worst-case Büchi"),
                       ("almost_sure_reach", "almost-sure reach"),
                       ("worst_case_reach", "worst-case reach")):
        if key in s:
            rows.append((label, s[key], f"{100 * s[key] / cells:.1f}%" if cells else "-"))
    print(f"{s['name']}: {cells} cells" + (f" (grid {s['grid_n']}, eta {s['eta']})"
                                           if s.get("grid_n") else "")
          + f", {s['inputs']} inputs, backend {s['backend']}", file=out)
    print(fmt_table(rows, ("set", "cells", "of all")), file=out)
    ratio = s["ratio"]
    print(f"lambda(W_under)/lambda(W_over) = {100 * ratio:.1f}%" if ratio is not None
          else "lambda(W_under)/lambda(W_over) = n/a (W_over is empty)", file=out)
    if s["w_under"] == 0:
        print("W_under is EMPTY: no almost-sure winning controller was found at this grid "
              "(try a finer --eta)", file=out)
    if s["worst_case"] == 0:
        print("the worst-case Büchi winning region is empty (noise treated as an adversary)",
              file=out)
    t, c = s["times"], s.get("cpu_times", {})
    print("times (wall / CPU): " + ", ".join(
        f"{k} {v:.2f}s" + (f"/{c[k]:.2f}s" if k in c else "") for k, v in t.items())
          + f"; peak memory {s['peak_memory_mb']:.0f} MB", file=out)
