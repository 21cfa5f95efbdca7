"""The Storm side of ``export`` and ``check`` (issue 22; SPEC §9, §10; docs/checking.md,
"Checking with Storm"): ``export --run DIR --what closed-loop|imdp --format drn|prism`` and
``check --run DIR --storm [--storm-exact]``.

A run is read through its manifest (:func:`~satsynth.formats.manifest.open_run`: every file
verified, of this spec); the abstraction is rebuilt from the spec on the run's grid with the
same face decider as ``run`` (or is the finite spec itself), W̲ and the controller come from the
run's certificate, L̄ from ``sets.npz`` and V from ``probability.npz``. A product run (SPEC §11,
``automaton.hoa``) has no certificate: its automaton, W̲_product and ``input_product`` come from
the run, the labels from the spec, and the closed loop is the product one
(:func:`~satsynth.synthesis.explicit_product.closed_loop_product`). A refined run (issue 21)
is rebuilt on its partition with step two's bounds per cell
(:func:`~satsynth.abstraction.partition_probability.partition_imdp`), a product one with its
partition cells' own labels: the same models, over partition cells.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..abstraction.core import Abstraction, abstract
from ..abstraction.labels import labels_of_spec
from ..abstraction.partition_probability import partition_imdp
from ..abstraction.refine import LevelCache
from ..errors import SpecError
from ..formats import manifest, storm_files
from ..model.partition import Partition
from ..model.system import System
from ..model.automata.parity import ParityAutomaton
from ..synthesis.explicit_models import DEFAULT_DELTA, ExplicitModel, StateSpace, closed_loop, \
    interval_mdp
from ..synthesis.explicit_product import closed_loop_product, first_states, interval_mdp_product
from ..verify.storm import FAILS, FIRST, StormVerdict, describe_failure
from .common import face_decider, load_spec, print_verdict
from .paths import check_output_file, distinct, spec_inputs

STORM_WHATS = ("closed-loop", "imdp")


@dataclass
class RunModels:
    """What the Storm commands need of one run."""

    name: str
    abstraction: Abstraction
    system: System | None
    w_under: np.ndarray
    allowed: np.ndarray
    l_over: np.ndarray
    v_lower: np.ndarray | None
    tolerance: float = 0.0      # step two's stopping tolerance (probability.npz)
    seconds: float = 0.0        # rebuilding the abstraction
    automaton: ParityAutomaton | None = None     # a product run (SPEC §11): the rest too
    masks: np.ndarray | None = None              # valuation masks [2^|AP|, cells]
    w_product: np.ndarray | None = None          # W̲_product [|Q|, cells]
    input_product: np.ndarray | None = None      # the controller with memory [|Q|, cells]
    v_table: np.ndarray | None = None            # step two's input per cell (−1: none)
    l_product: np.ndarray | None = None          # L̄_product [|Q|, cells]
    v_product: np.ndarray | None = None          # step two on the product: V [|Q|, cells]
    v_product_table: np.ndarray | None = None    # and its controller (−1: none)

    def uncontrolled(self) -> tuple[int, int, list[dict]]:
        """SPEC §10's domain condition on the claim: (claimed states, how many of them are no
        state cell or get no input, the first few described). W̲ with the certificate's
        inputs; a product run's W̲_product with ``input_product`` (SPEC §11). A claimed state
        without an input refutes the claim — ``check``'s ``domain`` row — and leaves the
        closed loop undefined."""
        a = self.abstraction
        valid = np.asarray(a.valid, dtype=bool)
        space = StateSpace(a, np.zeros(0, dtype=np.int64), np.zeros(a.n_cells, dtype=bool))
        if self.automaton is None:
            w = np.asarray(self.w_under, dtype=bool)
            xs = np.flatnonzero(w & ~(valid & np.asarray(self.allowed, bool).any(axis=1)))
            qs = np.full(len(xs), -1)
        else:
            if self.w_product is None or self.input_product is None:
                raise SpecError("--run", "a product run without its product arrays",
                                "rerun `satsynth run`")
            w = np.asarray(self.w_product, dtype=bool)
            inp = np.asarray(self.input_product)
            qs, xs = np.nonzero(w & ~(valid[None, :] & (inp >= 0) & (inp < a.n_inputs)))
        first = []
        for q, x in zip(qs[:FIRST].tolist(), xs[:FIRST].tolist()):
            f = space.describe(x)
            f.pop("name", None)
            if self.automaton is not None:     # the keys of `check`'s failures
                f["automaton_state"], f["automaton_state_name"] = q, self.automaton.names[q]
            f["reason"] = "the controller gives no input" if valid[x] else "not a state cell"
            first.append(f)
        return int(w.sum()), len(xs), first

    def closed_loop(self) -> ExplicitModel:
        """The closed-loop MDP: on the product states for a product run, else on W̲'s cells."""
        if self.automaton is None:
            return closed_loop(self.abstraction, self.w_under, self.allowed)
        if self.masks is None or self.w_product is None or self.input_product is None:
            raise SpecError("--run", "a product run without its product arrays",
                            "rerun `satsynth run`")
        return closed_loop_product(self.abstraction, self.automaton, self.masks,
                                   self.w_product, self.input_product)

    def interval_mdp(self, mode: str, controlled: bool = False,
                     claims: bool = False) -> ExplicitModel:
        """Step two's interval MDP in ``mode`` (SPEC §9; on the product states for a product
        run, SPEC §11); ``controlled``: only the run's step-two inputs; ``claims``: the cells
        (product states) of L̄ where V > 0 are states too, so that their claim is checked."""
        noise = self.system.noise_model if self.system is not None else None
        if self.automaton is None:
            l_over = self.l_over & ~(self.v_lower > 0) if claims and self.v_lower is not None \
                else self.l_over
            return interval_mdp(self.abstraction, self.w_under, l_over, noise, mode,
                                DEFAULT_DELTA, controller=self.v_table if controlled else None)
        if self.masks is None or self.w_product is None or self.l_product is None:
            raise SpecError("--run", "a product run without its product arrays",
                            "rerun `satsynth run`")
        lp = self.l_product & ~(self.v_product > 0) if claims and self.v_product is not None \
            else self.l_product
        return interval_mdp_product(self.abstraction, self.automaton, self.masks,
                                    self.w_product, lp, noise, mode, DEFAULT_DELTA,
                                    controller=self.v_product_table if controlled else None)


