"""``satsynth simulate`` and ``satsynth plot``: the closed loop ``s⁺ = f(s, C(s)) + w`` and the
figures of a run — the paper's Fig. 3, the controller, the probability bound (SPEC §5, §9)."""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..formats import manifest
from ..formats.atomic import atomic_file, output_kind
from ..model.geometry import Geometry
from ..model.system import System
from ..plot import figure, parse_view, write_figure
from ..synthesis import pipeline
from ..synthesis.controller import Controller, simulate
from ..synthesis.memory_controller import MemoryController, last_half_priority, simulate_memory
from .common import (add_face_args, add_json_arg, add_spec_args, check_memory, face_decider,
                     fmt_table, load_spec, print_json, progress_of, table_stream,
                     check_trajectories)
from .finest import on_finest_grid
from .starts import parse_x0
from .paths import SAFE_NAME, check_output_file
from .probability import add_simulate_args, cmd_simulate_probability


def _system(args) -> System:
    """The spec of ``args`` (no memory check yet: the η may come from ``--run``)."""
    spec = load_spec(args, memory=False)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction has no states to "
                        + ("simulate" if args.command == "simulate" else "plot"),
                        "give a system spec")
    return spec


def _controller_for(args, spec: System, prog=None):
    """(spec, controller, sets, backend, product, partition): those of ``--run DIR`` — verified
    through its manifest, refused if of another spec, and the spec put on the run's grid (η is
    taken from the run) — or of a fresh synthesis (its memory estimate is the caller's, before
    any work). ``product`` is None for a Büchi run; for a product run (SPEC §11) a dict with the
    ``automaton``, the product ``sets`` (|Q|, cells), and the step-two product arrays
    ``v_product`` / ``reach_product`` (SPEC §9) when the run has them. A refined run (issue 21)
    is seen on its finest grid: the spec on that grid, each fine cell with its partition
    cell's input and sets (the same ``C(s) = Ĉ(Q(s))``), and ``refined`` = the partition (for
    the cell edges) and the fine cells that are states; None for a uniform run."""
    if args.run:
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run",
                                refined=True)
        recorded = run.summary().get("backend") if run.has("summary.json") else None
        system = run.system if run.system is not None else spec
        part = run.partition()
        if part is not None:     # on its finest grid (cli/finest.py)
            fr = on_finest_grid(run, system)
            refined = {"partition": part, "valid": fr.valid, "v_lower":
                       None if fr.probability is None else fr.probability.v_lower}
            aut = run.automaton()      # a refined product run (SPEC §11): C(J, q) per fine cell
            product = None if aut is None else _product(aut, fr.product_sets, fr.probability)
            return fr.system, fr.controller, fr.sets, recorded, product, refined
        ctrl = run.controller()
        pr = run.probability() if run.has("probability.npz") else None
        if pr is not None:   # outside W̲ the step-two input (SPEC §9)
            ctrl.reach_table = pr.table
        aut = run.automaton()
        product = None if aut is None else _product(aut, run.product_sets(), pr)
        return system, ctrl, _complete_sets(run.sets(), system), recorded, product, None
    backend = str(getattr(args, "backend", None) or "explicit")
    r = pipeline.run(spec, backend=backend, extras=False,
                     progress=prog.fixpoint if prog else None,
                     abstraction_progress=prog.bar("abstraction") if prog else None,
                     face_decider=face_decider(spec, args))
    if prog:
        prog.done()
    product = None if r.automaton is None else _product(r.automaton, r.product_sets, None)
    return spec, r.controller, r.sets, backend, product, None


def _product(aut, sets: dict, pr) -> dict:
    """The product side of a run (SPEC §11; step two's product arrays, SPEC §9, if any)."""
    return {"automaton": aut, "sets": sets,
            "v_product": getattr(pr, "v_product", None),
            "reach_product": getattr(pr, "table_product", None)}


def _memory(spec: System, ctrl, product: dict) -> MemoryController:
    """The controller with memory of a product run on ``spec``'s label boxes (SPEC §11)."""
    if spec.omega is None:
        raise SpecError("spec", "the run is a product run but the spec has no [spec]",
                        "give the spec the run was made from")
    return MemoryController.of(ctrl, product["automaton"], spec.omega.label_map(),
                               product.get("reach_product"))


