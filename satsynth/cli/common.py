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
from ..verify.faces import z3_face_decider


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


def face_decider(spec, args=None):
    """The z3 decider of the faces exact evaluation cannot decide (SPEC §3;
    :mod:`satsynth.verify.faces`) for a system spec — every command that builds an abstraction
    passes it, so that they all build the same one; ``None`` for a finite abstraction or with
    ``--no-face-z3``."""
    if not isinstance(spec, System) or getattr(args, "no_face_z3", False):
        return None
    return z3_face_decider(spec)


def add_spec_args(p, eta=True, backend=True):
    """The positional spec and, optionally, ``--eta`` and ``--backend``."""
    p.add_argument("spec", help="a system or finite-abstraction TOML file (see examples/)")
    if eta:
        p.add_argument("--eta", type=float, nargs="+", metavar="E",
                       help="cell size: one value for every dimension, or one per dimension")
    if backend:
        p.add_argument("--backend", default="explicit", choices=backend_names(),
                       help="set-algebra backend (default: explicit)")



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
    faces = s.get("abstraction", {}).get("faces")
    if faces:
        kinds = [k for k in ("fo_layer", "fu_layer", "sink", "obstacle") if k in faces]
        tot = {c: sum(faces[k][c] for k in kinds) for c in ("faces", "exact", "z3", "undecided")}
        changed = ", ".join(f"{k.replace('_', ' ')} {faces[k]['changed']}" for k in kinds
                            if faces[k]["changed"])
        print(f"faces on grid lines (SPEC §3): {tot['faces']} asked, {tot['exact']} decided "
              f"exactly, {tot['z3']} by z3, {tot['undecided']} undecided"
              + (f"; changed: {changed}" if changed else ""), file=out)
    t, c = s["times"], s.get("cpu_times", {})
    print("times (wall / CPU): " + ", ".join(
        f"{k} {v:.2f}s" + (f"/{c[k]:.2f}s" if k in c else "") for k, v in t.items())
          + f"; peak memory {s['peak_memory_mb']:.0f} MB", file=out)
