"""``satsynth simulate --probability``: the step-two bound against the simulated closed loop
(SPEC §9; :mod:`satsynth.synthesis.reach_check`). Kept apart from ``simulate``'s own code."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..formats import runs
from ..formats.probability import load_probability
from ..model.system import System
from ..synthesis import pipeline
from ..synthesis.controller import Controller
from ..synthesis.reach_check import reach_frequency, start_states
from ..synthesis.value import DEFAULT_TOLERANCE
from .common import face_decider, fmt_table, load_spec


def add_simulate_args(s) -> None:
    """The options of ``simulate --probability``."""
    s.add_argument("--probability", action="store_true", help="check step two: from K states "
                   "drawn in the cells with 0 < V < 1, the frequency of reaching W_under "
                   "against the bound V (noise from the declared density)")
    s.add_argument("--states", type=int, default=200, help="K start states (default 200)")
    s.add_argument("--runs", type=int, default=200, help="runs per start state (default 200)")
    s.add_argument("--horizon", type=int, default=1000,
                   help="steps per run before it counts as not reached (default 1000)")
    s.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE,
                   help="step two's tolerance when it is computed now (default 1e-06)")


def _step_two(args, spec: System):
    """(controller with its step-two table, W̲ mask, v_lower) of --run DIR or a fresh run."""
    if args.run:
        d = Path(args.run)
        if not (d / "probability.npz").exists():
            raise SpecError("--run", f"{d} has no probability.npz",
                            "run `satsynth run SPEC --probability` first")
        ctrl = runs.load_controller(d / "controller.npz")
        sets, grid = runs.load_sets(d / "sets.npz")
        pr, pgrid = load_probability(d / "probability.npz")
        for g in (grid, pgrid):
            if g is not None and g != spec.grid:
                raise SpecError("--run", f"the run's grid {list(g.n)} differs from the spec's "
                                f"{list(spec.grid.n)}", "pass the same --eta as for the run")
        ctrl = Controller(ctrl.grid, ctrl.inputs, ctrl.table, pr.table)
        return ctrl, sets["w_under"], pr.v_lower
    r = pipeline.run(spec, backend=getattr(args, "backend", "explicit"), extras=False,
                     probability=True, tolerance=args.tolerance,
                     face_decider=face_decider(spec, args))
    if r.probability is None:
        raise SpecError("--probability", "step two did not run", "report this")
    return r.controller, r.sets["w_under"], r.probability.v_lower


def cmd_simulate_probability(args) -> int:
    """Per start state and in aggregate: the empirical frequency of reaching W̲ against V."""
    spec = load_spec(args)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction cannot be simulated", "give a system spec")
    for k in ("states", "runs", "horizon"):
        if getattr(args, k) < 1:
            raise SpecError(f"--{k}", "must be at least 1", "give a positive number")
    ctrl, w_under, v = _step_two(args, spec)
    rng = np.random.default_rng(args.seed)
    if args.x0:
        try:
            x0 = np.array([[float(c) for c in s.split(",")] for s in args.x0])
        except ValueError:
            raise SpecError("--x0", "expected comma-separated numbers", "e.g. --x0 -2,1") from None
        if x0.shape[1] != spec.dim:
            raise SpecError("--x0", f"{x0.shape[1]} coordinates for a {spec.dim}-dimensional "
                            "state", f"give {spec.dim} numbers")
    else:
        x0 = start_states(spec, v, args.states, rng)
        if len(x0) == 0:
            print("no cell has 0 < V < 1: nothing to compare (V is 1 on W_under, 0 elsewhere)")
            return 0
    chk = reach_frequency(spec, ctrl, w_under, v, x0, runs=args.runs, horizon=args.horizon,
                          seed=args.seed)
    sd = np.sqrt(chk.v * (1 - chk.v) / chk.runs)
    rows = [(k, ",".join(f"{c:.3f}" for c in chk.x0[k]), f"{chk.v[k]:.4f}",
             f"{chk.frequency[k]:.3f}", f"{chk.v[k] - 3 * sd[k]:.4f}",
             "BELOW" if chk.below[k] else "") for k in range(len(chk.v))]
    print(fmt_table(rows, ("state", "x0", "V (bound)", "frequency", "V - 3 sigma", "")))
    s = chk.summary()
    print(f"{s['states']} start states x {s['runs']} runs, horizon {s['horizon']} "
          f"({s['unfinished_runs']} runs undecided at the horizon, counted as not reached): "
          f"mean V {s['mean_v']:.4f}, mean frequency {s['mean_frequency']:.4f}, median gap "
          f"{s['median_gap']:.4f}; below V - 3 sigma: {100 * s['fraction_below_v_minus_3sigma']:.2f}% "
          "of the states (expected about 0.13% by chance)")
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out, x0=chk.x0, v=chk.v, hits=chk.hits, runs=chk.runs,
                            horizon=chk.horizon)
        print(f"wrote {out}")
    bad = int(chk.below.sum())
    if bad > max(2, 0.01 * len(chk.v)):
        print(f"satsynth: {bad} start states fall clearly below their bound: that would be a "
              "soundness bug — please report it", flush=True)
        return 1
    return 0
