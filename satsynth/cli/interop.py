"""Interoperability commands: SCOTS v0.2 ``.scs`` files (docs/scots-interop.md) and the
abstraction as one JSON document that any tool can solve."""
from __future__ import annotations

import sys
from pathlib import Path

from ..algebra.protocol import backend_names
from ..errors import SpecError
from ..formats import abstraction_json, manifest, runs, scots
from ..model.system import System
from ..synthesis.pipeline import build_abstraction, synthesize
from .common import (add_eta_arg, add_face_args, add_memory_arg, add_spec_args, face_decider,
                     load_spec, print_summary, progress_of)
from .paths import SAFE_NAME, check_output_dir, check_output_file, check_run_target


def cmd_scots_export(args) -> int:
    """Write a run directory as SCOTS ``.scs`` files (all checked before any is written)."""
    check_output_dir(args.output, "-o", [args.run_dir])
    sets = [s for s in args.sets.split(",") if s]
    written = scots.export_run(args.run_dir, args.output, sets=sets)
    for p in written:
        print(f"wrote {p}")
    return 0


def cmd_scots_import(args) -> int:
    """Read a SCOTS file into satsynth's controller/sets files (a run directory)."""
    out = Path(args.output)
    check_run_target(out, args.force, "-o")
    if args.name is not None and (not SAFE_NAME.fullmatch(args.name) or args.name == "meta"):
        raise SpecError("--name", f"{args.name!r} cannot name a set",
                        "give letters, digits and -_. (not 'meta')")
    if args.eta and not args.spec:
        raise SpecError("--eta", "has no effect without --spec", "add --spec, or drop --eta")
    f = scots.read(args.file)
    grid = f.satsynth_grid() if f.grid is not None else None
    inputs = None
    spec = None
    if args.spec:
        spec = load_spec(args, memory=False)
        if not isinstance(spec, System):
            raise SpecError("--spec", "is a finite abstraction", "give a system spec")
        if grid is not None and not scots.same_grid(grid, spec.grid):
            raise SpecError(args.file, f"its grid ({list(grid.n)} cells, lo "
                            f"{[float(v) for v in grid.lo]}) differs from the spec's "
                            f"({list(spec.grid.n)} cells, lo {[float(v) for v in spec.grid.lo]})",
                            "pass the spec and --eta the file was made with")
        grid = spec.grid
        inputs = [[float(v) for v in u] for u in spec.inputs]
    meta = manifest.manifest_meta(spec, grid)
    print(f"{args.file}: SCOTS {f.version or '?'} {f.type}"
          + (f", grid {list(grid.n)} ({grid.size} cells)" if grid is not None else ""))
    if f.type == "STATICCONTROLLER":
        c = f.controller(inputs=inputs, grid=grid)
        allowed, _ = f.allowed(inputs=inputs)
        many = int((allowed.sum(axis=1) > 1).sum())
        runs.save_files(out, meta, {"w_under": c.domain}, grid, c, force=args.force, field_="-o",
                        allowed=allowed if many else None)
        print(f"winning domain: {int(c.domain.sum())} cells; inputs {c.inputs}"
              + (f"; {many} states list several inputs: all kept (controller.npz 'allowed'; "
                 "'table' holds the lowest)" if many else ""))
        print(f"wrote {out}/controller.npz, {out}/sets.npz (set w_under = the winning domain)")
    elif f.points is not None or f.domain_rows is not None:
        name = args.name or Path(args.file).stem
        if not SAFE_NAME.fullmatch(name) or name == "meta":
            raise SpecError("--name", f"the file name {name!r} cannot name a set",
                            "give --name NAME (letters, digits and -_.)")
        m = f.mask()
        runs.save_files(out, meta, {name: m}, grid, force=args.force, field_="-o")
        print(f"set {name!r}: {int(m.sum())} cells; wrote {out}/sets.npz")
    elif grid is not None:
        print(f"grid only: lo {[float(v) for v in grid.lo]}, hi {[float(v) for v in grid.hi]}, "
              f"eta {[float(v) for v in grid.eta]}")
    return 0


