"""``satsynth run``: abstraction, W̄, W̲, controller, L̄ and the worst-case sets; summary and files."""
from __future__ import annotations

import io
import sys
from pathlib import Path

from ..abstraction.domain import check as check_domain
from ..errors import SpecError
from ..formats import manifest, runs
from ..model.system import System
from ..synthesis import pipeline
from ..verify.reach import verify_before_run
from ..verify.tighten import tightened_phi
from .common import Progress, add_spec_args, load_spec, print_summary
from .paths import default_run_dir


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


def cmd_run(args) -> int:
    """Run the pipeline on the spec, print the summary, write the run directory."""
    spec = load_spec(args)
    _check_options(args, spec)
    name = spec.name if isinstance(spec, System) else spec.info.get("name", "finite")
    out = Path(args.out) if args.out else default_run_dir(name)
    manifest.check_target(out, args.force, "--out")      # before any work
    prog = Progress(False if args.quiet else None)
    if args.verify_reach:
        check_domain(spec)      # f undefined on a cell: exit 2 before any proof
        if not verify_before_run(spec, timeout=args.timeout, jobs=args.jobs,
                                 progress=prog.bar("verify-reach"),
                                 out=io.StringIO() if args.quiet else None):
            print("satsynth: verify-reach found boxes it could not prove; not synthesising",
                  file=sys.stderr)
            return 1
    phi_override = None
    if args.tighten and isinstance(spec, System):
        phi_override = tightened_phi(spec, timeout=args.timeout, jobs=args.jobs,
                                     where=args.tighten_where or "useful")
    r = pipeline.run(spec, backend=args.backend, warm_start=not args.cold,
                     progress=prog.fixpoint, abstraction_progress=prog.bar("abstraction"),
                     phi_override=phi_override, extras=args.all_sets)
    prog.done()
    s = r.summary()
    if not args.quiet:
        print_summary(s)
    runs.save_run(r, out, save_abstraction_file=args.save_abstraction, force=args.force,
                  field_="--out")
    if not args.quiet:
        print(f"wrote {out}/summary.json, sets.npz, controller.npz"
              + (", abstraction.npz" if args.save_abstraction else ""))
    return 0


def register(sub) -> None:
    """The ``run`` command."""
    r = sub.add_parser("run", help="abstraction, W_over, W_under, controller, L_over; summary",
                       description="Compute the abstraction, the fixed points of SPEC §4 and "
                       "the controller; print a summary and write DIR/summary.json, sets.npz, "
                       "controller.npz.")
    add_spec_args(r)
    r.add_argument("--out", metavar="DIR", help="output directory (default runs/NAME, for a "
                   "spec name of letters, digits and -_.)")
    r.add_argument("--force", action="store_true", help="replace an existing run in the output "
                   "directory (without it an existing run is never overwritten)")
    r.add_argument("--cold", action="store_true", help="start W_under from all cells instead "
                   "of warm-starting from W_over (same result, more work)")
    r.add_argument("--verify-reach", action="store_true",
                   help="prove every reachable box with z3 first; refuse to synthesise on failure")
    r.add_argument("--tighten", action="store_true", help="shrink Φ by z3-certified bisection "
                   "(see --tighten-where) and build the abstraction from the certified boxes")
    r.add_argument("--tighten-where", choices=("useful", "all"), default=None,
                   help="tighten only the (cell, input) pairs whose successors could change "
                   "(default), or every pair")
    r.add_argument("--timeout", type=float, default=10.0, help="z3 seconds per query (default 10)")
    r.add_argument("--jobs", type=int, default=0, help="processes for z3 (default: all cores)")
    r.add_argument("--save-abstraction", action="store_true", help="also write abstraction.npz")
    r.add_argument("--all-sets", action="store_true", help="also compute the almost-sure and "
                   "worst-case reach sets (another nested fixed point: about doubles the time)")
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    r.set_defaults(func=cmd_run)
