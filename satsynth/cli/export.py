"""``satsynth export``: a set, the controller or Fo/Fu as a formula file (DIMACS, AIGER or SMT-LIB2)
with a variable map (docs/sat-backend.md); or, with ``--run``, a run's closed-loop MDP or interval
MDP as DRN or PRISM explicit files (issue 22, :mod:`.storm`; docs/file-formats.md)."""
from __future__ import annotations

import json

import numpy as np

from ..abstraction.core import Abstraction, abstract
from ..algebra.protocol import backend_names
from ..errors import SpecError
from ..formats.atomic import atomic_files
from ..formats.formulas import FORMATS, WHATS, Formula, compute
from ..formats.product_formulas import PRODUCT_WHATS, ProductFormula, compute_product
from .common import add_face_args, add_spec_args, face_decider, load_spec, progress_of
from .paths import check_output_dir, check_output_file, distinct, spec_inputs
from .storm import STORM_WHATS, cmd_export_model


def cmd_export(args) -> int:
    """Compute the formula asked for and write it (and the variable map) — both or neither."""
    if args.what in STORM_WHATS:
        return cmd_export_model(args)
    if args.what not in WHATS[:6] + PRODUCT_WHATS:
        raise SpecError("--what", f"unknown set {args.what!r}",
                        f"choose one of {list(WHATS[:6] + PRODUCT_WHATS[:2])}")
    if args.run:
        raise SpecError("--run", f"--what {args.what} is computed from the spec",
                        "drop --run, or export --what closed-loop|imdp")
    args.format = args.format or "dimacs"
    if args.format not in FORMATS:
        raise SpecError("--format", f"unknown format {args.format!r}",
                        f"choose one of {list(FORMATS)}")
    if not args.output:
        raise SpecError("-o", "no output file given", "add -o FILE")
    out = check_output_file(args.output, "-o", spec_inputs(args.spec))
    vm_path = check_output_file(args.varmap, "--varmap", spec_inputs(args.spec)) if args.varmap else None
    distinct([("-o", out), ("--varmap", vm_path)])
    it_dir = None
    if args.iterates:
        if args.what not in ITERATED:
            raise SpecError("--iterates", f"--what {args.what} is no fixed point with iterates",
                            f"give --what one of {list(ITERATED)}, or drop --iterates")
        it_dir = check_output_dir(args.iterates, "--iterates", spec_inputs(args.spec))
    spec = load_spec(args)
    omega = spec.omega
    product = omega is not None
    if product and args.what not in PRODUCT_WHATS:
        raise SpecError("--what", f"{args.what} of a spec with [spec] is not a product formula",
                        f"export --what one of {list(PRODUCT_WHATS)} (over the q and cell bits)")
    if not product and args.what in PRODUCT_WHATS[:2]:
        raise SpecError("--what", f"{args.what} needs a spec with [spec] (an automaton)",
                        "export --what w_under|w_over for a [target] spec")
    if not product and args.backend != "sat":
        raise SpecError("--backend", f"a [target] spec is exported from the sat backend, "
                        f"not {args.backend}", "drop --backend")
    prog = progress_of(args)
    a = spec if isinstance(spec, Abstraction) else abstract(
        spec, progress=prog.bar("abstraction"), face_decider=face_decider(spec, args))
    f: Formula | ProductFormula
    keep = it_dir is not None
    iterates: list[Formula | ProductFormula]
    if product:
        pfs, masks = compute_product(a, omega, args.backend, what=[args.what],
                                     keep_iterates=keep)
        f = pfs[args.what]
        count = f", {int(masks[args.what].sum())} product states" if f.kind == "set" else ""
        iterates = list(pfs.iterates.get(args.what, []))
    else:
        fs = compute(a, what=[args.what], progress=prog.fixpoint, keep_iterates=keep)
        f = fs[args.what]
        count = (f", {int(np.count_nonzero(fs.alg.to_mask(f.root)))} cells"
                 if f.kind == "set" else "")
        iterates = [g for it in fs.iterates.get(args.what, []) for g in [it["Y"], *it["Z"]]]
    prog.done()
    it_paths = [] if it_dir is None else [it_dir / (g.name + SUFFIX[args.format])
                                          for g in iterates]
    distinct([("-o", out), ("--varmap", vm_path)] + [("--iterates", q) for q in it_paths])
    with atomic_files([out] + ([vm_path] if vm_path else []) + it_paths) as tmps:
        info = f.write(tmps[0], args.format)
        if vm_path:
            with open(tmps[1], "w") as fh:
                json.dump(f.varmap(args.format), fh, indent=1)
        for g, tmp in zip(iterates, tmps[len(tmps) - len(it_paths):]):
            g.write(tmp, args.format)
    msg = f"{f.name}: {f.kind} over {f.n_vars} variables{count}"
    print(f"{msg}; wrote {args.format} to {args.output} ({info})")
    if it_dir is not None:
        print(f"wrote {len(it_paths)} iterates to {it_dir} ({args.what}_Y0{SUFFIX[args.format]} "
              f"… the outer iterates{'' if product else ' and their inner _Zj'}; the same "
              "variables as the set, so its --varmap serves them)")
    return 0


#: the fixed points whose iterates ``--iterates`` writes (the Büchi ones, SPEC §4: Y and its Z
#: list per outer iteration; the product ones, SPEC §11: the outer Y's)
ITERATED = ("w_under", "w_over", "w_under_product", "w_over_product")
#: the file suffix of each formula format
SUFFIX = {"dimacs": ".cnf", "aiger": ".aag", "smt2": ".smt2"}


def register(sub) -> None:
    """The ``export`` command."""
    p = sub.add_parser("export", help="export a set, the controller or Fo/Fu as a formula "
                                      "(DIMACS, AIGER or SMT-LIB2) with a variable map")
    add_spec_args(p, eta=True, backend=False)
    add_face_args(p)
    p.add_argument("--what", required=True, choices=WHATS[:6] + PRODUCT_WHATS[:2] + STORM_WHATS,
                   help="which formula: " + ", ".join(WHATS[:6]) + "; for a spec with [spec]: "
                   + ", ".join(PRODUCT_WHATS) + " (one formula over the automaton-state bits "
                   "q_* and the cell bits); or, with --run, a model for Storm/PRISM: "
                   "closed-loop (nature as the scheduler) or imdp (step two)")
    p.add_argument("--backend", default="sat", choices=backend_names(),
                   help="the backend that computes a product formula (default sat): sat and "
                   "sat-qe give their AIGs, bdd its BDD with the q variables, explicit masks")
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
    p.add_argument("--iterates", metavar="DIR", help="also write the fixed point's iterates, "
                   "one formula file each, into DIR (--what w_under|w_over: Y_k and its Z_j; "
                   "a product set: the outer Y_k, over the q bits too)")
    p.set_defaults(func=cmd_export)