def _complete_sets(sets: dict, system: System) -> dict:
    """The sets a figure and the trajectory table need, for a run that holds W̲ only (one
    written by ``scots-import``): the targets from the spec, W̄ unknown — drawn and counted as
    W̲, and said so on stderr."""
    if "w_under" not in sets:
        raise SpecError("--run", "the run holds no set w_under", "give a run of `satsynth run` "
                        "or `satsynth scots-import` of a controller")
    out = dict(sets)
    if "b_under" not in out or "b_over" not in out:
        out["b_under"], out["b_over"] = system.target_masks()
    if "w_over" not in out:
        out["w_over"] = out["w_under"]
        print("satsynth: note: the run holds W_under only (imported): W_over is unknown and "
              "shown as W_under", file=sys.stderr)
    return out


def _check_trajectories(args, spec, count: int) -> None:
    """Refuse trajectories that will not fit in memory (``--steps`` × trajectories)."""
    many = "--x0" if getattr(args, "x0", None) else (
        "--samples" if getattr(args, "samples", None) else "--trajectories"
        if getattr(args, "trajectories", None) else "--samples")
    check_trajectories(args, spec.dim, count, args.steps, many)


def _initial_states(args, spec, sets, rng, x0=None):
    if x0 is not None:
        return x0
    ids = np.flatnonzero(sets["w_under"])
    if len(ids) == 0:
        raise SpecError("--samples", "W_under is empty: there is no state to start from",
                        "give --x0 or a finer grid")
    pick = rng.choice(ids, size=args.samples if args.samples is not None else 5, replace=True)
    lo, hi = spec.grid.cell_box(pick)
    return lo + (hi - lo) * rng.random(lo.shape)


def _where(sets, cells) -> np.ndarray:
    """Per state, in words: which set its cell is in (``cells`` −1: outside the region)."""
    ok = cells >= 0
    c = np.maximum(cells, 0)
    wu, wo = sets["w_under"][c], sets["w_over"][c]
    return np.where(~ok, "outside the region", np.where(wu, "in W_under", np.where(
        wo, "in W_over \\ W_under", "outside W_over")))


def simulate_cmd(args, prog=None):
    """Load, synthesise or read the controller, simulate: (spec, states, inputs, status,
    cells[T+1, K], sets, memory) — ``memory`` None for a Büchi run, else the product side
    (:func:`_controller_for`) with ``q`` (T+1, K), the automaton state along each trajectory
    (SPEC §11)."""
    spec = _system(args)
    x0 = parse_x0(args, spec)                # bad --x0 before any synthesis
    if x0 is not None and getattr(args, "samples", None) is not None:
        raise SpecError("--samples", "has no effect with --x0 (the trajectories start at the "
                        "given states)", "drop --samples, or drop --x0 to sample from W_under")
    _check_trajectories(args, spec, len(x0) if x0 is not None else (args.samples or 5))
    if not args.run:   # a fresh synthesis: its memory estimated before any of it
        check_memory(args, spec)
    spec, ctrl, sets, _, product, _ = _controller_for(args, spec, prog)
    rng = np.random.default_rng(args.seed)
    x0 = _initial_states(args, spec, sets, rng, x0)
    bar = prog.bar("simulate") if prog else None
    qs = None
    if product is None:
        states, used, status = simulate(spec, ctrl, x0, args.steps, seed=args.seed,
                                        progress=bar)
    else:   # the controller with memory (SPEC §11): q tracked along every trajectory
        states, used, status, qs = simulate_memory(spec, _memory(spec, ctrl, product), x0,
                                                   args.steps, seed=args.seed, progress=bar)
    if prog:
        prog.done()
    cells = spec.grid.cell_of(np.nan_to_num(states, nan=np.inf).reshape(-1, spec.dim))
    memory = None if qs is None else {**product, "q": qs}
    return spec, states, used, status, cells.reshape(states.shape[:2]), sets, memory


