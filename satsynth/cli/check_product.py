"""``satsynth check`` on product runs and by end components (SPEC §11; docs/checking.md,
"Product runs: the end-component check"): the files of a product run or a product controller
read and passed as arrays to :mod:`satsynth.verify.check_product`, and the tail every check
shares (the proof runner, its checkpoint, the printed or JSON report).

* ``check SPEC --run DIR`` of a product run: ``open_run`` verifies every file (automaton.hoa
  included) and that the run is of SPEC; the claim is W̲_product of ``sets.npz`` and
  ``input_product`` of ``controller.npz``, with the cell-level ``w_under``/``table`` and the
  run's automaton compared too;
* ``check SPEC --controller FILE.npz`` with a product controller: the claimed domain is the
  states with an input;
* a finite abstraction (no dynamics, nothing for z3 to prove): a product run or controller, or a
  Büchi run or certificate with ``--method end-components``.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import SpecError
from ..formats import certificate as cert_file
from ..formats import manifest, runs
from ..formats.atomic import probe_writable
from ..model.grid import Grid
from ..model.system import System
from ..verify.check import CheckReport, ValueClaim
from ..verify.check_product import ProductClaim, check_buchi_end_components, check_product
from ..verify.checkpoint import check_path as check_checkpoint
from ..verify.runners import make_runner
from .common import Progress, check_memory, face_decider, print_verdict
from .paths import check_output_file

#: the methods of ``check --method``
METHODS = ("ranks", "end-components")


def same_inputs(got, spec: System, where: str) -> None:
    """Refuse a file whose input vectors are not the spec's (None: the file names none)."""
    want = [[float(v) for v in u] for u in spec.inputs]
    if got is None:
        return
    g = [[float(v) for v in u] for u in got]
    if len(g) != len(want) or any(len(a) != len(b) or any(abs(x - y) > 1e-12 for x, y in
                                                         zip(a, b)) for a, b in zip(g, want)):
        raise SpecError(where, f"its inputs {g} differ from the spec's {want}",
                        "check it against the spec it was made for")


def same_grid(grid: Grid | None, spec: System, where: str) -> None:
    """Refuse a file of another grid than the spec's (or of none: a finite abstraction)."""
    if grid is None:
        raise SpecError(where, "has no grid (a finite abstraction)", "give a grid certificate")
    g = spec.grid
    if (grid.n, grid.lo, grid.hi, grid.periodic) != (g.n, g.lo, g.hi, g.periodic):
        def show(x: Grid) -> str:
            return (f"{list(x.n)} cells, lo {[float(v) for v in x.lo]}, hi "
                    f"{[float(v) for v in x.hi]}, periodic {list(x.periodic)}")
        raise SpecError(where, f"its grid ({show(grid)}) differs from the spec's ({show(g)})",
                        "pass the spec and --eta it was made with")


def _run_checkpoint(run: Path) -> str | None:
    """``check --run``'s default checkpoint, ``RUN/check-checkpoint.jsonl``; None (no
    checkpoint, said on stderr) when the run directory cannot be written (issue 19 D4)."""
    path = run / "check-checkpoint.jsonl"
    try:
        probe_writable(run, "--run")
        if path.exists():
            with open(path, "ab"):
                pass
    except (SpecError, OSError):
        print(f"satsynth: note: {run} cannot be written: the proofs are not checkpointed "
              "(give --checkpoint FILE to keep them and resume)", file=sys.stderr)
        return None
    return str(path)


def report(args, job: Callable, proofs: bool = True) -> int:
    """Run ``job(runner, progress_bar) -> CheckReport`` with the runner of the options (its
    checkpoint: ``--checkpoint``, default ``DIR/check-checkpoint.jsonl`` with ``--run``;
    ``proofs=False``: no z3 task can arise, no runner is made), print it, return the exit code:
    0 certified, 1 refuted or not certified."""
    prog = Progress(False if (args.quiet or args.json) else None)
    runner = None
    if proofs:
        checkpoint = args.checkpoint
        if checkpoint is not None:   # an output: never one of the inputs, never a run's own file
            inputs = [args.spec, args.certificate, args.scots, args.scots_domain, args.controller]
            if args.run:
                inputs += [str(Path(args.run) / n) for n in manifest.RUN_FILES]
            checkpoint = str(check_output_file(checkpoint, "--checkpoint", inputs))
            check_checkpoint(checkpoint)
        elif args.run:
            checkpoint = _run_checkpoint(Path(args.run))
        runner = make_runner(args.dask, args.scheduler, args.jobs, checkpoint, args.batch)
    try:
        rep: CheckReport = job(runner, prog.bar("check: z3"))
    finally:
        close = getattr(runner, "close", None)
        if close is not None:
            close()
    prog.done()
    return print_verdict(rep, args.json)