def load_run_models(args, need_v: bool = False) -> RunModels:
    """Open ``--run`` of the spec, rebuild its abstraction, read W̲, C, L̄ (and V)."""
    if not getattr(args, "run", None):
        raise SpecError("--run", "Storm works on a run", "add --run DIR (written by "
                        "`satsynth run`)")
    spec = load_spec(args, memory=False)
    run = manifest.open_run(args.run, spec=spec, eta=getattr(args, "eta", None), field_="--run",
                            refined=True)
    system = run.system
    part = run.partition()
    t0 = time.perf_counter()
    if part is not None:     # a refined run (issue 21): its partition's IMDP, SPEC §9 per cell
        sys_ = system or spec
        if not isinstance(sys_, System):
            raise SpecError("--run", "a refined run needs the system spec it was made from",
                            "give the spec with its [dynamics]")
        a = partition_imdp(sys_, part, LevelCache(sys_, face_decider=face_decider(sys_, args)))
    else:
        a = spec if isinstance(spec, Abstraction) else abstract(
            system or spec, face_decider=face_decider(system or spec, args))
    name = getattr(spec, "name", None) or run.manifest.get("spec", {}).get("name") or "model"
    if run.has("automaton.hoa"):
        return _product_models(str(name), run, spec, a, time.perf_counter() - t0, need_v,
                               part)
    cert, _, _ = run.certificate()
    sets = run.sets()
    w = np.asarray(cert.w_under, bool)
    if w.shape != (a.n_cells,) or sets["w_under"].shape != w.shape:
        raise SpecError("--run", "its arrays do not fit the spec's abstraction",
                        "give the spec the run was made from")
    if not np.array_equal(sets["w_under"], w):
        raise SpecError(run.where("sets.npz"), "its W_under differs from certificate.npz's",
                        "rerun `satsynth run` (the files are not one run's)")
    v, tol, table = None, 0.0, None
    if need_v and run.has("probability.npz"):
        p = run.probability()
        v, tol, table = p.v_lower, float(p.tolerance), p.table
    return RunModels(str(name), a, system, w, cert.allowed_inputs(a.n_inputs),
                     np.asarray(sets["l_over"], bool), v, tol, time.perf_counter() - t0,
                     v_table=table)


