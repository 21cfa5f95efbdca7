"""``satsynth run``: abstraction, W̄, W̲, controller, L̄ and the worst-case sets; with
``--probability`` the second step (SPEC §9); summary and files."""
from __future__ import annotations

import io
import sys
from pathlib import Path

from ..abstraction.domain import check as check_domain
from ..errors import SpecError
from ..formats import runs
from ..model.system import System
from ..formats.refined import save_refined
from ..synthesis import pipeline, resources
from ..synthesis.refine import check_refine_options, refine_run
from ..synthesis.refine_probability import refined_step_two
from ..synthesis.refine_product import refine_product_run
from ..verify.reach import verify_before_run
from ..verify.tighten import tightened_phi
from ..synthesis.value import DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE, METHODS
from ..synthesis.value import check_options as check_vi_options
from .common import (add_face_args, add_json_arg, add_spec_args, double_option, face_decider,
                     fmt_table, load_spec, print_json, print_summary, progress_of, table_stream)
from .paths import check_run_target, default_run_dir


def add_probability_args(p) -> None:
    """``--probability`` (SPEC §9) and the options of its value iteration."""
    p.add_argument("--probability", action="store_true", help="then the method's second step: "
                   "a sound lower bound on P(reach W_under) outside W_under, its controller, "
                   "DIR/probability.npz")
    p.add_argument("--tolerance", type=double_option("--tolerance"), default=DEFAULT_TOLERANCE, help="stop the value "
                   f"iteration when no cell rises by this much (default {DEFAULT_TOLERANCE:g})")
    p.add_argument("--max-iterations", type=int, default=DEFAULT_MAX_ITERATIONS,
                   help=f"iteration cap of step two (default {DEFAULT_MAX_ITERATIONS})")
    p.add_argument("--vi-method", choices=METHODS, default="sort", help="how step two orders "
                   "each pair's successors: kept sorted, re-sorted where values changed the "
                   "order (default), or bucketed anew each iteration")


def _check_options(args, spec) -> None:
    """Every option is honoured or refused (issue 10): those a finite abstraction cannot use."""
    if not isinstance(spec, System):
        for given, opt in ((args.verify_reach, "--verify-reach"), (args.tighten, "--tighten")):
            if given:
                raise SpecError(opt, "a finite abstraction has no dynamics to "
                                + ("verify" if opt == "--verify-reach" else "tighten"),
                                f"drop {opt}")
    if args.tighten_where is not None and not args.tighten:
        raise SpecError("--tighten-where", "has no effect without --tighten",
                        "add --tighten, or drop --tighten-where")


def _refine_run(args, spec, out) -> int:
    """``run --refine K`` (issue 21): the loop of :mod:`~satsynth.synthesis.refine`, one line
    per round, then the summary and the run directory (version-2 sets, controller and
    certificate over the partition's cells: formats/refined.py)."""
    if not isinstance(spec, System):
        raise SpecError("--refine", "a finite abstraction has no grid to refine", "drop --refine")
    for given, opt in ((args.verify_reach, "--verify-reach"), (args.tighten, "--tighten"),
                       (args.save_abstraction, "--save-abstraction"),
                       (args.all_sets, "--all-sets"), (args.cold, "--cold")):
        if given:
            raise SpecError(opt, "is not built for refined runs yet", f"drop {opt} or --refine")
    text = getattr(args, "memory_limit", None)
    limit = resources.parse_size(text) if text is not None else None   # the worst case: asked only
    dims = args.refine_dims.split(",") if args.refine_dims is not None else None
    try:
        check_refine_options(spec, args.refine, args.refine_band, args.refine_until, dims,
                             limit, (args.backend,), args.refine_max_cells)
    except SpecError as e:     # the rounds came from the spec: name its field, not --refine
        if e.field != "--refine" or not getattr(args, "refine_from_spec", False):
            raise
        raise SpecError("grid.refine", e.problem, e.fix) from None
    if args.probability:       # bad step-two options before any work
        check_vi_options(args.tolerance, args.max_iterations, args.vi_method)
    prog = progress_of(args)
    out_stream = table_stream(args)
    bar = prog.bar("refinement rounds")

    def line(r):
        if not args.quiet:
            print(r.line(), file=out_stream, flush=True)

    loop = refine_run if spec.omega is None else refine_product_run    # SPEC §4 or §11
    rr = loop(spec, args.refine, args.backend, args.refine_band, args.refine_until,
              dims, face_decider=face_decider(spec, args), on_round=line, progress=bar,
              memory_limit=limit, max_cells=args.refine_max_cells,
              keep_phi=bool(args.probability))
    if args.probability:      # step two on the partition (SPEC §9 per cell; with §11)
        refined_step_two(rr, args.tolerance, args.max_iterations, args.vi_method,
                         face_decider(spec, args))
    prog.done()
    if rr.stopped is not None and not args.quiet:
        print(f"refinement stopped after round {rr.rounds[-1].index}: {rr.stopped}",
              file=out_stream, flush=True)
    s = rr.summary()
    if not args.quiet:
        print_summary(s, out=out_stream)
    if args.profile:
        print(profile_table(s), file=out_stream)
    names = save_refined(rr, out, force=args.force, field_="--out")
    if not args.quiet:
        print(f"wrote {out}/" + ", ".join(names), file=out_stream)
    if args.json:
        print_json({**s, "run_dir": str(out)})
    return 0