def trajectory_report(spec, states, status, cells, sets, memory=None) -> list[dict]:
    """Per trajectory: start, steps run, how it ended (in words), visits to B̲ and the share
    of its states in W̲, in W̄∖W̲ and outside W̄ (docs/file-formats.md, ``simulate --json``).
    On a product run (``memory``, SPEC §11) the shares are of the product states (x_k, q_k),
    and each trajectory also gets its automaton states at the start and end, the largest
    priority seen in its last half and whether it is even."""
    out = []
    if memory is not None:
        aut, qs = memory["automaton"], memory["q"]
        top, even = last_half_priority(aut, qs)
        pwu, pwo = memory["sets"]["w_under_product"], memory["sets"]["w_over_product"]
    for k in range(states.shape[1]):
        alive = ~np.isnan(states[:, k, 0])
        n = int(alive.sum())
        c = cells[alive, k]
        inside = c >= 0
        cc = np.maximum(c, 0)
        if memory is None:
            in_u, in_o = sets["w_under"][cc], sets["w_over"][cc]
        else:
            qk = np.maximum(qs[alive, k], 0)
            in_u, in_o = pwu[qk, cc], pwo[qk, cc]
        wu = in_u & inside
        band = in_o & ~in_u & inside
        last = states[n - 1, k]
        where = str(_where(sets, np.array([cells[n - 1, k]]))[0])
        point = "(" + ", ".join(f"{v:.4g}" for v in last) + ")"
        st = str(status[k])
        if st == "no-input":
            msg = f"stopped after {n - 1} steps: no input at {point}, {where}"
        elif st == "left-region":
            msg = ("starts outside the working region" if n == 1 else
                   f"stopped after {n - 1} steps: left the working region")
        else:
            msg = f"ran all {n - 1} steps, ending {where}"
        out.append({"x0": states[0, k].tolist(), "steps": n - 1, "status": st, "message": msg,
                    "end": last.tolist(),
                    "visits_to_b": int((sets["b_under"][cc] & inside).sum()),
                    "share_in_w_under": float(wu.mean()) if n else 0.0,
                    "share_in_w_band": float(band.mean()) if n else 0.0,
                    "share_outside_w_over": float((inside & ~wu & ~band).mean()) if n else 0.0})
        if memory is not None:   # (a product run has no B: its acceptance is the priorities)
            del out[-1]["visits_to_b"]
            seq = qs[alive, k]
            out[-1].update({"q0": int(seq[0]) if n else -1, "q_end": int(seq[-1]) if n else -1,
                            "max_priority_last_half": int(top[k]),
                            "max_priority_even": bool(even[k])})
    return out


def cmd_simulate(args) -> int:
    """Closed-loop trajectories and their table (how each ended, visits to B, where it was); with
    ``--probability`` the step-two check (:mod:`satsynth.cli.probability`)."""
    if getattr(args, "probability", False):
        return cmd_simulate_probability(args)
    npz = check_output_file(args.out, "--out", [args.spec]) if args.out is not None else None
    prog = progress_of(args)
    spec, states, used, status, cells, sets, memory = simulate_cmd(args, prog)
    rep = trajectory_report(spec, states, status, cells, sets, memory)
    out = table_stream(args)
    autonomous = len(spec.inputs) == 1
    if autonomous:
        print("autonomous system (one input): simulated everywhere in the region; the table "
              "says where the state was", file=out)
    rows: list[tuple] = [
        (k, ",".join(f"{v:.3f}" for v in r["x0"]), r["steps"], r["status"], r.get("visits_to_b"),
         f"{100 * r['share_in_w_under']:.0f}%", f"{100 * r['share_in_w_band']:.0f}%",
         f"{100 * r['share_outside_w_over']:.0f}%") for k, r in enumerate(rep)]
    head: tuple[str, ...] = ("traj", "x0", "steps", "status", "visits to B", "time in W_under",
            "in W_over\\W_under", "outside W_over")
    if memory is not None:   # the automaton along the trajectory (SPEC §11), not B's visits
        names = memory["automaton"].names
        b = head.index("visits to B")
        rows = [row[:b] + row[b + 1:] + (
                    f"{names[r['q0']]}→{names[r['q_end']]}" if r["q0"] >= 0 else "-",
                    r["max_priority_last_half"], "yes" if r["max_priority_even"] else "no")
                for row, r in zip(rows, rep)]
        head = head[:b] + head[b + 1:] + ("q start→end", "max priority (last half)", "even")
    print(fmt_table(rows, head), file=out)
    if memory is not None:
        print("product run: q follows the label of every state (q0 = δ(q_init, L(s0))); the "
              "shares count the product states (x, q); an even largest priority in the last "
              "half is what an accepted run looks like on a finite horizon", file=out)
    for k, r in enumerate(rep):
        if r["status"] != "ok" or autonomous:
            print(f"trajectory {k}: {r['message']}", file=out)
    if any(r["status"] == "no-input" for r in rep):
        print("no-input: the controller has no input outside W_under (SPEC §5); a trajectory "
              "that leaves W_under stops there", file=out)
    if npz is not None:
        extra = {} if memory is None else {"q": memory["q"]}
        with atomic_file(npz) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, states=states, inputs=used, status=status.astype(str),
                                **extra)
        print(f"wrote {npz}", file=out)
    if args.json:
        print_json({"command": "simulate", "name": spec.name, "autonomous": autonomous,
                    "steps": args.steps, "seed": args.seed, "trajectories": rep,
                    "out": args.out, "product": memory is not None,
                    **({} if memory is None else {
                        "automaton_states": list(memory["automaton"].names),
                        "priorities": [int(p) for p in memory["automaton"].priority]})})
    return 0


