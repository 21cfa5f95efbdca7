"""``satsynth simulate --probability``: the step-two bound against the simulated closed loop
(SPEC §9; :mod:`satsynth.synthesis.reach_check`). Kept apart from ``simulate``'s own code."""
from __future__ import annotations


import numpy as np

from ..errors import InternalError, SpecError
from ..formats import manifest
from ..formats.atomic import atomic_file
from ..model.literals import floor_text
from ..model.system import System
from ..synthesis import pipeline
from ..synthesis.controller import Controller
from ..synthesis.memory_controller import MemoryController
from ..synthesis.reach_check import reach_frequency, start_states
from ..synthesis.value import DEFAULT_TOLERANCE
from .common import check_trajectories, double_option, face_decider, fmt_table, load_spec
from .finest import on_finest_grid
from .starts import parse_x0
from .paths import check_output_file


def add_simulate_args(s) -> None:
    """The options of ``simulate --probability``."""
    s.add_argument("--probability", action="store_true", help="check step two: from K states "
                   "drawn in the cells with 0 < V < 1, the frequency of reaching W_under "
                   "against the bound V (noise from the declared density)")
    s.add_argument("--states", type=int, default=200, help="K start states (default 200)")
    s.add_argument("--runs", type=int, default=200, help="runs per start state (default 200)")
    s.add_argument("--horizon", type=int, default=1000,
                   help="steps per run before it counts as not reached (default 1000)")
    s.add_argument("--tolerance", type=double_option("--tolerance"), default=DEFAULT_TOLERANCE,
                   help="step two's tolerance when it is computed now (default 1e-06)")


def _step_two(args, spec: System):
    """(spec, controller with its step-two table, W̲, V, V from the start, memory) of --run
    DIR (verified through its manifest, of this spec; η taken from the run; a refined run on
    its finest grid, :mod:`.finest`) or of a fresh run.
    A Büchi run: W̲ and V per cell, V from the start is V, no memory. A product run (SPEC §11
    with §9): W̲ and V are the product arrays ``(|Q|, cells)``, V from the start the
    cell-level bound ``min_{v ∈ Labels(x)} V(x, δ(q_init, v))`` (it picks the start cells),
    and ``memory`` the controller with memory, step two's ``table_product`` outside W̲."""
    if args.run:
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run",
                                refined=True)
        pr = run.probability()
        system = run.system or spec
        aut = run.automaton()
        if run.partition() is not None:   # a refined run, on its finest grid (cli/finest.py)
            fr = on_finest_grid(run, system)
            system, ctrl, product_sets, w_under = (fr.system, fr.controller, fr.product_sets,
                                                   fr.sets["w_under"])
            if fr.probability is None:
                raise InternalError("a run with probability.npz read without it")
            pr = fr.probability
        else:
            ctrl = run.controller()
            ctrl = Controller(ctrl.grid, ctrl.inputs, ctrl.table, pr.table, ctrl.input_product)
            product_sets = run.product_sets() if aut is not None else {}
            w_under = run.sets()["w_under"]
    else:
        r = pipeline.run(spec, backend=getattr(args, "backend", "explicit"), extras=False,
                         probability=True, tolerance=args.tolerance,
                         face_decider=face_decider(spec, args))
        if r.probability is None:
            raise InternalError("step two did not run although it was asked for")
        system, ctrl, pr, aut = spec, r.controller, r.probability, r.automaton
        product_sets, w_under = r.product_sets, r.sets["w_under"]
    if aut is None:
        return system, ctrl, w_under, pr.v_lower, pr.v_lower, None
    if pr.v_product is None or pr.table_product is None:
        raise SpecError("--run", "its probability.npz has no product arrays (v_product)",
                        "rerun `satsynth run --probability`")
    if system.omega is None:      # (a product run is of a spec with [spec]: checked above)
        raise InternalError("a product run without the spec's [spec]")
    memory = MemoryController.of(ctrl, aut, system.omega.label_map(), pr.table_product)
    return (system, ctrl, np.asarray(product_sets["w_under_product"], dtype=bool),
            pr.v_product, pr.v_lower, memory)


def cmd_simulate_probability(args) -> int:
    """Per start state and in aggregate: the empirical frequency of reaching W̲ against V."""
    spec = load_spec(args, memory=not args.run)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction cannot be simulated", "give a system spec")
    for k in ("states", "runs", "horizon"):
        if getattr(args, k) < 1:
            raise SpecError(f"--{k}", "must be at least 1", "give a positive number")
    if getattr(args, "json", False):
        raise SpecError("--json", "simulate --probability prints a table only",
                        "drop --json (the per-state figures can be saved with --out FILE.npz)")
    x0 = parse_x0(args, spec)
    # all runs of all start states are simulated side by side (a few arrays per step, so the
    # horizon costs nothing): one run per start state must fit, then --runs of them
    starts = len(x0) if x0 is not None else args.states
    check_trajectories(args, spec.dim, starts, 8, "--x0" if x0 is not None else "--states",
                       steps_option=None)
    check_trajectories(args, spec.dim, starts * args.runs, 8, "--runs", steps_option=None,
                       per=starts)
    npz = check_output_file(args.out, "--out", [args.spec]) if args.out is not None else None
    spec, ctrl, w_under, v, v_start, memory = _step_two(args, spec)
    rng = np.random.default_rng(args.seed)
    if x0 is None:   # (a product run: the cells whose bound from the start is in (0, 1))
        x0 = start_states(spec, v_start, args.states, rng)
        if len(x0) == 0:
            print("no cell has 0 < V < 1: nothing to compare (V is 1 on W_under, 0 elsewhere)")
            return 0
    chk = reach_frequency(spec, ctrl, w_under, v, x0, runs=args.runs, horizon=args.horizon,
                          seed=args.seed, memory=memory)
    sd = np.sqrt(chk.v * (1 - chk.v) / chk.runs)
    rows = [(k, ",".join(f"{c:.3f}" for c in chk.x0[k]), floor_text(chk.v[k]),   # (bounds:
             f"{chk.frequency[k]:.3f}", floor_text(chk.v[k] - 3 * sd[k]),      # down)
             "BELOW" if chk.below[k] else "") for k in range(len(chk.v))]
    print(fmt_table(rows, ("state", "x0", "V (bound)", "frequency", "V - 3 sigma", "")))
    s = chk.summary()
    print(f"{s['states']} start states x {s['runs']} runs, horizon {s['horizon']} "
          f"({s['unfinished_runs']} runs undecided at the horizon, counted as not reached): "
          f"mean V {floor_text(s['mean_v'])}, mean frequency {s['mean_frequency']:.4f}, median gap "
          f"{s['median_gap']:.4f}; below V - 3 sigma: {100 * s['fraction_below_v_minus_3sigma']:.2f}% "
          "of the states (expected about 0.13% by chance)")
    if npz is not None:
        with atomic_file(npz) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, x0=chk.x0, v=chk.v, hits=chk.hits, runs=chk.runs,
                                horizon=chk.horizon)
        print(f"wrote {npz}")
    bad = int(chk.below.sum())
    if bad > max(2, 0.01 * len(chk.v)):
        print(f"satsynth: {bad} start states fall clearly below their bound: that would be a "
              "soundness bug — please report it", flush=True)
        return 1
    return 0
