"""``satsynth check``: verify a certificate, or a controller from elsewhere, against a spec
(docs/checking.md). This module reads the files and passes arrays to the checker
(:mod:`satsynth.verify.check`), which never reads a file itself.

Exit 0 certified, 1 refuted (the first failing cell named) or not certified (a z3 unknown or
timeout), 2 bad input.
"""
from __future__ import annotations

import sys

import numpy as np

from ..errors import SpecError
from ..formats import certificate as cert_file
from ..formats import manifest, runs, scots
from ..model.system import System
from ..verify.check import ValueClaim, check
from ..verify.check_partition import check_refined
from ..verify.check_product import check_buchi_end_components
from ..verify.reach import check_options
from .check_product import METHODS, cmd_check_product, report, same_grid, same_inputs
from .storm import cmd_check_storm
from ..verify.runners import check_scheduler
from .common import (add_eta_arg, add_face_args, add_memory_arg, add_proof_args, check_memory,
                     face_decider, load_spec)


def _from_scots(args, spec: System):
    f = scots.read(args.scots, "controller", "--scots")
    if not scots.same_grid(f.satsynth_grid(), spec.grid):
        raise SpecError(args.scots, f"its grid ({list(f.satsynth_grid().n)} cells) differs "
                        f"from the spec's ({list(spec.grid.n)} cells)",
                        "pass the spec and --eta the controller was made for")
    allowed, _ = f.allowed(inputs=[[float(v) for v in u] for u in spec.inputs])
    w = allowed.any(axis=1)
    if args.scots_domain:
        d = scots.read(args.scots_domain, "domain", "--scots-domain")
        if d.grid is not None and not scots.same_grid(d.satsynth_grid(), spec.grid):
            raise SpecError(args.scots_domain, f"its grid ({list(d.satsynth_grid().n)} cells, "
                            f"lo {[float(v) for v in d.satsynth_grid().lo]}) differs from the "
                            f"spec's ({list(spec.grid.n)} cells, lo "
                            f"{[float(v) for v in spec.grid.lo]})",
                            "give the winning domain on the controller's grid")
        w = d.mask()
        if len(w) != spec.grid.size:
            raise SpecError(args.scots_domain, f"has {len(w)} grid points, the spec "
                            f"{spec.grid.size} cells", "give the winning domain of this grid")
    return w, allowed, None, None


def _from_controller(path, spec: System):
    c = runs.load_controller(path)
    if c.input_product is not None:
        raise SpecError(str(path), "holds input_product (a product controller, SPEC §11) but the "
                        "spec has no [spec]", "give the product spec it was made for")
    same_grid(c.grid, spec, str(path))
    same_inputs(c.inputs, spec, str(path))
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
    return allowed.any(axis=1), allowed, None, c.partition


def _from_certificate(path, spec: System, loaded=None):
    """(W̲, allowed, rank, partition) of a certificate file (``loaded``: what
    ``cert_file.load_with_partition`` gave; the partition of a refined run's, else None)."""
    c, grid, inputs, part = loaded if loaded is not None else cert_file.load_with_partition(path)
    if c.info.get("phi_override"):
        print(f"satsynth: note: {path} comes from a run with an overridden Φ (e.g. --tighten); "
              "check rebuilds the spec's own abstraction, on which closure may fail",
              file=sys.stderr)
    same_grid(grid, spec, str(path))
    same_inputs(inputs, spec, str(path))
    U = len(spec.inputs)
    if c.allowed is not None and c.allowed.shape[1] != U:
        raise SpecError(f"{path}:allowed", f"has {c.allowed.shape[1]} inputs, the spec {U}",
                        "give one column per input")
    t = np.asarray(c.table)
    if c.allowed is None and ((t < -1) | (t >= U)).any():
        raise SpecError(f"{path}:table", "an input index outside -1..U-1",
                        "give the index into the spec's inputs, -1 for none")
    return c.w_under, c.allowed_inputs(U), c.rank, part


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