def cmd_plot(args) -> int:
    """A figure of a run (plot/): the sets (default), ``--controller`` or ``--probability``;
    PNG, SVG or PDF by the suffix of ``-o`` (a directory: ``DIR/NAME.png``)."""
    target = _plot_path(args)
    kinds = [k for k, on in (("controller", args.controller), ("probability", args.probability))
             if on]
    if len(kinds) > 1:
        raise SpecError("--controller", "--controller and --probability draw different figures",
                        "give one of them")
    kind = kinds[0] if kinds else "sets"
    if args.arrows and kind != "controller":
        raise SpecError("--arrows", "arrows are drawn on the controller figure", "add --controller")
    spec = _system(args)
    if not args.run:   # the grid's own arrays (the view's geometry) come first: estimate now
        check_memory(args, spec)   # (with --run, the view is checked on the run's own grid
        parse_view(Geometry.of_system(spec), args.slice, args.dims)   # below: the spec's at
        #  its η, never estimated, could be any size: `--eta 5e-5 --run R` allocated GBs)
    x0 = parse_x0(args, spec)
    _check_trajectories(args, spec, len(x0) if x0 is not None else args.trajectories)
    if kind == "probability" and not args.run:
        raise SpecError("--probability", "needs the run directory holding probability.npz",
                        "add --run DIR")
    if args.q is not None and spec.omega is None:   # bad input before any work
        _q_layer(args.q, None, {}, None, None)
    if args.q is not None and not 0 <= args.q < spec.omega.automaton.n_states:  # type: ignore[union-attr]
        _q_layer(args.q, {"automaton": spec.omega.automaton}, {}, None, None)  # type: ignore[union-attr]
    prog = progress_of(args)
    spec, ctrl, sets, backend, product, refined = _controller_for(args, spec, prog)  # once
    if refined is not None and kind == "probability" and refined["v_lower"] is None:
        raise SpecError("--probability", "the refined run has no probability.npz",
                        "rerun `satsynth run SPEC --refine K --probability`")
    geo = Geometry.of_system(spec, None if refined is None else refined["valid"])
    if refined is not None:      # the title says what the cells were
        cells = " ".join(f"L{k}:{v}" for k, v in sorted(refined["partition"].counts().items()))
        backend = f"{backend or 'run'}; refined run ({cells}) on its finest grid"
    view = parse_view(geo, args.slice, args.dims)   # the layers of the grid drawn: the run's
    probability = None if kind != "probability" else _probability(args, spec) \
        if refined is None else refined["v_lower"]
    draw_sets, draw_ctrl = sets, ctrl
    if args.q is not None:   # one automaton state's layer of the product (SPEC §11)
        draw_sets, draw_ctrl, probability = _q_layer(args.q, product, sets, ctrl, probability)
        aut = product["automaton"]
        backend = f"{backend or 'run'}; automaton state {args.q} ({aut.names[args.q]}, " \
                  f"priority {int(aut.priority[args.q])})"
    elif product is not None:
        backend = f"{backend or 'run'}; cells winning from the automaton's start"
    states = status = None
    if x0 is not None or (args.trajectories > 0 and sets["w_under"].any()):
        args.samples = args.trajectories
        x0 = _initial_states(args, spec, sets, np.random.default_rng(args.seed), x0)
        if product is None:
            states, _, status = simulate(spec, ctrl, x0, args.steps, seed=args.seed,
                                         progress=prog.bar("simulate"))
        else:   # the controller with memory (SPEC §11)
            states, _, status, _ = simulate_memory(spec, _memory(spec, ctrl, product), x0,
                                                   args.steps, seed=args.seed,
                                                   progress=prog.bar("simulate"))
        prog.done()
    elif args.trajectories > 0:
        print("W_under is empty: no trajectory to draw (give --x0 to draw one anyway)")
    fmt = target.suffix.lower()[1:] if target.suffix.lower() in figure.SUFFIXES else "png"
    with atomic_file(target) as tmp:
        write_figure(tmp, kind, geo, view, fmt=fmt, sets=draw_sets, controller=draw_ctrl,
                     probability=probability, backend=backend, states=states, status=status,
                     arrows=args.arrows, edges=None if not args.edges else
                     np.arange(spec.grid.size) if refined is None else
                     refined["partition"].owner())
    if status is not None:
        for k, st in enumerate(status):
            if st != "ok":
                why = "no input outside W_under" if st == "no-input" else \
                    "left the working region"
                print(f"trajectory {k} stopped: {why} (drawn up to there, marked in the legend)")
    print(f"wrote {target}")
    return 0


