"""``satsynth check``: verify a certificate, or a controller from elsewhere, against a spec
(docs/checking.md). This module reads the files and passes arrays to the checker
(:mod:`satsynth.verify.check`), which never reads a file itself.

Exit 0 certified, 1 refuted (the first failing cell named) or not certified (a z3 unknown or
timeout), 2 bad input.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..formats import certificate as cert_file
from ..formats import manifest, runs, scots
from ..formats.atomic import probe_writable
from ..model.grid import Grid
from ..model.system import System
from ..verify.check import check
from ..verify.reach import check_options
from ..verify.runners import check_scheduler, make_runner
from ..verify.checkpoint import check_path as check_checkpoint
from .paths import check_output_file
from .common import (Progress, add_face_args, add_memory_arg, check_memory, face_decider,
                     load_spec)


def _same_inputs(got, spec: System, where: str) -> None:
    want = [[float(v) for v in u] for u in spec.inputs]
    if got is None:
        return
    g = [[float(v) for v in u] for u in got]
    if len(g) != len(want) or any(len(a) != len(b) or any(abs(x - y) > 1e-12 for x, y in
                                                         zip(a, b)) for a, b in zip(g, want)):
        raise SpecError(where, f"its inputs {g} differ from the spec's {want}",
                        "check it against the spec it was made for")


def _same_grid(grid: Grid | None, spec: System, where: str) -> None:
    if grid is None:
        raise SpecError(where, "has no grid (a finite abstraction)", "give a grid certificate")
    g = spec.grid
    if (grid.n, grid.lo, grid.hi, grid.periodic) != (g.n, g.lo, g.hi, g.periodic):
        def show(x: Grid) -> str:
            return (f"{list(x.n)} cells, lo {[float(v) for v in x.lo]}, hi "
                    f"{[float(v) for v in x.hi]}, periodic {list(x.periodic)}")
        raise SpecError(where, f"its grid ({show(grid)}) differs from the spec's ({show(g)})",
                        "pass the spec and --eta it was made with")


def _from_scots(args, spec: System):
    f = scots.read(args.scots)
    if f.type != "STATICCONTROLLER":
        raise SpecError(args.scots, f"is a {f.type} file, not a STATICCONTROLLER",
                        "give a SCOTS controller file")
    if not scots.same_grid(f.satsynth_grid(), spec.grid):
        raise SpecError(args.scots, f"its grid ({list(f.satsynth_grid().n)} cells) differs "
                        f"from the spec's ({list(spec.grid.n)} cells)",
                        "pass the spec and --eta the controller was made for")
    allowed, _ = f.allowed(inputs=[[float(v) for v in u] for u in spec.inputs])
    w = allowed.any(axis=1)
    if args.scots_domain:
        d = scots.read(args.scots_domain)
        w = d.mask()
        if len(w) != spec.grid.size:
            raise SpecError(args.scots_domain, f"has {len(w)} grid points, the spec "
                            f"{spec.grid.size} cells", "give the winning domain of this grid")
    return w, allowed, None


def _from_controller(path, spec: System):
    c = runs.load_controller(path)
    _same_grid(c.grid, spec, str(path))
    _same_inputs(c.inputs, spec, str(path))
    allowed = runs.load_allowed(path)
    table = np.asarray(c.table)
    if allowed is None:
        U = len(spec.inputs)
        if ((table < -1) | (table >= U)).any():
            raise SpecError(f"{path}:table", "an input index outside -1..U-1",
                            "give the index into the spec's inputs, -1 for none")
        allowed = np.zeros((len(table), U), dtype=bool)
        ids = np.flatnonzero(table >= 0)
        allowed[ids, table[ids]] = True
    return allowed.any(axis=1), allowed, None


def _from_certificate(path, spec: System, loaded=None):
    """(W̲, allowed, rank) of a certificate file (``loaded``: what ``cert_file.load`` gave)."""
    c, grid, inputs = loaded if loaded is not None else cert_file.load(path)
    if c.info.get("phi_override"):
        print(f"satsynth: note: {path} comes from a run with an overridden Φ (e.g. --tighten); "
              "check rebuilds the spec's own abstraction, on which closure may fail",
              file=sys.stderr)
    _same_grid(grid, spec, str(path))
    _same_inputs(inputs, spec, str(path))
    U = len(spec.inputs)
    if c.allowed is not None and c.allowed.shape[1] != U:
        raise SpecError(f"{path}:allowed", f"has {c.allowed.shape[1]} inputs, the spec {U}",
                        "give one column per input")
    t = np.asarray(c.table)
    if c.allowed is None and ((t < -1) | (t >= U)).any():
        raise SpecError(f"{path}:table", "an input index outside -1..U-1",
                        "give the index into the spec's inputs, -1 for none")
    return c.w_under, c.allowed_inputs(U), c.rank


def _same_as_run(run, cert) -> None:
    """The certificate of ``check --run`` must be the run's own claim: W̲ of sets.npz and the
    input of controller.npz on it (what simulate, scots-export and load_run use) equal to the
    certificate's — else certifying it would say nothing about the controller users run."""
    w = run.sets()["w_under"]
    table = np.asarray(run.controller().table)
    if w.shape != cert.w_under.shape or not np.array_equal(w, cert.w_under):
        raise SpecError(run.where("sets.npz"), "its W_under differs from certificate.npz's",
                        "rerun `satsynth run` (the files are not one run's)")
    if not np.array_equal(table[w], np.asarray(cert.table)[w]):
        raise SpecError(run.where("controller.npz"), "its inputs on W_under differ from "
                        "certificate.npz's", "rerun `satsynth run` (the files are not one run's)")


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