def cmd_run(args) -> int:
    """Run the pipeline on the spec, print the summary (``--json``: one JSON document on
    stdout, the table on stderr), write the run directory."""
    spec = load_spec(args)
    _check_options(args, spec)
    if args.refine is None and isinstance(spec, System):   # [grid] refine = K
        given = (spec.source.get("grid") or {}).get("refine") if spec.source else None
        args.refine = given if isinstance(given, int) and given > 0 else None
        args.refine_from_spec = args.refine is not None
    if args.refine is not None:
        name = spec.name if isinstance(spec, System) else "finite"
        out = Path(args.out) if args.out else default_run_dir(name)
        check_run_target(out, args.force, "--out")      # before any work
        return _refine_run(args, spec, out)
    for opt in ("refine_band", "refine_until", "refine_dims", "refine_max_cells"):
        if getattr(args, opt) not in (None, 0):
            raise SpecError("--" + opt.replace("_", "-"), "has no effect without --refine",
                            "add --refine K")
    name = spec.name if isinstance(spec, System) else spec.info.get("name", "finite")
    out = Path(args.out) if args.out else default_run_dir(name)
    check_run_target(out, args.force, "--out")      # before any work
    prog = progress_of(args)
    out_stream = table_stream(args)
    if args.verify_reach:
        check_domain(spec)      # f undefined on a cell: exit 2 before any proof
        if not verify_before_run(spec, timeout=args.timeout, jobs=args.jobs,
                                 progress=prog.bar("z3 proofs (verify-reach)"),
                                 out=io.StringIO() if args.quiet else out_stream):
            print("satsynth: verify-reach found boxes it could not prove; not synthesising",
                  file=sys.stderr)
            return 1
    phi_override = None
    if args.tighten and isinstance(spec, System):
        phi_override = tightened_phi(spec, timeout=args.timeout, jobs=args.jobs,
                                     where=args.tighten_where or "useful",
                                     progress=prog.bar("z3 tightening"))
    r = pipeline.run(spec, backend=args.backend, warm_start=not args.cold,
                     progress=prog.fixpoint, abstraction_progress=prog.bar("abstraction"),
                     phi_override=phi_override, extras=args.all_sets,
                     probability=args.probability, tolerance=args.tolerance,
                     max_iterations=args.max_iterations, vi_method=args.vi_method,
                     face_decider=face_decider(spec, args))
    prog.done()
    s = r.summary()
    if not args.quiet:
        print_summary(s, out=out_stream)
    if args.profile:
        print(profile_table(s), file=out_stream)
    runs.save_run(r, out, save_abstraction_file=args.save_abstraction, force=args.force,
                  field_="--out")
    if not args.quiet:
        print(f"wrote {out}/manifest.json, summary.json, sets.npz, controller.npz, "
              + ("automaton.hoa, " if r.automaton is not None else "certificate.npz, ")
              + "geometry.json"
              + (", abstraction.npz" if args.save_abstraction else "")
              + (", probability.npz" if args.probability else ""), file=out_stream)
    if args.json:
        print_json({**s, "run_dir": str(out)})
    return 0


#: the operator counters --profile shows when the backend has them (the SAT backends)
PROFILE_COUNTERS = ("sat_calls", "cubes")


