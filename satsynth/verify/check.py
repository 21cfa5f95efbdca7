"""``satsynth check``: an independent certificate checker (SPEC §10; docs/checking.md).

Given a system and a certificate ``(W̲, A, r)`` — W̲ a cell mask, A the allowed inputs per cell
(one for a synthesised controller, several for one from SCOTS), r the ranks (computed here by
:func:`~.check_ranks.attractor_ranks` when a controller comes without them) — :func:`check`

1. rebuilds the abstraction from the system (``abstraction.abstract``; never read from a run);
2. decides every condition of SPEC §10 on it twice: as incremental SAT queries over the SAT
   backend's encoding (:mod:`.check_sat`) and by plain numpy (:mod:`.check_conditions`); the two
   must agree — on the verdict, and the SAT counterexample must be a failing cell of numpy's —
   or it is an internal error;
3. proves with z3 the Φ of every used pair and the box faces Φ does not imply
   (:mod:`.check_boxes`), through a task runner (inline, the process pool, or Dask).

The first failing condition names its lowest failing cell (id, index, centre), the input, and
the successor that breaks it. A z3 ``unknown`` or timeout makes the verdict "not certified",
never a pass. Nothing here calls the fixed-point code.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Callable, Sequence

import numpy as np

from ..abstraction.core import abstract
from ..errors import InternalError, SpecError
from ..model.system import System
from .check_boxes import Claim, claim_tasks, derive_claims, phi_tasks
from .check_conditions import CONDITIONS, SINK, evaluate
from .check_ranks import attractor_ranks
from .check_sat import SatCheck
from .check_value import ValueClaim, check_value
from .prove import DEFAULT_TIMEOUT, QueryResult, Status
from .reach import VerifyTask, prove_faces

#: ``runner(system, tasks, progress) -> results`` (one list of QueryResult per task, in order)
Runner = Callable[[System, Sequence[VerifyTask], Any], list]
#: verdicts of one condition
HOLDS, FAILS, NOT_CERTIFIED, SKIPPED = "holds", "fails", "not certified", "skipped"


def inline_runner(system: System, tasks: Sequence[VerifyTask], progress=None) -> list:
    """Run the proof tasks in this process (the pool's inline path)."""
    from .pool import run_tasks
    return run_tasks(system, prove_faces, tasks, 1, progress)


@dataclass
class Verdict:
    """One condition's verdict, with its first failure (a dict for the report) if any."""

    condition: str
    status: str
    detail: str = ""
    failure: dict | None = None
    seconds: float = 0.0
    count: int = 0            # failing cells (conditions) or failing queries (boxes)


@dataclass
class CheckReport:
    """Everything :func:`check` found (``to_json`` for ``--json``)."""

    name: str
    cells: int
    used_pairs: int
    verdicts: list[Verdict]
    ranks: str                        # "given" or "computed" ("none": the end-component check)
    stats: dict = field(default_factory=dict)
    method: str = "ranks"             # or "end-components" (SPEC §11, :mod:`.check_product`)
    product: bool = False             # a product run: ``cells`` counts product states

    @property
    def certified(self) -> bool:
        """Every condition holds (z3 included unless skipped by the caller)."""
        return all(v.status == HOLDS for v in self.verdicts if v.status != SKIPPED)

    @property
    def refuted(self) -> bool:
        """Some condition fails with a counterexample."""
        return any(v.status == FAILS for v in self.verdicts)

    @property
    def first_failure(self) -> Verdict | None:
        """The first condition (in report order) that does not hold."""
        for v in self.verdicts:
            if v.status in (FAILS, NOT_CERTIFIED):
                return v
        return None

    def to_json(self) -> dict:
        """The report as a JSON-ready dict."""
        verdict = "certified" if self.certified else "refuted" if self.refuted else \
            "not certified"
        return {"name": self.name, "verdict": verdict,
                "product_states_in_w_under" if self.product else "cells_in_w_under": self.cells,
                "used_pairs": self.used_pairs, "ranks": self.ranks, "method": self.method,
                "conditions": [{"condition": v.condition, "status": v.status,
                                "detail": v.detail, "failing": v.count,
                                "seconds": round(v.seconds, 3), "failure": v.failure}
                               for v in self.verdicts],
                "first_failure": None if self.first_failure is None else
                self.first_failure.failure, "stats": self.stats}

    def format(self) -> str:
        """The text ``satsynth check`` prints: one line per condition, then the verdict."""
        how = f"ranks {self.ranks}" if self.method == "ranks" else "by end components"
        what = "|W_under_product| = " if self.product else "|W_under| = "
        lines = [f"check {self.name}: {what}{self.cells}, {self.used_pairs} used "
                 f"(cell, input) pairs, {how}"]
        w = max([9] + [len(v.condition) for v in self.verdicts])
        for v in self.verdicts:
            lines.append(f"  {v.condition:<{w}} {v.status.upper():<14} {v.detail}")
            if v.failure is not None:
                lines.append(f"  {'':<{w}} first: {describe_failure(v.failure)}")
        f = self.first_failure
        if f is None and self.cells == 0:   # only with allow_empty (else the "claim" verdict)
            lines.append("W_under is EMPTY: the certificate claims nothing (trivially certified, "
                         "accepted by --allow-empty)")
        if f is None:
            skipped = [v for v in self.verdicts if v.status == SKIPPED]
            lines.append("CERTIFIED" + ("" if not skipped else " (a finite abstraction: "
                                        "nothing for z3 to prove)" if all(
                                            v.detail.startswith("a finite") for v in skipped)
                                        else " on the abstraction (z3 part skipped)"))
        else:
            head = "REFUTED" if f.status == FAILS else "NOT CERTIFIED"
            lines.append(f"{head}: {f.condition} — {describe_failure(f.failure or {})}")
        return "\n".join(lines)


def describe_failure(fl: dict) -> str:
    """One line naming the failing cell, input, successor and reason."""
    if fl.get("cell") is None:
        return str(fl.get("reason", ""))
    if fl.get("index") is None:       # a finite abstraction's cell: its name
        parts = [f"cell {fl.get('cell')}" + (f" ({fl['name']})" if fl.get("name") else "")]
    else:
        parts = [f"cell {fl.get('cell')} (index {fl.get('index')}, centre {fl.get('centre')})"]
    if fl.get("automaton_state") is not None:
        parts[0] += f", automaton state {fl['automaton_state']}"
        if fl.get("automaton_state_name") not in (None, str(fl["automaton_state"])):
            parts[0] += f" ({fl['automaton_state_name']})"
    if fl.get("input") is not None:
        parts.append(f"input {fl['input']} {fl.get('input_vector', '')}".rstrip())
    if fl.get("successor") is not None:
        parts.append(f"successor {fl['successor']}")
    parts.append(str(fl.get("reason", "")))
    return ", ".join(parts)


def _cell_info(system: System, cell: int) -> dict:
    g = system.grid
    idx = [int(v) for v in g.unflat(np.array([cell]))[0]]
    centre = [round(float(v), 12) for v in g.cell_center(np.array([cell]))[0]]
    return {"cell": int(cell), "index": idx, "centre": centre}


def _failure(system: System, cell: int, u: int | None, succ: int | None, reason: str) -> dict:
    return failure_dict(lambda c: _cell_info(system, c), system.inputs, cell, u, succ, reason)


def failure_dict(info: Callable[[int], dict], inputs, cell: int, u: int | None,
                 succ: int | None, reason: str) -> dict:
    """A failing cell for the report: ``info(cell)`` (id, index, centre; a refined run's cells
    add their level), the input and its vector, the breaking successor in words, the reason."""
    out = info(cell)
    out["input"] = None if u is None else int(u)
    if u is not None:
        out["input_vector"] = [float(v) for v in inputs[u]]
    if succ is None:
        out["successor"] = None
    elif succ == SINK:
        out["successor"] = "φ (the sink)"
    else:
        si = info(succ)
        where = ", ".join(f"{k} {si[k]}" for k in ("level", "index", "centre") if k in si)
        out["successor"] = f"cell {si['cell']} ({where})"
    out["reason"] = reason
    return out


def certificate_shapes(w_under, allowed, N: int, U: int, what: str, fix: str
                       ) -> tuple[np.ndarray, np.ndarray]:
    """W̲ and the allowed inputs as arrays of ``N`` cells and ``U`` inputs, else exit 2
    (``what``: the spec's cells or a partition's)."""
    w = np.asarray(w_under, dtype=bool)
    A = np.asarray(allowed, dtype=bool)
    if w.shape != (N,) or A.shape != (N, U):
        raise SpecError("certificate", f"arrays for {w.shape[0]} cells and "
                        f"{A.shape[1] if A.ndim == 2 else '?'} inputs, {what} has {N} cells "
                        f"and {U} inputs", fix)
    return w, A


def check(system: System, w_under: np.ndarray, allowed: np.ndarray,
          rank: np.ndarray | None = None, *, z3: bool = True, timeout: float = DEFAULT_TIMEOUT,
          runner: Runner | None = None, progress=None, phi_override=None,
          sat: bool = True, abstraction=None, z3_cells: np.ndarray | None = None,
          face_decider=None, allow_empty: bool = False,
          value: ValueClaim | None = None) -> CheckReport:
    """Check a certificate against ``system`` (the module docstring). ``rank=None`` computes the
    ranks by the attractor; ``phi_override`` is passed to the abstraction (``--tighten``, and
    the mutation tests) and ``face_decider`` (SPEC §3: the z3 decider ``satsynth run`` used, so
    that the rebuilt abstraction is the run's); ``runner`` runs the z3 tasks (default: inline).

    ``abstraction`` replaces the rebuilt one (a hand-made abstraction whose boxes are still
    proved against ``system``: the tests of the direct-claim path); ``z3_cells`` proves only
    the boxes of those cells — a refutation there is a refutation, but a pass is "not
    certified" (only a sample was proved).

    An empty W̲ claims nothing, so every condition holds of it: unless ``allow_empty``, it gets
    a verdict "claim" that is "not certified" (``check`` exits 1 saying why), so that a
    controller read from the wrong file, or with the wrong domain, is never certified
    silently.

    ``value`` (step two's V of a ``--probability`` run, SPEC §9) adds the rows of
    :func:`value_rows`, and its pairs ``(x, σ(x))`` join the z3 proofs: the transition bounds
    V is checked against are derived from their Φ."""
    if not isinstance(system, System):
        raise SpecError("spec", "check needs a system with dynamics", "give a system spec")
    t_abs = time.perf_counter()
    a = abstraction if abstraction is not None else abstract(
        system, phi_override=phi_override, face_decider=face_decider)
    stats: dict[str, Any] = {"abstraction_seconds": round(time.perf_counter() - t_abs, 3)}
    U = a.n_inputs
    w, A = claim_arrays(a, w_under, allowed)
    verdicts, ev, ranks_kind = condition_verdicts(
        a, w, A, rank, sat, stats, lambda c, u, sx, why: _failure(system, c, u, sx, why))
    pairs = np.flatnonzero(ev.allowed.reshape(-1)).astype(np.int64)
    if value is not None:
        verdicts += value_rows(a, system.noise_model, value,
                               lambda x, q, u, why: _failure(system, x, u, None, why))
        pairs = np.union1d(pairs, value_pairs(a, value))
    if z3:
        sample = z3_cells is not None
        if sample:
            pairs = pairs[np.isin(pairs // U, np.asarray(z3_cells, dtype=np.int64))]
        v = prove_boxes(system, a, pairs, timeout, runner or inline_runner, progress, stats)
        if sample and v.status == HOLDS:
            v.status = NOT_CERTIFIED
            v.detail += " — a sample only"
            v.failure = {"reason": "only the boxes of a sample of cells were proved"}
        verdicts.append(v)
    else:
        verdicts.append(Verdict("boxes", SKIPPED, "z3 part not run (--no-z3)"))
    verdicts += empty_claim(ev.w, allow_empty)
    return CheckReport(system.name, int(ev.w.sum()), int(ev.allowed.sum()), verdicts, ranks_kind,
                       stats)


def condition_verdicts(a, w: np.ndarray, A: np.ndarray, rank: np.ndarray | None, sat: bool,
                       stats: dict, failure: Callable[[int, int | None, int | None, str], dict]
                       ) -> tuple[list[Verdict], Any, str]:
    """The verdicts of SPEC §10's conditions on the abstraction ``a`` (ranks computed by the
    attractor when ``rank`` is None): numpy, and the SAT queries when ``sat`` (index-box
    relations), which must agree. ``failure(cell, input, successor, reason)`` describes a
    failing cell. Returns (verdicts, the numpy evaluation, "given" or "computed")."""
    ranks_kind = "given"
    if rank is None:
        t0 = time.perf_counter()
        rank = attractor_ranks(a, w, A)
        ranks_kind = "computed"
        stats["attractor_seconds"] = round(time.perf_counter() - t0, 3)
    rank = np.asarray(rank, dtype=np.int64)
    t0 = time.perf_counter()
    ev = evaluate(a, w, A, rank)
    stats["numpy_seconds"] = round(time.perf_counter() - t0, 3)
    answers = {}
    if sat:
        sc = SatCheck(a, w, A, rank)
        answers = sc.run()
        stats["sat"] = sc.stats()
    verdicts = []
    for cond in CONDITIONS:
        failing = ev.failing[cond]
        v = Verdict(cond, HOLDS, count=len(failing))
        if cond in answers:
            ans = answers[cond]
            v.seconds = ans.seconds
            sat_cell = None if ans.counterexample is None else ans.counterexample[0]
            if (sat_cell is None) != (len(failing) == 0) or (
                    sat_cell is not None and sat_cell not in set(failing.tolist())):
                raise InternalError(f"check: the SAT and numpy evaluations of {cond} disagree "
                                    f"(SAT counterexample {ans.counterexample}, numpy "
                                    f"{len(failing)} failing cells {failing[:5].tolist()})")
            v.detail = f"{ans.queries} SAT quer{'y' if ans.queries == 1 else 'ies'}"
        else:
            v.detail = "numpy only"
        if len(failing):
            cell = int(failing[0])
            u, succ, reason = ev.explain(cond, cell)
            v.status = FAILS
            v.failure = failure(cell, u, succ, reason)
            v.failure["condition"] = cond
            v.detail += f"; {len(failing)} failing cell(s)"
        else:
            v.detail += ", all UNSAT" if cond in answers else ""
        verdicts.append(v)
    return verdicts, ev, ranks_kind


def empty_claim(w: np.ndarray, allow_empty: bool) -> list[Verdict]:
    """The verdict "claim" of an empty W̲ (not certified unless ``allow_empty``), or none."""
    if w.any() or allow_empty:
        return []
    reason = ("W_under is empty: the certificate claims no cell, so it certifies nothing "
              "(pass --allow-empty to accept an empty claim)")
    return [Verdict("claim", NOT_CERTIFIED, "W_under is empty",
                    failure={"condition": "claim", "cell": None, "reason": reason})]


def claim_arrays(a, w_under: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W̲, allowed) as bool arrays of the abstraction's shape, or exit 2 saying they are not
    (SPEC §10: a certificate of another spec or η)."""
    return certificate_shapes(w_under, allowed, a.n_cells, a.n_inputs, "the spec",
                              "check it against the spec (and --eta) it was made for")


def value_rows(a, noise, value: ValueClaim, describe) -> list[Verdict]:
    """The verdicts of :func:`~.check_value.check_value` on step two's claim (SPEC §9):
    ``V domain``, ``V step``, ``V reach`` (``V start`` on a product run)."""
    out = []
    for vv in check_value(a, noise, value, describe):
        fl = None if vv.failure is None else {**vv.failure, "condition": vv.condition}
        detail = vv.detail + ("" if vv.holds else f"; {vv.failing} failing state(s)")
        out.append(Verdict(vv.condition, HOLDS if vv.holds else FAILS, detail, fl, vv.seconds,
                           vv.failing))
    return out


def value_pairs(a, value: ValueClaim) -> np.ndarray:
    """The pairs ``x·U + σ(x, q)`` step two's controller uses outside W̲ (flat, unique)."""
    t = np.asarray(value.table, dtype=np.int64)
    qs, xs = np.nonzero((t >= 0) & (t < a.n_inputs) & ~np.asarray(value.goal, bool)
                        & np.asarray(a.valid, bool)[None, :])
    return np.unique(xs.astype(np.int64) * a.n_inputs + t[qs, xs])


def from_checkpoint(runner) -> int:
    """The query results ``runner`` has read from its checkpoint so far, over all its calls (0
    for a runner without one: :mod:`.runners`' count ``stats["resumed_queries"]``)."""
    return int(getattr(runner, "stats", {}).get("resumed_queries", 0))


def prove_boxes(system: System, a, pairs: np.ndarray, timeout: float, runner: Runner, progress,
                stats: dict) -> Verdict:
    """The z3 part (verdict "boxes"): Φ of every used pair (``pairs``: flat ``x·U + u``) proved,
    the claims Φ does not imply proved directly; its statistics into ``stats["z3"]``. Shared by
    the certificate check and the product check of SPEC §11 (:mod:`.check_product`)."""
    t0 = time.perf_counter()
    tasks, trivial = phi_tasks(system, a, pairs, timeout)
    claims, checked = derive_claims(system, a, pairs)
    ctasks = claim_tasks(claims, timeout)
    resumed = from_checkpoint(runner)
    results = runner(system, list(tasks) + ctasks, progress)
    if len(results) != len(tasks) + len(ctasks):
        raise InternalError(f"check: {len(results)} proof results for "
                            f"{len(tasks) + len(ctasks)} tasks")
    phi_res: list[QueryResult] = [r for rs in results[:len(tasks)] for r in rs] + trivial
    claim_res: list[QueryResult] = [r for rs in results[len(tasks):] for r in rs]
    n_q = sum(len(t[2]) for t in tasks) + sum(len(t[2]) for t in ctasks)
    stats["z3"] = {"queries": n_q, "phi_queries": sum(len(t[2]) for t in tasks),
                   "claims_checked": checked, "direct_claims": len(claims),
                   "from_checkpoint": from_checkpoint(runner) - resumed}
    return boxes_verdict(phi_res, claim_res, stats, t0, len(pairs),
                         lambda c, u, why: _failure(system, c, u, None, why))


def boxes_verdict(phi_res: list[QueryResult], claim_res: list[QueryResult], stats: dict,
                  t0: float, n_pairs: int, failure: Callable[[int, int, str], dict]) -> Verdict:
    """The verdict "boxes" from the z3 results of the Φ faces and of the direct claims
    (``stats["z3"]`` holds the query counts; CPU and seconds are added): holds when every query
    is proved, fails on a refutation, else not certified. ``failure(cell, input, reason)``
    describes the first failing pair."""
    bad = [(r.cell, r.input, 0, r) for r in phi_res if not r.ok] + \
        [(r.cell, r.input, 1, r) for r in claim_res if not r.ok]
    z = stats["z3"]
    z["z3_cpu_seconds"] = round(sum(r.cpu for r in phi_res + claim_res), 3)
    z["seconds"] = round(time.perf_counter() - t0, 3)
    reused = (f" ({z['from_checkpoint']} of them read from the checkpoint)"
              if z.get("from_checkpoint") else "")
    detail = (f"{z['queries']} z3 queries{reused}: Φ of {n_pairs} pairs, {z['direct_claims']} "
              f"face(s) not implied by Φ proved directly (of {z['claims_checked']} claims)")
    v = Verdict("boxes", HOLDS, detail, seconds=time.perf_counter() - t0, count=len(bad))
    if not bad:
        return v
    bad.sort(key=lambda t: (t[0], t[1], t[2], t[3].dim, t[3].side))
    cell, u, kind, r = bad[0]
    refuted = any(b[3].status == Status.REFUTED for b in bad)
    v.status = FAILS if refuted else NOT_CERTIFIED
    if refuted:
        cell, u, kind, r = next(b for b in bad if b[3].status == Status.REFUTED)
    what = "Φ" if kind == 0 else "box claim"
    face = f"x{r.dim + 1} {'≤' if r.side == 'hi' else '≥'} {r.bound}"
    reason = f"z3 {r.status} on the {what} face {face}"
    if r.point is not None:
        reason += f"; counterexample {[float(Fraction(p)) for p in r.point]}, f there = {r.value}"
    elif r.reason:
        reason += f" ({r.reason})"
    v.failure = failure(cell, u, reason)
    v.failure["condition"] = "boxes"
    v.failure["z3_status"] = str(r.status)
    v.detail += f"; {len(bad)} failed"
    return v


__all__ = ["check", "CheckReport", "Verdict", "Claim", "inline_runner", "describe_failure",
           "prove_boxes", "claim_arrays", "value_rows", "value_pairs", "ValueClaim",
           "boxes_verdict", "condition_verdicts", "empty_claim",
           "certificate_shapes", "failure_dict",
           "HOLDS", "FAILS", "NOT_CERTIFIED", "SKIPPED"]
