"""``satsynth verify-reach``: z3 proofs that every Φ(cell, u) contains the image of its cell
(docs/z3-verification.md)."""
from __future__ import annotations

import statistics
from fractions import Fraction

from ..abstraction.domain import check as check_domain
from ..errors import SpecError
from ..model.system import System
from ..verify.prove import Status
from ..verify.reach import Report, check_options, verify
from ..verify.runners import check_scheduler, make_runner
from ..verify.checkpoint import check_path as check_checkpoint
from .paths import check_output_file
from .common import (add_json_arg, add_proof_args, add_spec_args, load_spec,
                     print_json, progress_of, table_stream)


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
    if args.scheduler is not None:   # before any file is read
        check_scheduler(args.scheduler)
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
    prog = progress_of(args)
    checkpoint = None if args.checkpoint is None else str(
        check_output_file(args.checkpoint, "--checkpoint", [args.spec]))
    if checkpoint is not None:
        check_checkpoint(checkpoint)
    runner = make_runner(args.dask, args.scheduler, args.jobs, checkpoint, args.batch)
    try:
        rep = verify(spec, sample=None if args.all else args.sample, seed=args.seed,
                     timeout=args.timeout, jobs=args.jobs, progress=prog.bar("z3 proofs"),
                     mutation=mutation, runner=runner)
    finally:
        runner.close()
    prog.done()
    out = table_stream(args)
    print(rep.format(spec.state_names, show=args.show), file=out)
    if mutation is not None:
        ok = rep.all_refuted
        verdict = f"mutation check: {rep.refuted} of {len(rep.results)} shrunk faces refuted " \
            f"with a counterexample — {'PASS' if ok else 'FAIL'}"
    else:
        ok = rep.all_proved
        verdict = "all boxes proved" if ok else "NOT all boxes proved"
    print(verdict, file=out)
    if args.json:
        print_json(report_json(rep, spec.state_names, ok, verdict))
    return 0 if ok else 1


def report_json(rep: Report, names, ok: bool, verdict: str) -> dict:
    """``verify-reach --json``: the report's counts, z3 times and every failed query."""
    t, c = rep.query_times(), rep.query_times(cpu=True)

    def stats(v):
        return None if not v else {"mean_ms": 1000 * statistics.fmean(v),
                                   "median_ms": 1000 * statistics.median(v),
                                   "max_ms": 1000 * max(v)}
    bad = [r for r in rep.results if not r.ok] if rep.mutation is None else \
        [r for r in rep.results if r.status != Status.REFUTED]
    return {"command": "verify-reach", "name": rep.name, "boxes": rep.boxes,
            "total_boxes": rep.total_boxes, "queries": len(rep.results), "proved": rep.proved,
            "trivial": rep.count(Status.TRIVIAL), "refuted": rep.refuted,
            "unknown": rep.unknown, "seconds": rep.seconds, "jobs": rep.jobs,
            "mutation": rep.mutation, "query_time": stats(t), "query_cpu": stats(c),
            "failures": [{"cell": r.cell, "input": r.input, "dim": names[r.dim],
                          "side": r.side, "bound": r.bound, "bound_exact": str(Fraction(r.bound)),
                          "status": str(r.status), "point": r.point, "value": r.value,
                          "reason": r.reason} for r in bad],
            "ok": ok, "verdict": verdict}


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
    add_proof_args(p, "boxes", "append results here and resume from them: an "
                   "interrupted run continues where it stopped")
    p.add_argument("--mutate", metavar="DIM:SIDE", help="mutation check: shrink that face of "
                   "every checked box just inside f's sampled range and require a refutation "
                   "with a counterexample for each (exit 0 iff all are refuted)")
    p.add_argument("--show", type=int, default=10, help="failures to print in full (default 10)")
    add_json_arg(p)
    p.set_defaults(func=cmd_verify_reach)
