"""``satsynth verify-reach``: z3 proofs that every Φ(cell, u) contains the image of its cell
(docs/z3-verification.md)."""
from __future__ import annotations

from ..abstraction.domain import check as check_domain
from ..errors import SpecError
from ..model.system import System
from ..verify.reach import check_options, verify
from .common import Progress, add_spec_args, load_spec


def _parse_mutation(text: str, names) -> tuple[int, str]:
    """``--mutate DIM:SIDE`` as (dimension index, side)."""
    try:
        dim, side = text.split(":")
    except ValueError:
        raise SpecError("--mutate", f"{text!r} is not DIM:SIDE",
                        f"e.g. --mutate {names[-1]}:hi (DIM one of {names} or 0..{len(names) - 1}, "
                        "SIDE lo or hi)") from None
    if dim in names:
        d = names.index(dim)
    elif dim.isdigit() and int(dim) < len(names):
        d = int(dim)
    else:
        raise SpecError("--mutate", f"unknown dimension {dim!r}",
                        f"use one of {names} or 0..{len(names) - 1}")
    if side not in ("lo", "hi"):
        raise SpecError("--mutate", f"unknown side {side!r}", "use lo or hi")
    return d, side


def cmd_verify_reach(args) -> int:
    """Prove the boxes (or a sample), print the report; exit 0 iff every query is proved (or,
    with ``--mutate``, refuted)."""
    check_options(args.timeout, args.sample, args.jobs)
    if args.seed < 0:
        raise SpecError("--seed", f"{args.seed} is negative", "give a seed >= 0")
    if args.show < 0:
        raise SpecError("--show", f"{args.show} is negative", "give a count >= 0")
    spec = load_spec(args)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction has no dynamics to verify",
                        "give a system spec")
    mutation = _parse_mutation(args.mutate, spec.state_names) if args.mutate else None
    check_domain(spec)   # f undefined on a cell is bad input (exit 2), as for `run`
    prog = Progress(False if args.quiet else None)
    rep = verify(spec, sample=None if args.all else args.sample, seed=args.seed,
                 timeout=args.timeout, jobs=args.jobs, progress=prog.bar("verify-reach"),
                 mutation=mutation)
    prog.done()
    print(rep.format(spec.state_names, show=args.show))
    if mutation is not None:
        ok = rep.all_refuted
        print(f"mutation check: {rep.refuted} of {len(rep.results)} shrunk faces refuted with a "
              f"counterexample — {'PASS' if ok else 'FAIL'}")
        return 0 if ok else 1
    print("all boxes proved" if rep.all_proved else "NOT all boxes proved")
    return 0 if rep.all_proved else 1


def register(subparsers) -> None:
    """The ``verify-reach`` command."""
    p = subparsers.add_parser(
        "verify-reach", help="prove every reachable box Φ(cell, u) with z3 (nonlinear reals)",
        description="For each (cell, input) prove with z3 (QF_NRA, nlsat) that f(s, u) lies in "
        "the abstraction's box Φ for every s in the closed cell: one query per output dimension "
        "and bound. unknown or a timeout is a failure. Exit 0 only if every query is proved.")
    add_spec_args(p, backend=False)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--all", action="store_true", help="check every box (the default)")
    g.add_argument("--sample", type=int, metavar="K", help="check a seeded sample of K boxes")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    p.add_argument("--timeout", type=float, default=10.0, help="z3 seconds per query (default 10)")
    p.add_argument("--jobs", type=int, default=0, help="processes (default 0: all cores)")
    p.add_argument("--mutate", metavar="DIM:SIDE", help="mutation check: shrink that face of "
                   "every checked box just inside f's sampled range and require a refutation "
                   "with a counterexample for each (exit 0 iff all are refuted)")
    p.add_argument("--show", type=int, default=10, help="failures to print in full (default 10)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_verify_reach)
