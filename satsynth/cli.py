"""The ``satsynth`` command line: run, simulate, plot, and the commands of the plug-in modules.

Exit codes: 0 success, 2 bad input (one message naming the field and the fix), 1 internal or
solver failure. A plug-in module contributes commands through ``register_cli(subparsers)``;
each command sets ``func(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from .errors import SolverFailure, SpecError

PLUGINS = ("satsynth.formula_api", "satsynth.z3check", "satsynth.crosscheck", "satsynth.scots")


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
    from .spec import load
    from .system import System
    s = load(args.spec)
    eta = getattr(args, "eta", None)
    if eta:
        if not isinstance(s, System):
            raise SpecError("--eta", "a finite abstraction has no grid", "drop --eta")
        s = s.with_eta(eta)
    return s


def add_spec_args(p, eta=True, backend=True):
    p.add_argument("spec", help="a system or finite-abstraction TOML file (see examples/)")
    if eta:
        p.add_argument("--eta", type=float, nargs="+", metavar="E",
                       help="cell size: one value for every dimension, or one per dimension")
    if backend:
        from .algebra import backend_names
        p.add_argument("--backend", default="explicit", choices=backend_names(),
                       help="set-algebra backend (default: explicit)")


def _fmt_table(rows, headers) -> str:
    cols = [max([len(str(h))] + [len(str(r[i])) for r in rows]) for i, h in enumerate(headers)]
    line = "  ".join(str(h).ljust(c) for h, c in zip(headers, cols))
    sep = "  ".join("-" * c for c in cols)
    body = "\n".join("  ".join(str(v).ljust(c) for v, c in zip(r, cols)) for r in rows)
    return f"{line}\n{sep}\n{body}"


def print_summary(s: dict, out=None):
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
    print(_fmt_table(rows, ("set", "cells", "of all")), file=out)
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


# -- commands ---------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from . import io, pipeline
    from .system import System
    spec = load_spec(args)
    prog = Progress(False if args.quiet else None)
    if args.verify_reach:
        from .z3check import verify_before_run
        if not isinstance(spec, System):
            raise SpecError("--verify-reach", "a finite abstraction has no dynamics to verify",
                            "drop --verify-reach")
        import io as _io
        if not verify_before_run(spec, timeout=args.timeout, jobs=args.jobs,
                                 progress=prog.bar("verify-reach"),
                                 out=_io.StringIO() if args.quiet else None):
            print("satsynth: verify-reach found boxes it could not prove; not synthesising",
                  file=sys.stderr)
            return 1
    r = pipeline.run(spec, backend=args.backend, warm_start=not args.cold,
                     progress=prog.fixpoint, abstraction_progress=prog.bar("abstraction"),
                     tighten=args.tighten, extras=args.all_sets,
                     tighten_options={"timeout": args.timeout, "jobs": args.jobs,
                                      "where": args.tighten_where})
    prog.done()
    s = r.summary()
    if not args.quiet:
        print_summary(s)
    out = Path(args.out) if args.out else Path("runs") / s["name"]
    io.save_run(r, out, save_abstraction_file=args.save_abstraction)
    if not args.quiet:
        print(f"wrote {out}/summary.json, sets.npz, controller.npz"
              + (", abstraction.npz" if args.save_abstraction else ""))
    return 0


def _controller_for(args, spec):
    """The controller of --run DIR, or a fresh synthesis."""
    from . import io, pipeline
    if args.run:
        c = io.load_controller(Path(args.run) / "controller.npz")
        sets, grid = io.load_sets(Path(args.run) / "sets.npz")
        if grid is not None and grid != spec.grid:
            raise SpecError("--run", f"the run's grid {list(grid.n)} differs from the spec's "
                            f"{list(spec.grid.n)}", "pass the same --eta as for the run")
        return c, sets
    r = pipeline.run(spec, backend=getattr(args, "backend", "explicit"), extras=False)
    return r.controller, r.sets


def _initial_states(args, spec, sets, rng):
    if args.x0:
        try:
            x0 = np.array([[float(v) for v in s.split(",")] for s in args.x0])
        except ValueError:
            raise SpecError("--x0", "expected comma-separated numbers", "e.g. --x0 -2,1") from None
        if x0.shape[1] != spec.dim:
            raise SpecError("--x0", f"{x0.shape[1]} coordinates for a {spec.dim}-dimensional state",
                            f"give {spec.dim} numbers")
        return x0
    ids = np.flatnonzero(sets["w_under"])
    if len(ids) == 0:
        raise SpecError("--samples", "W_under is empty: there is no state to start from",
                        "give --x0 or a finer grid")
    pick = rng.choice(ids, size=args.samples, replace=True)
    lo, hi = spec.grid.cell_box(pick)
    return lo + (hi - lo) * rng.random(lo.shape)


def simulate_cmd(args):
    from .controller import simulate
    from .system import System
    spec = load_spec(args)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction cannot be simulated", "give a system spec")
    ctrl, sets = _controller_for(args, spec)
    rng = np.random.default_rng(args.seed)
    x0 = _initial_states(args, spec, sets, rng)
    states, used, status = simulate(spec, ctrl, x0, args.steps, seed=args.seed)
    cells = spec.grid.cell_of(np.nan_to_num(states, nan=np.inf).reshape(-1, spec.dim)).reshape(states.shape[:2])
    in_b = np.where(cells >= 0, sets["b_under"][np.maximum(cells, 0)], False)
    in_w = np.where(cells >= 0, sets["w_under"][np.maximum(cells, 0)], False)
    return spec, states, used, status, in_b, in_w


def cmd_simulate(args) -> int:
    spec, states, used, status, in_b, in_w = simulate_cmd(args)
    rows = []
    for k in range(states.shape[1]):
        alive = ~np.isnan(states[:, k, 0])
        visits = int(in_b[:, k].sum())
        rows.append((k, ",".join(f"{v:.3f}" for v in states[0, k]), int(alive.sum()) - 1, status[k],
                     visits, f"{100 * in_w[alive, k].mean():.0f}%"))
    print(_fmt_table(rows, ("traj", "x0", "steps", "status", "visits to B", "time in W_under")))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out, states=states, inputs=used, status=status.astype(str))
        print(f"wrote {out}")
    return 0


def cmd_plot(args) -> int:
    from .controller import simulate
    from .plot import plot_run
    from .system import System
    try:
        dims = [int(d) for d in args.dims.split(",")]
    except ValueError:
        dims = []
    spec = load_spec(args)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction has no geometry to plot", "give a system spec")
    if len(dims) != 2 or not all(0 <= d < spec.dim for d in dims) or dims[0] == dims[1]:
        raise SpecError("--dims", f"{args.dims!r} is not two distinct dimensions of 0..{spec.dim - 1}",
                        "e.g. --dims 0,1")
    ctrl, sets = _controller_for(args, spec)    # synthesise once (or load --run)
    states = None
    if args.x0 or (args.trajectories > 0 and sets["w_under"].any()):
        args.samples = args.trajectories
        x0 = _initial_states(args, spec, sets, np.random.default_rng(args.seed))
        states = simulate(spec, ctrl, x0, args.steps, seed=args.seed)[0]
    elif args.trajectories > 0:
        print("W_under is empty: no trajectory to draw (give --x0 to draw one anyway)")
    out = Path(args.output)
    plot_run(spec, sets, states, dims, out)
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="satsynth", description=(
        "Synthesise controllers that make a stochastic system visit a target infinitely often "
        "with probability 1 (Majumdar, Mallik, Soudjani, HSCC 2020)."))
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    p.add_argument("-v", "--verbose", action="store_true", help="log fixpoint entry and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", help="abstraction, W_over, W_under, controller, L_over; summary",
                       description="Compute the abstraction, the fixed points of SPEC §4 and "
                       "the controller; print a summary and write DIR/summary.json, sets.npz, "
                       "controller.npz.")
    add_spec_args(r)
    r.add_argument("--out", metavar="DIR", help="output directory (default runs/NAME)")
    r.add_argument("--cold", action="store_true", help="start W_under from all cells instead "
                   "of warm-starting from W_over (same result, more work)")
    r.add_argument("--verify-reach", action="store_true",
                   help="prove every reachable box with z3 first; refuse to synthesise on failure")
    r.add_argument("--tighten", action="store_true", help="shrink Φ by z3-certified bisection "
                   "(see --tighten-where) and build the abstraction from the certified boxes")
    r.add_argument("--tighten-where", choices=("useful", "all"), default="useful",
                   help="tighten only the (cell, input) pairs whose successors could change "
                   "(default), or every pair")
    r.add_argument("--timeout", type=float, default=10.0, help="z3 seconds per query (default 10)")
    r.add_argument("--jobs", type=int, default=0, help="processes for z3 (default: all cores)")
    r.add_argument("--save-abstraction", action="store_true", help="also write abstraction.npz")
    r.add_argument("--all-sets", action="store_true", help="also compute the almost-sure and "
                   "worst-case reach sets (another nested fixed point: about doubles the time)")
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    r.set_defaults(func=cmd_run)

    for name, fn, hlp in (("simulate", cmd_simulate, "closed-loop trajectories under C(s) = Ĉ(Q(s))"),
                          ("plot", cmd_plot, "PNG of W_under, W_over minus W_under, target, "
                           "obstacles and trajectories")):
        s = sub.add_parser(name, help=hlp, description=hlp)
        add_spec_args(s)
        s.add_argument("--run", metavar="DIR", help="use the controller of a previous "
                       "`satsynth run` (default: synthesise now)")
        s.add_argument("--x0", action="append", metavar="X1,X2,..",
                       help="an initial state (repeatable); default: sampled from W_under")
        s.add_argument("--steps", type=int, default=200, help="time steps (default 200)")
        s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
        if name == "simulate":
            s.add_argument("--samples", type=int, default=5,
                           help="number of sampled initial states (default 5)")
            s.add_argument("--out", metavar="FILE.npz", help="save the trajectories")
        else:
            s.add_argument("--trajectories", type=int, default=1,
                           help="sampled trajectories to draw (default 1)")
            s.add_argument("--dims", default="0,1", help="the two dimensions to draw (default 0,1)")
            s.add_argument("-o", "--output", default="satsynth.png", help="PNG file")
        s.set_defaults(func=fn)

    for mod in PLUGINS:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name == mod:
                continue
            raise
        if hasattr(m, "register_cli"):
            m.register_cli(sub)
    return p


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except SpecError as exc:
        print(f"satsynth: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:   # argparse: --help (0) or a usage error (2); main returns codes
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    logging.basicConfig(level=logging.DEBUG if args.debug else
                        logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    for k in ("steps", "samples", "trajectories", "jobs"):
        v = getattr(args, k, None)
        if v is not None and v < 0:
            print(f"satsynth: error: --{k}: must not be negative — give a number >= 0",
                  file=sys.stderr)
            return 2
    try:
        return int(args.func(args) or 0)
    except SpecError as exc:
        print(f"satsynth: error: {exc}", file=sys.stderr)
        return 2
    except SolverFailure as exc:
        print(f"satsynth: solver failure: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("satsynth: interrupted", file=sys.stderr)
        return 1
    except Exception as exc:
        if args.debug:
            raise
        print(f"satsynth: internal error: {type(exc).__name__}: {exc} (rerun with --debug for "
              "the traceback, and please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