def _q_layer(q: int, product: dict | None, sets: dict, ctrl: Controller | None, probability):
    """The sets, controller and V of automaton state ``q`` (``plot --q``, SPEC §11): the rows
    ``w_under_product[q]``, ``w_over_product[q]``, ``l_over_product[q]``, ``input_product[q]``
    (and step two's ``v_product[q]`` / ``reach_product[q]``, SPEC §9), as cell-level arrays;
    the targets stay the run's. A Büchi run or a state out of range: SpecError (exit 2)."""
    if product is None:
        raise SpecError("--q", "the run is not a product run (a [target] spec has no "
                        "automaton states)", "drop --q, or give a spec with [spec]")
    aut = product["automaton"]
    if not 0 <= q < aut.n_states:
        raise SpecError("--q", f"automaton state {q} does not exist (the automaton has "
                        f"{aut.n_states})", f"give a state 0..{aut.n_states - 1}")
    ps = product["sets"]
    layer = dict(sets)
    for name in ("w_under", "w_over", "l_over", "worst_case"):
        if f"{name}_product" in ps:
            layer[name] = np.asarray(ps[f"{name}_product"][q], dtype=bool)
    reach = product.get("reach_product")
    if ctrl is None or ctrl.input_product is None:
        raise SpecError("--q", "the run's controller has no input_product",
                        "rerun `satsynth run SPEC`")
    layer_ctrl = Controller(ctrl.grid, ctrl.inputs, ctrl.input_product[q].copy(),
                            None if reach is None else reach[q].copy())
    if probability is not None:
        vp = product.get("v_product")
        if vp is None:
            raise SpecError("--q", "the run's probability.npz holds no product values",
                            "rerun `satsynth run SPEC --probability`")
        probability = vp[q]
    return layer, layer_ctrl, probability