def _product_claim(args, spec) -> tuple[System | None, ProductClaim, ValueClaim | None]:
    """(the spec on the run's grid or None for a finite one, the claim, step two's claim of a
    ``--probability`` run) of ``--run`` or ``--controller`` for a product spec."""
    system = spec if isinstance(spec, System) else None
    if args.run:
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run",
                                refined=True)      # a refined run: per partition cell
        system = run.system if system is not None else None
        aut = run.automaton(against_spec=False)   # a resealed one: refuted below, by name
        if aut is None:
            raise SpecError("--run", f"{run.path} has no automaton.hoa (a Büchi run)",
                            "give a run of this product spec")
        ps = run.product_sets()
        if "w_under_product" not in ps:
            raise SpecError(run.where("sets.npz"), "has no w_under_product",
                            "rerun `satsynth run` (a product run writes it)")
        c = run.controller()
        if c.input_product is None:
            raise SpecError(run.where("controller.npz"), "has no input_product",
                            "rerun `satsynth run` (a product run writes it)")
        value = None
        if run.has("probability.npz"):     # step two on the product (SPEC §9 with §11)
            p = run.probability()
            if p.v_product is not None and p.table_product is not None:
                value = ValueClaim(p.v_product, p.table_product,
                                   np.asarray(ps["w_under_product"], bool), v_start=p.v_lower)
        return system, ProductClaim(np.asarray(c.input_product), ps["w_under_product"],
                                    run.sets()["w_under"], np.asarray(c.table), aut,
                                    run.partition()), value
    if not args.controller:
        raise SpecError("--certificate" if args.certificate else "--scots", "a product spec "
                        "(SPEC §11) is checked from its run or its controller",
                        "give --run DIR or --controller FILE.npz")
    c = runs.load_controller(args.controller)
    if system is not None:
        same_grid(c.grid, system, str(args.controller))
        same_inputs(c.inputs, system, str(args.controller))
    elif c.grid is not None:
        raise SpecError(str(args.controller), "is a controller on a grid, the spec a finite "
                        "abstraction", "give the controller of this spec")
    if c.input_product is None:
        raise SpecError(str(args.controller), "has no input_product: not a product controller",
                        "give the controller.npz of a product run of this spec (SPEC §11)")
    return system, ProductClaim(np.asarray(c.input_product), partition=c.partition), None


def _finite_buchi(args, spec) -> tuple[np.ndarray, np.ndarray]:
    """(W̲, allowed) of a finite Büchi run or certificate (``--method end-components``)."""
    if args.run:
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run")
        c = run.certificate()[0]
    elif args.certificate:
        c = cert_file.load(args.certificate)[0]
    else:
        raise SpecError("--controller" if args.controller else "--scots", "a finite "
                        "abstraction is checked from its run or its certificate",
                        "give --run DIR or --certificate FILE")
    U = spec.n_inputs
    return np.asarray(c.w_under, dtype=bool), c.allowed_inputs(U)


def cmd_check_product(args, spec) -> int:
    """``check`` of a product spec (any spec with ``[spec]``, SPEC §11) or of a finite
    abstraction: verified by end components, never by the fixed-point code."""
    omega = getattr(spec, "omega", None)
    common = dict(z3=not args.no_z3, timeout=args.timeout, allow_empty=args.allow_empty)
    stem = Path(args.spec).stem               # a finite abstraction's name in the report
    if omega is None:                        # a finite Büchi spec
        if args.method != "end-components":
            raise SpecError("spec", "a finite abstraction has no dynamics for the rank check",
                            "give a system spec, or check it with --method end-components")
        w, allowed = _finite_buchi(args, spec)
        return report(args, lambda runner, bar: check_buchi_end_components(
            None, w, allowed, abstraction=spec, runner=runner, progress=bar, name=stem,
            **common),
            proofs=False)
    if args.method == "ranks":
        raise SpecError("--method", "a product run (SPEC §11) has no ranks: it is checked by "
                        "end components", "drop --method, or give --method end-components")
    system, claim, value = _product_claim(args, spec)
    if system is None:
        return report(args, lambda runner, bar: check_product(
            None, omega.automaton, omega.label_map(), claim, abstraction=spec, runner=runner,
            progress=bar, name=stem, value=value, **common), proofs=False)
    check_memory(args, system)
    decider = face_decider(system, args)
    return report(args, lambda runner, bar: check_product(
        system, omega.automaton, omega.label_map(), claim, runner=runner, progress=bar,
        face_decider=decider, value=value, **common))


__all__ = ["METHODS", "cmd_check_product", "report", "same_grid", "same_inputs"]
