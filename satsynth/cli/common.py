"""What every command shares: loading a spec with ``--eta``, the spec arguments, progress on
stderr, plain-text tables and the run summary.
"""
from __future__ import annotations

import sys
import time

from ..abstraction.finite import load
from ..algebra.protocol import backend_names
from ..errors import SpecError
from ..model.system import System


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
def load_spec(args):
    """The spec of ``args.spec`` with ``--eta`` applied."""
    s = load(args.spec)
    eta = getattr(args, "eta", None)
    if eta:
        if not isinstance(s, System):
            raise SpecError("--eta", "a finite abstraction has no grid", "drop --eta")
        s = s.with_eta(eta)
    return s


def add_spec_args(p, eta=True, backend=True):
    """The positional spec and, optionally, ``--eta`` and ``--backend``."""
    p.add_argument("spec", help="a system or finite-abstraction TOML file (see examples/)")
    if eta:
        p.add_argument("--eta", type=float, nargs="+", metavar="E",
                       help="cell size: one value for every dimension, or one per dimension")
    if backend:
        p.add_argument("--backend", default="explicit", choices=backend_names(),
                       help="set-algebra backend (default: explicit)")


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
    if "probability" in s:
        print_probability(s["probability"], out)
    t, c = s["times"], s.get("cpu_times", {})
    print("times (wall / CPU): " + ", ".join(
        f"{k} {v:.2f}s" + (f"/{c[k]:.2f}s" if k in c else "") for k, v in t.items())
          + f"; peak memory {s['peak_memory_mb']:.0f} MB", file=out)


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
              + ", ".join(f"{k} {v:.4f}" for k, v in q.items())
              + f"; V > 0 on {p['cells_v_positive']} cells; volume with V >= 0.5: "
              f"{p['volume_v_ge_0.5']:.4g}, V >= 0.9: {p['volume_v_ge_0.9']:.4g}", file=out)
    else:
        print("  no cell outside W_under and L_over: nothing to bound", file=out)
    if p["band_cells"] and not p["informative"]:
        width = p.get("noise_width_in_cells")
        print(f"  the bound is NOT informative: its median outside W_under and L_over is "
              f"{q['q50']:.2g} < 0.01 — eta is too coarse for the noise"
              + (f" (the noise box is {width} cells wide; the bound needs eta much smaller "
                 "than D: try a smaller --eta)" if width else ""), file=out)