def _plot_path(args) -> Path:
    """The file ``plot -o`` really writes: ``DIR/NAME.png`` for a directory (an existing one,
    or a path ending in ``/``, created), ``.png`` added to a name without a suffix; another
    suffix than .png, .svg, .pdf is refused; the path checked before any work."""
    p = Path(args.output)
    a_dir = p.is_dir() or args.output.endswith(("/", os.sep))
    if not a_dir and output_kind(p, "-o") == "stream":   # /dev/null, a FIFO: as PNG
        return check_output_file(str(p), "-o", [args.spec])   # unless it ends in .svg/.pdf
    if a_dir:
        name = Path(args.spec).stem
        p = p / f"{name if SAFE_NAME.fullmatch(name) else 'satsynth'}.png"
    elif p.suffix == "" and p.name.startswith(".") and len(p.name) > 1:   # "-o .png"
        raise SpecError("-o", f"{p.name!r} has no name before the suffix",
                        "give a file name such as fig.png")
    elif p.suffix == "":
        p = p.with_name(p.name + ".png")
    figure.check_output(p)
    return check_output_file(str(p), "-o", [args.spec])


def _probability(args, spec) -> np.ndarray:
    """V from ``--run DIR``'s probability.npz (``v_lower``, flat over cell ids; SPEC §9),
    read through the run's manifest."""
    run = manifest.open_run(args.run, spec=spec, field_="--run")
    v = run.probability().v_lower
    if v.shape != (spec.grid.size,):
        raise SpecError(run.where("probability.npz"), f"v_lower has {v.shape} values, the grid "
                        f"{spec.grid.size} cells", "rerun `satsynth run SPEC --probability`")
    return v


def register(sub) -> None:
    """The ``simulate`` and ``plot`` commands."""
    for name, fn, hlp in (("simulate", cmd_simulate, "closed-loop trajectories under C(s) = Ĉ(Q(s))"),
                          ("plot", cmd_plot, "a figure of a run: W_under, W_over minus W_under, "
                           "target, obstacles and trajectories; or the controller; or the "
                           "probability bound (PNG, SVG or PDF)")):
        s = sub.add_parser(name, help=hlp, description=hlp)
        add_spec_args(s)
        add_face_args(s)
        s.add_argument("--run", metavar="DIR", help="use the controller of a previous "
                       "`satsynth run` of this spec (its η: no --eta needed; default: "
                       "synthesise now)")
        s.add_argument("--x0", action="append", metavar="X1,X2,..",
                       help="an initial state (repeatable; negative values are fine: "
                       "--x0 -1,-2.5); default: sampled from W_under")
        s.add_argument("--steps", type=int, default=200, help="time steps (default 200)")
        s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
        if name == "simulate":
            s.add_argument("--samples", type=int, default=None,
                           help="number of sampled initial states (default 5)")
            s.add_argument("--out", metavar="FILE.npz", help="save the trajectories")
            add_json_arg(s)
            add_simulate_args(s)
        else:
            s.add_argument("--trajectories", type=int, default=1,
                           help="sampled trajectories to draw (default 1)")
            s.add_argument("--slice", metavar="SPEC", help="what to do with the dimensions not "
                           "drawn, by spec name: x3=0.5 draws the layer of cells containing "
                           "x3 = 0.5 exactly, x3 alone summarises x3 (each column shaded by "
                           "the fraction of its cells); comma-separated; the two remaining "
                           "dimensions are drawn (default: the first two, others summarised)")
            s.add_argument("--dims", default=None, help="the two dimensions to draw, by name "
                           "or 0-based index (e.g. x1,x3); the others are summarised unless "
                           "--slice fixes them")
            s.add_argument("--controller", action="store_true", help="draw the input chosen "
                           "per cell (a categorical map with a legend of the input vectors)")
            s.add_argument("--edges", action="store_true", help="draw the cells' edges: a "
                           "refined run's cells of mixed sizes (run --refine), else every grid "
                           "line")
            s.add_argument("--arrows", action="store_true", help="with --controller and 2-D "
                           "inputs: an arrow per cell along its input vector")
            s.add_argument("--q", type=int, default=None, metavar="K", help="a product run "
                           "(SPEC §11): draw the sets, the controller or V of automaton state K "
                           "(default: the cells winning from the automaton's start)")
            s.add_argument("--probability", action="store_true", help="draw the lower bound V "
                           "on the probability of reaching W_under (RUN/probability.npz) as a "
                           "heat map")
            s.add_argument("-o", "--output", default="satsynth.png",
                           help="output file: .png, .svg or .pdf (default satsynth.png; a "
                           "directory: DIR/NAME.png)")
        s.set_defaults(func=fn)