def _product_models(name: str, run, spec, a: Abstraction, seconds: float,
                    need_v: bool = False, partition: Partition | None = None) -> RunModels:
    """A product run (SPEC §11): the automaton of ``automaton.hoa``, the spec's labels as
    valuation masks (of the ``partition``'s cells for a refined run), W̲_product and
    ``input_product``."""
    omega = getattr(spec, "omega", None)
    if omega is None:
        raise SpecError("--run", "is a product run (automaton.hoa) but the spec has no [spec] "
                        "automaton", "give the spec the run was made from")
    aut = run.automaton()      # the spec's (a resealed automaton.hoa is refused)
    sets, psets = run.sets(), run.product_sets()
    wp = np.asarray(psets["w_under_product"], bool)
    inp = run.controller().input_product
    if wp.shape != (aut.n_states, a.n_cells) or inp is None or inp.shape != wp.shape:
        raise SpecError("--run", "its product arrays do not fit the spec's abstraction",
                        "give the spec the run was made from")
    masks = labels_of_spec(a, omega.label_map(), partition).valuation_masks(aut.aps)
    w = np.asarray(sets["w_under"], bool)
    rm = RunModels(name, a, getattr(run, "system", None), w,
                   np.zeros((a.n_cells, a.n_inputs), bool), np.asarray(sets["l_over"], bool),
                   None, 0.0, seconds, aut, masks, wp, np.asarray(inp, np.int64),
                   l_product=np.asarray(psets["l_over_product"], bool))
    if need_v and run.has("probability.npz"):     # step two on the product (SPEC §9, §11)
        p = run.probability()
        rm.v_lower, rm.tolerance, rm.v_table = p.v_lower, float(p.tolerance), p.table
        rm.v_product, rm.v_product_table = p.v_product, p.table_product
    return rm


def domain_row(rm: RunModels) -> StormVerdict | None:
    """The verdict ``domain`` FAILS when claimed states get no input
    (:meth:`RunModels.uncontrolled`; SPEC §10, §11), else None: the refutation ``check``
    reports too, which ``check --storm`` and ``export --what closed-loop`` give before any
    model is built (exit 1, docs/checking.md "Checking with Storm")."""
    claimed, failing, first = rm.uncontrolled()
    if not failing:
        return None
    return StormVerdict("domain", FAILS, claimed, failing, first,
                        detail="(decided before Storm: a claimed state without an input has no "
                        "closed loop)")


