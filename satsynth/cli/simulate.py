"""``satsynth simulate`` and ``satsynth plot``: the closed loop ``s⁺ = f(s, C(s)) + w`` and the
paper's Fig. 3 (SPEC §5)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..formats import manifest
from ..formats.atomic import atomic_file
from ..model.system import System
from ..plot import plot_run
from ..synthesis import pipeline, resources
from ..synthesis.controller import simulate
from .common import Progress, add_spec_args, check_memory, fmt_table, load_spec
from .paths import SAFE_NAME, check_output_file

#: the figure formats ``plot -o`` may name by suffix (matplotlib's, without the exotic ones)
PLOT_FORMATS = (".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif",
                ".tiff", ".webp")


def _system(args) -> System:
    """The spec of ``args`` (no memory check yet: the η may come from ``--run``)."""
    spec = load_spec(args, memory=False)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction has no states to "
                        + ("simulate" if args.command == "simulate" else "plot"),
                        "give a system spec")
    return spec


def _spec_and_controller(args, spec: System):
    """The spec (on the run's grid with ``--run``: η is taken from the run), its controller
    and sets: those of ``--run DIR`` (verified, and refused if of another spec), or a fresh
    synthesis (its memory checked first)."""
    if args.run:
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run")
        return run.system, run.controller(), run.sets()
    check_memory(args, spec)
    r = pipeline.run(spec, backend=getattr(args, "backend", "explicit"), extras=False)
    return spec, r.controller, r.sets


def _parse_x0(args, spec):
    if not args.x0:
        return None
    try:
        x0 = [[float(v) for v in s.split(",")] for s in args.x0]
    except ValueError:
        raise SpecError("--x0", "expected comma-separated numbers", "e.g. --x0 -2,1") from None
    for row in x0:
        if len(row) != spec.dim:
            raise SpecError("--x0", f"{len(row)} coordinates for a {spec.dim}-dimensional state",
                            f"give {spec.dim} numbers")
        if not all(math.isfinite(v) for v in row):
            raise SpecError("--x0", f"{row} is not a point (NaN or infinite coordinate)",
                            "give finite numbers")
    return np.array(x0)


def _initial_states(args, spec, sets, rng, x0=None):
    if x0 is not None:
        return x0
    ids = np.flatnonzero(sets["w_under"])
    if len(ids) == 0:
        raise SpecError("--samples", "W_under is empty: there is no state to start from",
                        "give --x0 or a finer grid")
    pick = rng.choice(ids, size=args.samples, replace=True)
    lo, hi = spec.grid.cell_box(pick)
    return lo + (hi - lo) * rng.random(lo.shape)


def _check_trajectories(args, spec, count: int) -> None:
    """Refuse trajectories that will not fit in memory (``--steps`` × trajectories)."""
    text = getattr(args, "memory_limit", None)
    budget = resources.parse_size(text) if text is not None else resources.available_memory()
    need = resources.trajectory_bytes(args.steps, count, spec.dim)
    if budget is not None and need > budget:
        most = max(1, budget // max(1, resources.trajectory_bytes(1, count, spec.dim)))
        raise SpecError("--steps", f"{args.steps:,} steps of {count} trajectories need about "
                        f"{resources.fmt_bytes(need)}, more than the {resources.fmt_bytes(budget)} "
                        f"{'allowed' if text is not None else 'available'}",
                        f"give at most about --steps {most:,}, fewer trajectories, or "
                        "--memory-limit")


def simulate_cmd(args, count: int | None = None):
    """Load, synthesise or read the controller, simulate: (spec, states, inputs, status, in B̲,
    in W̲)."""
    spec = _system(args)
    x0 = _parse_x0(args, spec)
    _check_trajectories(args, spec, len(x0) if x0 is not None else (count or args.samples))
    spec, ctrl, sets = _spec_and_controller(args, spec)
    rng = np.random.default_rng(args.seed)
    x0 = _initial_states(args, spec, sets, rng, x0)
    prog = Progress()
    states, used, status = simulate(spec, ctrl, x0, args.steps, seed=args.seed,
                                    progress=prog.bar("simulate") if args.steps >= 1000 else None)
    prog.done()
    cells = spec.grid.cell_of(np.nan_to_num(states, nan=np.inf).reshape(-1, spec.dim)).reshape(states.shape[:2])
    in_b = np.where(cells >= 0, sets["b_under"][np.maximum(cells, 0)], False)
    in_w = np.where(cells >= 0, sets["w_under"][np.maximum(cells, 0)], False)
    return spec, states, used, status, in_b, in_w


def cmd_simulate(args) -> int:
    """Closed-loop trajectories and their table (visits to B, time in W̲)."""
    out = check_output_file(args.out, "--out", [args.spec]) if args.out is not None else None
    spec, states, used, status, in_b, in_w = simulate_cmd(args)
    rows = []
    for k in range(states.shape[1]):
        alive = ~np.isnan(states[:, k, 0])
        visits = int(in_b[:, k].sum())
        rows.append((k, ",".join(f"{v:.3f}" for v in states[0, k]), int(alive.sum()) - 1, status[k],
                     visits, f"{100 * in_w[alive, k].mean():.0f}%"))
    print(fmt_table(rows, ("traj", "x0", "steps", "status", "visits to B", "time in W_under")))
    if out is not None:
        with atomic_file(out) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, states=states, inputs=used, status=status.astype(str))
        print(f"wrote {out}")
    return 0


def _plot_path(args) -> Path:
    """The file ``plot -o`` really writes: ``DIR/NAME.png`` for a directory, a ``.png`` suffix
    added to a name without one; a suffix matplotlib cannot write is refused."""
    p = Path(args.output)
    if p.is_dir():
        name = Path(args.spec).stem
        p = p / f"{name if SAFE_NAME.fullmatch(name) else 'satsynth'}.png"
    elif p.suffix == "":
        p = p.with_name(p.name + ".png")
    if p.suffix.lower() not in PLOT_FORMATS:
        raise SpecError("-o", f"{p.suffix!r} is not a figure format", "end the file name with "
                        + ", ".join(PLOT_FORMATS[:4]) + ", ...")
    return check_output_file(str(p), "-o", [args.spec])


def cmd_plot(args) -> int:
    """The paper's Fig. 3 as a PNG (plot.py)."""
    try:
        dims = [int(d) for d in args.dims.split(",")]
    except ValueError:
        dims = []
    out = _plot_path(args)
    spec = _system(args)
    if len(dims) != 2 or not all(0 <= d < spec.dim for d in dims) or dims[0] == dims[1]:
        raise SpecError("--dims", f"{args.dims!r} is not two distinct dimensions of 0..{spec.dim - 1}",
                        "e.g. --dims 0,1")
    x0 = _parse_x0(args, spec)
    _check_trajectories(args, spec, len(x0) if x0 is not None else args.trajectories)
    spec, ctrl, sets = _spec_and_controller(args, spec)    # synthesise once (or load --run)
    states = None
    if args.x0 or (args.trajectories > 0 and sets["w_under"].any()):
        args.samples = args.trajectories
        x0 = _initial_states(args, spec, sets, np.random.default_rng(args.seed), x0)
        states = simulate(spec, ctrl, x0, args.steps, seed=args.seed)[0]
    elif args.trajectories > 0:
        print("W_under is empty: no trajectory to draw (give --x0 to draw one anyway)")
    with atomic_file(out) as tmp:
        plot_run(spec, sets, states, dims, tmp)
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    """The ``simulate`` and ``plot`` commands."""
    for name, fn, hlp in (("simulate", cmd_simulate, "closed-loop trajectories under C(s) = Ĉ(Q(s))"),
                          ("plot", cmd_plot, "PNG of W_under, W_over minus W_under, target, "
                           "obstacles and trajectories")):
        s = sub.add_parser(name, help=hlp, description=hlp)
        add_spec_args(s)
        s.add_argument("--run", metavar="DIR", help="use the controller of a previous "
                       "`satsynth run` of this spec (its η: no --eta needed; default: "
                       "synthesise now)")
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
            s.add_argument("-o", "--output", default="satsynth.png", help="PNG file (or a "
                           "directory: DIR/NAME.png; another suffix such as .pdf or .svg picks "
                           "that format)")
        s.set_defaults(func=fn)