def cmd_check(args) -> int:
    """Load the spec and the certificate (or controller), check it, print the verdicts."""
    check_options(args.timeout, None, args.jobs)
    if args.scheduler is not None:   # before any file is read
        check_scheduler(args.scheduler)
    spec = load_spec(args, memory=False)
    if not isinstance(spec, System):
        raise SpecError("spec", "a finite abstraction has no dynamics to check against",
                        "give a system spec")
    if args.run:   # verified through its manifest, of this spec; η taken from the run
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run")
        spec = run.system or spec
        loaded = run.certificate()
        _same_as_run(run, loaded[0])
        w, allowed, rank = _from_certificate(run.where(cert_file.FILE_NAME), spec, loaded)
    elif args.certificate:
        w, allowed, rank = _from_certificate(args.certificate, spec)
    elif args.scots:
        w, allowed, rank = _from_scots(args, spec)
    else:
        w, allowed, rank = _from_controller(args.controller, spec)
    if args.scots_domain and not args.scots:
        raise SpecError("--scots-domain", "given without --scots", "add --scots FILE")
    check_memory(args, spec)
    prog = Progress(False if (args.quiet or args.json) else None)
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
        rep = check(spec, w, allowed, rank, z3=not args.no_z3, timeout=args.timeout,
                    runner=runner, progress=prog.bar("check: z3"),
                    face_decider=face_decider(spec, args))
    finally:
        close = getattr(runner, "close", None)
        if close is not None:
            close()
    prog.done()
    if args.json:
        json.dump(rep.to_json(), sys.stdout, indent=2, default=str)
        print()
    else:
        print(rep.format())
    return 0 if rep.certified else 1


def register(sub) -> None:
    """The ``check`` command."""
    p = sub.add_parser(
        "check", help="verify a certificate or a controller (SAT + z3, independent of the "
        "fixed-point code)",
        description="Rebuild the abstraction from SPEC, check SPEC §10's closure, rank and "
        "progress conditions by SAT (cross-checked by numpy) and prove every used box with z3. "
        "Exit 0 certified, 1 refuted or not certified, 2 bad input (docs/checking.md).")
    p.add_argument("spec", help="the system TOML file the certificate is for")
    p.add_argument("--eta", type=float, nargs="+", metavar="E", help="cell size (as for run)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", metavar="DIR", help="a run directory (its certificate.npz)")
    src.add_argument("--certificate", metavar="FILE", help="a certificate.npz")
    src.add_argument("--scots", metavar="FILE.scs", help="a SCOTS v0.2 StaticController "
                     "(every allowed input is checked; ranks computed)")
    src.add_argument("--controller", metavar="FILE.npz", help="a bare controller.npz (ranks "
                     "computed by an attractor)")
    p.add_argument("--scots-domain", metavar="W.scs", help="with --scots: the winning domain "
                   "(default: the states with an input)")
    p.add_argument("--json", action="store_true", help="print the verdicts as JSON")
    p.add_argument("--no-z3", action="store_true", help="check the abstraction only (no proofs)")
    add_face_args(p)
    add_memory_arg(p)
    p.add_argument("--timeout", type=float, default=10.0, help="z3 seconds per query (default 10)")
    p.add_argument("--no-dask", dest="dask", action="store_false",
                   help="run the z3 proofs in the process pool (--jobs) instead of Dask")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler "
                   "(default: a LocalCluster, one worker per core)")
    p.add_argument("--jobs", type=int, default=0, help="workers / processes (default 0: all "
                   "cores; 1 runs inline)")
    p.add_argument("--batch", type=int, default=0, help="z3 tasks per Dask task (default: "
                   "chosen so the per-task overhead stays small)")
    p.add_argument("--checkpoint", metavar="FILE", help="append proof results here and resume "
                   "from them (default with --run: DIR/check-checkpoint.jsonl)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_check)