def cmd_export_model(args) -> int:
    """``export --what closed-loop|imdp``: write the model as DRN or PRISM explicit files."""
    fmt = args.format or "drn"
    if fmt not in storm_files.FORMATS:
        raise SpecError("--format", f"{fmt!r} is not a model format",
                        f"choose one of {list(storm_files.FORMATS)} for --what {args.what}")
    if args.reference != "plain" and args.what != "imdp":
        raise SpecError("--reference", f"is for --what imdp, not {args.what}",
                        "drop --reference")
    if args.varmap:
        raise SpecError("--varmap", "is for formula exports", "drop --varmap (the state map "
                        "is the JSON sidecar)")
    outs = storm_files.output_paths(args.output, fmt)
    inputs = spec_inputs(args.spec) + ([str(Path(args.run) / n) for n in manifest.RUN_FILES]
                            if args.run else [])
    for p in outs:
        check_output_file(str(p), "-o", inputs)
    distinct([("-o", p) for p in outs])
    rm = load_run_models(args)
    if args.what == "closed-loop":
        row = domain_row(rm)
        if row is not None:     # a refuted claim has no closed loop (exit 1, as `check`)
            print(f"satsynth: refuted: --run: {row.failing} claimed state(s) without an input, "
                  f"the first {describe_failure(row.first[0])} — the run's claim fails the "
                  "domain condition, so it has no closed loop (`satsynth check` reports it)",
                  file=sys.stderr)
            return 1
    t0 = time.perf_counter()
    m = rm.closed_loop() if args.what == "closed-loop" else rm.interval_mdp(args.reference)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    paths = storm_files.write(m, args.output, fmt, rm.name)
    t_write = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in paths)
    print(f"{args.what}: {m.n_states} states, {m.n_choices} choices, {m.n_transitions} "
          f"transitions; wrote {fmt} to {', '.join(str(p) for p in paths)} ({size:,} bytes; "
          f"model {t_build:.2f} s, files {t_write:.2f} s)")
    return 0


def cmd_check_storm(args) -> int:
    """``check --storm``: the Storm verdicts of a run (exit 0 only if every property holds)."""
    from ..verify import storm
    storm.stormpy_module()      # before any work: exit 2 naming the extra
    rm = load_run_models(args, need_v=True)
    verdicts = []
    stats: dict = {"abstraction_seconds": round(rm.seconds, 3)}
    row = domain_row(rm)
    if row is not None:     # refuted before Storm: there is no closed loop to give it
        return print_verdict(storm.StormReport(rm.name, [row], stats), args.json)
    t0 = time.perf_counter()
    cl = rm.closed_loop()
    stats.update({"states": cl.n_states, "choices": cl.n_choices,
                  "transitions": cl.n_transitions,
                  "model_seconds": round(time.perf_counter() - t0, 3)})
    t0 = time.perf_counter()
    check_cl = storm.check_closed_loop if rm.automaton is None else \
        storm.check_product_closed_loop
    verdicts += check_cl(cl)
    if args.storm_exact:
        verdicts += check_cl(cl, exact=True)
    if rm.automaton is not None:
        stats.update({k: cl.info[k] for k in ("product_states", "reading_states")})
    if rm.v_lower is not None:
        # a cell (product state) of L̄ where V claims something is a state of both references
        lo = rm.interval_mdp("merged", claims=True)
        hi = rm.interval_mdp("delta", controlled=True, claims=True)
        if rm.automaton is None:
            verdicts += storm.check_values(lo, hi, rm.v_lower, rm.tolerance, rm.w_under)
        elif rm.v_product is None or rm.masks is None:
            raise SpecError("--run", "a product run's probability.npz without product values",
                            "rerun `satsynth run SPEC --probability`")
        else:
            verdicts += storm.check_values(lo, hi, rm.v_product, rm.tolerance, rm.w_product,
                                           rm.v_lower, first_states(rm.automaton, rm.masks))
        stats["imdp_states"] = lo.n_states
    stats["storm_seconds"] = round(time.perf_counter() - t0, 3)
    claim = rm.w_under if rm.automaton is None else rm.w_product
    if not args.allow_empty and (claim is None or not np.asarray(claim).any()):
        # every property holds vacuously on no state: an empty claim is not a pass
        # (docs/checking.md, as for `check` without --storm)
        what = "W_under" if rm.automaton is None else "W_under_product"
        verdicts.append(storm.StormVerdict(
            "claim", storm.NOT_CERTIFIED, 0, 0,
            detail=f"({what} is empty: the run claims nothing, so it certifies nothing; "
                   "pass --allow-empty to accept an empty claim)"))
    return print_verdict(storm.StormReport(rm.name, verdicts, stats), args.json)


__all__ = ["cmd_export_model", "cmd_check_storm", "domain_row", "load_run_models", "STORM_WHATS"]