def cmd_check(args) -> int:
    """Load the spec and the certificate (or controller), check it, print the verdicts."""
    if args.storm or args.storm_exact:
        if not args.run:
            raise SpecError("--storm", "Storm checks a run", "give --run DIR")
        return cmd_check_storm(args)
    check_options(args.timeout, None, args.jobs)
    if args.scots_domain and not args.scots:
        raise SpecError("--scots-domain", "given without --scots", "add --scots FILE")
    if args.scheduler is not None:   # before any file is read
        check_scheduler(args.scheduler)
    spec = load_spec(args, memory=False)
    if not isinstance(spec, System) or spec.omega is not None:
        return cmd_check_product(args, spec)     # SPEC §11: by end components
    value = None
    if args.run:   # verified through its manifest, of this spec; η taken from the run
        run = manifest.open_run(args.run, spec=spec, eta=args.eta, field_="--run",
                                refined=True)
        spec = run.system or spec
        loaded = run.certificate()
        _same_as_run(run, loaded[0])
        w, allowed, rank, part = _from_certificate(run.where(cert_file.FILE_NAME), spec,
                                                   (*loaded, run.partition()))
        if run.has("probability.npz"):   # step two's V (SPEC §9), beside W̲ (per cell)
            p = run.probability()
            value = ValueClaim(p.v_lower[None, :], p.table[None, :],
                               np.asarray(w, bool)[None, :])
    elif args.certificate:
        w, allowed, rank, part = _from_certificate(args.certificate, spec)
    elif args.scots:
        w, allowed, rank, part = _from_scots(args, spec)
    else:
        w, allowed, rank, part = _from_controller(args.controller, spec)
    check_memory(args, spec)
    decider = face_decider(spec, args)
    opts = dict(z3=not args.no_z3, timeout=args.timeout, face_decider=decider,
                allow_empty=args.allow_empty)
    if part is not None:     # a refined run's certificate (issue 21): per partition cell
        if args.method == "end-components":
            raise SpecError("--method", "end-components does not take a refined run's cells",
                            "use --method ranks (the default)")
        return report(args, lambda runner, bar: check_refined(
            spec, part, w, allowed, rank, runner=runner, progress=bar, value=value, **opts))
    if args.method == "end-components":    # SPEC §11's check of GF target, beside the ranks
        return report(args, lambda runner, bar: check_buchi_end_components(
            spec, w, allowed, runner=runner, progress=bar, **opts))
    return report(args, lambda runner, bar: check(spec, w, allowed, rank, runner=runner,
                                                  progress=bar, value=value, **opts))


def register(sub) -> None:
    """The ``check`` command."""
    p = sub.add_parser(
        "check", help="verify a certificate or a controller (SAT + z3, independent of the "
        "fixed-point code)",
        description="Rebuild the abstraction from SPEC, check SPEC §10's closure, rank and "
        "progress conditions by SAT (cross-checked by numpy) and prove every used box with z3; "
        "a product run (SPEC §11) or --method end-components: the end-component check of the "
        "fixed controller, and the same z3 proofs. Exit 0 certified, 1 refuted or not "
        "certified, 2 bad input (docs/checking.md).")
    p.add_argument("spec", help="the spec TOML file the certificate is for (a finite one: "
                   "product runs and --method end-components only)")
    add_eta_arg(p, "cell size (as for run)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", metavar="DIR", help="a run directory (its certificate.npz; "
                     "a product run: W_under_product and input_product)")
    src.add_argument("--certificate", metavar="FILE", help="a certificate.npz")
    src.add_argument("--scots", metavar="FILE.scs", help="a SCOTS v0.2 StaticController "
                     "(every allowed input is checked; ranks computed)")
    src.add_argument("--controller", metavar="FILE.npz", help="a bare controller.npz (ranks "
                     "computed by an attractor; a product controller: its input_product, "
                     "claimed where it gives an input)")
    p.add_argument("--scots-domain", metavar="W.scs", help="with --scots: the winning domain "
                   "(default: the states with an input)")
    p.add_argument("--method", choices=METHODS, default=None, help="a Büchi claim: SPEC §10's "
                   "ranks (the default) or SPEC §11's end-component check of the fixed "
                   "controller; a product run is always checked by end components")
    p.add_argument("--json", action="store_true", help="print the verdicts as JSON")
    p.add_argument("--allow-empty", action="store_true", help="accept an empty W_under (it "
                   "claims nothing) as certified, exit 0; without it an empty claim exits 1")
    p.add_argument("--storm", action="store_true", help="with --run: let Storm check the "
                   "closed loop (and V of a --probability run) instead (pip install "
                   "'satsynth[storm]'; docs/checking.md)")
    p.add_argument("--storm-exact", action="store_true", help="with --storm: repeat the "
                   "almost-sure checks on the Rational model")
    p.add_argument("--no-z3", action="store_true", help="check the abstraction only (no proofs)")
    add_face_args(p)
    add_memory_arg(p)
    add_proof_args(p, "z3 tasks", "append proof results here and resume from them "
                   "(default with --run: DIR/check-checkpoint.jsonl)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_check)
