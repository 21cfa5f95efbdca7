"""``satsynth export``: a set, the controller or Fo/Fu as a formula file (DIMACS, AIGER or SMT-LIB2)
with a variable map (docs/sat-backend.md); or, with ``--run``, a run's closed-loop MDP or interval
MDP as DRN or PRISM explicit files (issue 22, :mod:`.storm`; docs/file-formats.md)."""
from __future__ import annotations

import json

import numpy as np

from ..abstraction.core import Abstraction, abstract
from ..errors import SpecError
from ..formats.atomic import atomic_files
from ..formats.formulas import FORMATS, WHATS, compute
from .common import add_face_args, add_spec_args, face_decider, load_spec, progress_of
from .paths import check_output_file, distinct
from .storm import STORM_WHATS, cmd_export_model


def cmd_export(args) -> int:
    """Compute the formula asked for and write it (and the variable map) — both or neither."""
    if args.what in STORM_WHATS:
        return cmd_export_model(args)
    if args.what not in WHATS[:6]:
        raise SpecError("--what", f"unknown set {args.what!r}", f"choose one of {list(WHATS[:6])}")
    if args.run:
        raise SpecError("--run", f"--what {args.what} is computed from the spec",
                        "drop --run, or export --what closed-loop|imdp")
    args.format = args.format or "dimacs"
    if args.format not in FORMATS:
        raise SpecError("--format", f"unknown format {args.format!r}",
                        f"choose one of {list(FORMATS)}")
    if not args.output:
        raise SpecError("-o", "no output file given", "add -o FILE")
    out = check_output_file(args.output, "-o", [args.spec])
    vm_path = check_output_file(args.varmap, "--varmap", [args.spec]) if args.varmap else None
    distinct([("-o", out), ("--varmap", vm_path)])
    spec = load_spec(args)
    prog = progress_of(args)
    a = spec if isinstance(spec, Abstraction) else abstract(
        spec, progress=prog.bar("abstraction"), face_decider=face_decider(spec, args))
    fs = compute(a, what=[args.what], progress=prog.fixpoint)
    prog.done()
    f = fs[args.what]
    with atomic_files([out] + ([vm_path] if vm_path else [])) as tmps:
        info = f.write(tmps[0], args.format)
        if vm_path:
            with open(tmps[1], "w") as fh:
                json.dump(f.varmap(args.format), fh, indent=1)
    msg = f"{f.name}: {f.kind} over {f.n_vars} variables"
    if f.kind == "set":
        msg += f", {int(np.count_nonzero(fs.alg.to_mask(f.root)))} cells"
    print(f"{msg}; wrote {args.format} to {args.output} ({info})")
    return 0


def register(sub) -> None:
    """The ``export`` command."""
    p = sub.add_parser("export", help="export a set, the controller or Fo/Fu as a formula "
                                      "(DIMACS, AIGER or SMT-LIB2) with a variable map")
    add_spec_args(p, eta=True, backend=False)
    add_face_args(p)
    p.add_argument("--what", required=True, choices=WHATS[:6] + STORM_WHATS,
                   help="which formula: " + ", ".join(WHATS[:6]) + "; or, with --run, a model "
                   "for Storm/PRISM: closed-loop (nature as the scheduler) or imdp (step two)")
    p.add_argument("--format", default=None, choices=FORMATS + ("drn", "prism"),
                   help="dimacs (default), aiger or smt2 for a formula; drn (default) or prism "
                   "for a model")
    p.add_argument("--run", metavar="DIR", help="the run whose model is exported (read through "
                   "its manifest)")
    p.add_argument("--reference", default="plain", choices=("plain", "merged", "delta"),
                   help="--what imdp: the plain interval MDP (lower bounds 0 kept: Storm loads "
                   "it but refuses to check it), or the lower (merged) / upper (delta) reference "
                   "that check --storm uses")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="output file (prism: "
                   "the stem or the .tra path; a JSON state map STEM.json beside it)")
    p.add_argument("--varmap", metavar="FILE.json", help="also write the variable map as JSON")
    p.set_defaults(func=cmd_export)