def profile_table(s: dict) -> str:
    """Where a run spent its time (``--profile``), from its summary: CPU and wall seconds per
    phase, then the backend's operator records (:class:`~satsynth.algebra.protocol.OperatorTimes`:
    calls, CPU and wall seconds, and SAT calls and cubes where the backend counts them), the
    most expensive first. A refined run's ``refine_rounds`` (every round's abstraction and
    solve, issue 21) overlaps the other phases, which are its final solve's: it is shown
    apart, outside the shares."""
    cpu, wall = dict(s.get("cpu_times", {})), s.get("times", {})
    rounds = cpu.pop("refine_rounds", None)
    total = sum(cpu.values()) or 1e-12
    rows = [(k, f"{cpu[k]:.3f}", f"{wall.get(k, 0.0):.3f}", f"{100 * cpu[k] / total:.1f}%")
            for k in cpu]
    out = ["profile: phases (CPU = time.process_time of this process)"
           + (" of the final solve" if rounds is not None else ""),
           fmt_table(rows, ("phase", "CPU s", "wall s", "of CPU"))]
    if rounds is not None:
        out.append(f"profile: refine_rounds {rounds:.3f} s CPU, "
                   f"{wall.get('refine_rounds', 0.0):.3f} s wall: the rounds' abstractions "
                   "and solves")
    ops = (s.get("backend_stats") or {}).get("operators") or {}
    if ops:
        extra = [k for k in PROFILE_COUNTERS if any(k in r for r in ops.values())]
        orows = []
        for name, r in sorted(ops.items(), key=lambda kv: -kv[1].get("cpu_seconds", 0.0)):
            calls = r.get("calls", 0)
            cs = r.get("cpu_seconds", 0.0)
            orows.append((name, str(calls), f"{cs:.3f}", f"{r.get('seconds', 0.0):.3f}",
                          f"{1000 * cs / calls:.3f}" if calls else "-",
                          *(str(r.get(k, "-")) for k in extra)))
        out += [f"profile: operators of backend {s.get('backend')} (OperatorTimes)",
                fmt_table(orows, ("operator", "calls", "CPU s", "wall s", "CPU ms/call",
                                  *(k.replace("_", " ") for k in extra)))]
    else:
        out.append(f"profile: backend {s.get('backend')} records no operator times")
    return "\n".join(out)


def register(sub) -> None:
    """The ``run`` command."""
    r = sub.add_parser("run", help="abstraction, W_over, W_under, controller, L_over; summary",
                       description="Compute the abstraction, the fixed points of SPEC §4 and "
                       "the controller; print a summary and write DIR/summary.json, sets.npz, "
                       "controller.npz.")
    add_spec_args(r)
    add_face_args(r)
    r.add_argument("--out", metavar="DIR", help="output directory (default runs/NAME, for a "
                   "spec name of letters, digits and -_.)")
    r.add_argument("--force", action="store_true", help="replace an existing run in the output "
                   "directory (without it an existing run is never overwritten)")
    r.add_argument("--cold", action="store_true", help="start W_over and W_under from all "
                   "cells instead of warm-starting them from supersets (same result, more "
                   "work)")
    r.add_argument("--verify-reach", action="store_true",
                   help="prove every reachable box with z3 first; refuse to synthesise on failure")
    r.add_argument("--tighten", action="store_true", help="shrink Φ by z3-certified bisection "
                   "(see --tighten-where) and build the abstraction from the certified boxes")
    r.add_argument("--tighten-where", choices=("useful", "all"), default=None,
                   help="tighten only the (cell, input) pairs whose successors could change "
                   "(default), or every pair")
    r.add_argument("--timeout", type=double_option("--timeout"), default=10.0, help="z3 seconds per query (default 10)")
    r.add_argument("--jobs", type=int, default=0, help="processes for z3 (default: all cores)")
    r.add_argument("--save-abstraction", action="store_true", help="also write abstraction.npz")
    r.add_argument("--all-sets", action="store_true", help="also compute the almost-sure and "
                   "worst-case reach sets (another nested fixed point: about doubles the time)")
    r.add_argument("--profile", action="store_true", help="print where the run spent its "
                   "time: CPU and wall seconds per phase and the backend's operator table "
                   "(calls, seconds, SAT calls)")
    r.add_argument("--refine", type=int, metavar="K", help="multi-resolution abstraction: K "
                   "rounds of splitting the cells of W_over minus W_under (docs/method.md)")
    r.add_argument("--refine-band", type=int, default=0, metavar="B", help="also split the "
                   "valid cells within B layers of the undecided ones (default 0)")
    r.add_argument("--refine-until", type=float, metavar="PCT", help="stop when a round gains "
                   "less than PCT percentage points of the volume ratio")
    r.add_argument("--refine-dims", metavar="NAMES", help="halve only these dimensions "
                   "(comma-separated state names; default all)")
    r.add_argument("--refine-max-cells", type=int, metavar="N", help="stop refining before a "
                   "round would have more than N cells (the loop also stops before the memory "
                   "budget, --memory-limit or the memory available, would be exceeded)")
    add_probability_args(r)
    add_json_arg(r)
    r.set_defaults(func=cmd_run)