def cmd_abstraction_export(args) -> int:
    """Compute the abstraction of a spec and write it as JSON."""
    check_output_file(args.output, "-o", [args.spec])
    prog = progress_of(args)
    spec = load_spec(args)
    a, t = build_abstraction(spec, progress=prog.bar("abstraction"),
                             face_decider=face_decider(spec, args))
    prog.done()
    p = abstraction_json.save(a, args.output)
    print(f"wrote {p}: {int(a.valid.sum())} cells, {a.n_inputs} inputs ({t:.2f}s abstraction)")
    return 0


def cmd_abstraction_run(args) -> int:
    """Synthesise from an abstraction JSON file (every set and the controller)."""
    if args.out:
        check_run_target(args.out, args.force, "--out")
    a = abstraction_json.load(args.file)
    prog = progress_of(args)
    r = synthesize(a, backend=args.backend, name=a.info.get("name", Path(args.file).stem),
                   progress=prog.fixpoint)
    prog.done()
    s = r.summary()
    print_summary(s, out=sys.stdout)
    if args.out:
        runs.save_run(r, args.out, force=args.force, field_="--out")
        print(f"wrote {args.out}/summary.json, sets.npz, controller.npz")
    return 0


def register(sub) -> None:
    """The ``scots-export``, ``scots-import``, ``abstraction-export`` and ``abstraction-run``
    commands."""
    e = sub.add_parser("scots-export", help="write a run as SCOTS v0.2 .scs files",
                       description="Write the grid (grid.scs), sets of cells (SET_OF_GRIDPOINTS) "
                       "and the controller (controller.scs, STATICCONTROLLER) of a `satsynth run` "
                       "directory as SCOTS v0.2 text files (docs/scots-interop.md).")
    e.add_argument("run_dir", metavar="RUNDIR", help="a directory written by `satsynth run`")
    e.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    e.add_argument("--sets", default="w_under", help="comma-separated sets to write, or 'all' "
                   "(default w_under)")
    e.set_defaults(func=cmd_scots_export)

    i = sub.add_parser("scots-import", help="read a SCOTS v0.2 .scs file into satsynth files",
                       description="Read a SCOTS STATICCONTROLLER (→ controller.npz + sets.npz), "
                       "SET_OF_GRIDPOINTS or WINNINGDOMAIN (→ sets.npz) or UNIFORMGRID file.")
    i.add_argument("file", metavar="FILE.scs")
    i.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    i.add_argument("--spec", metavar="SPEC.toml", help="check the grid against this system and "
                   "map input grid points to its inputs")
    add_eta_arg(i, "cell size for --spec")
    i.add_argument("--name", help="name of the imported set (default: the file name)")
    i.add_argument("--force", action="store_true", help="replace an existing run in DIR")
    add_memory_arg(i)
    i.set_defaults(func=cmd_scots_import)

    e = sub.add_parser("abstraction-export", help="write the abstraction as JSON",
                       description="Compute the abstraction of a spec and write it as one JSON "
                       "document (boxes + sink flags, or successor lists; docs/scots-interop.md); "
                       "a .gz name compresses it.")
    add_spec_args(e, backend=False)
    add_face_args(e)
    e.add_argument("-o", "--output", required=True, metavar="FILE.json[.gz]")
    e.set_defaults(func=cmd_abstraction_export)
    r = sub.add_parser("abstraction-run", help="synthesise from an abstraction JSON file",
                       description="Read an abstraction JSON file and compute every set and the "
                       "controller, as `satsynth run` does from a spec.")
    r.add_argument("file", metavar="FILE.json[.gz]")
    r.add_argument("--backend", default="explicit", choices=backend_names())
    r.add_argument("--out", metavar="DIR", help="also write the run directory")
    r.add_argument("--force", action="store_true", help="replace an existing run in DIR")
    r.set_defaults(func=cmd_abstraction_run)
