"""``satsynth simulate`` and ``satsynth plot``: the closed loop ``s⁺ = f(s, C(s)) + w`` and the
paper's Fig. 3 (SPEC §5)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..formats import runs
from ..model.system import System
from ..plot import plot_run
from ..synthesis import pipeline
from ..synthesis.controller import simulate
from .common import add_face_args, add_spec_args, face_decider, fmt_table, load_spec


def _controller_for(args, spec):
    """The controller of --run DIR, or a fresh synthesis."""
    if args.run:
        c = runs.load_controller(Path(args.run) / "controller.npz")
        sets, grid = runs.load_sets(Path(args.run) / "sets.npz")
        if grid is not None and grid != spec.grid:
            raise SpecError("--run", f"the run's grid {list(grid.n)} differs from the spec's "
                            f"{list(spec.grid.n)}", "pass the same --eta as for the run")
        return c, sets
    r = pipeline.run(spec, backend=getattr(args, "backend", "explicit"), extras=False,
                     face_decider=face_decider(spec, args))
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
    """Load, synthesise or read the controller, simulate: (spec, states, inputs, status, in B̲,
    in W̲)."""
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
    """Closed-loop trajectories and their table (visits to B, time in W̲)."""
    spec, states, used, status, in_b, in_w = simulate_cmd(args)
    rows = []
    for k in range(states.shape[1]):
        alive = ~np.isnan(states[:, k, 0])
        visits = int(in_b[:, k].sum())
        rows.append((k, ",".join(f"{v:.3f}" for v in states[0, k]), int(alive.sum()) - 1, status[k],
                     visits, f"{100 * in_w[alive, k].mean():.0f}%"))
    print(fmt_table(rows, ("traj", "x0", "steps", "status", "visits to B", "time in W_under")))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out, states=states, inputs=used, status=status.astype(str))
        print(f"wrote {out}")
    return 0


def cmd_plot(args) -> int:
    """The paper's Fig. 3 as a PNG (plot.py)."""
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


def register(sub) -> None:
    """The ``simulate`` and ``plot`` commands."""
    for name, fn, hlp in (("simulate", cmd_simulate, "closed-loop trajectories under C(s) = Ĉ(Q(s))"),
                          ("plot", cmd_plot, "PNG of W_under, W_over minus W_under, target, "
                           "obstacles and trajectories")):
        s = sub.add_parser(name, help=hlp, description=hlp)
        add_spec_args(s)
        add_face_args(s)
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
