"""``satsynth check --storm``: Storm checks every answer (issue 22; SPEC §9, §10;
docs/checking.md, "Checking with Storm"). ``stormpy`` is optional (``pip install
satsynth[storm]``) and imported inside the functions here.

The models (:mod:`satsynth.synthesis.explicit_models`) are built **in memory**: one
``SparseMatrixBuilder.add_next_values`` call per model with custom row groups, a
``StateLabeling`` and ``SparseModelComponents`` — no DRN text is written or parsed (on robot at
η = 0.05 parsing the 3.7 MB DRN alone takes about as long as building and checking in memory).

* **Almost-sure facts** (the closed loop, nature as the scheduler): ``Pmin>=1 [G !"sink"]``,
  ``Pmin>=1 [G !"leaveW"]``, ``Pmin>=1 [G F "target"]``, on every state of W̲. Qualitative forms
  only: Storm decides them by graph analysis, never by comparing a number with 1 under a
  tolerance (a refuted mutant can have exact values of 1 − 7·10⁻¹⁰). ``exact=True`` builds the
  ``Rational`` model instead of the float one.
* **Product runs** (SPEC §11; :mod:`satsynth.synthesis.explicit_product`): on every product
  state of W̲_product ``Pmin>=1 [G !"sink"]``, ``Pmin>=1 [G !"leaveW"]`` and the max-even parity
  condition as LTL over the priority labels (:func:`product_properties`), which Storm's LTL
  model checking of MDPs decides qualitatively (automaton product, accepting end components).
* **Step two's bound V** (the interval MDP, ``uncertainty_resolution_mode=ROBUST``,
  ``Pmax=? [F "goal"]``): on every state outside W̲ with V > 0,
  ``merged − ε ≤ V ≤ δ-upper + ε`` with ε the precision the value iteration is run to
  (:data:`PRECISION`, absolute). Storm refuses a lower bound of 0, so the lower reference merges
  every successor with ``p_lo = 0`` into the sink (a lower bound on the robust value: a
  quality check of V) and the upper reference raises those bounds to δ (an upper bound on the
  robust value: V above it is unsound).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SpecError
from ..synthesis.explicit_models import ExplicitModel

#: the properties of the closed loop, in report order
BUCHI_PROPERTIES = ('Pmin>=1 [G !"sink"]', 'Pmin>=1 [G !"leaveW"]', 'Pmin>=1 [G F "target"]')
#: the absolute precision of Storm's robust value iteration
PRECISION = 1e-10
#: how many failing states a verdict lists
FIRST = 5
HOLDS, FAILS = "holds", "fails"
#: a row that proves nothing wrong but certifies nothing (an empty claim), as ``check``'s
NOT_CERTIFIED = "not certified"


def stormpy_module():
    """``stormpy``, or exit 2 naming the extra that installs it."""
    try:
        import stormpy
    except ImportError:
        raise SpecError("--storm", "stormpy is not installed",
                        "pip install 'satsynth[storm]' (stormpy >= 2.0)") from None
    return stormpy


def build(m: ExplicitModel, value: str = "float"):
    """The stormpy sparse MDP of ``m`` built in memory; ``value``: ``float``, ``rational``
    (exact, a closed loop) or ``interval`` (an interval MDP)."""
    sp = stormpy_module()
    from stormpy import datastructures as ds
    from stormpy import models as md
    vt: Any = {"float": float, "rational": sp.Rational, "interval": sp.Interval}[value]
    rows = np.repeat(np.arange(m.n_choices), np.diff(m.row_ptr)).tolist()
    if value == "interval":
        if m.lo is None or m.hi is None:
            raise SpecError("model", "an interval model needs bounds", "build an interval MDP")
        vals: list = [sp.Interval(x, y) for x, y in zip(m.lo.tolist(), m.hi.tolist())]
    elif value == "rational":
        if m.num is None or m.den is None:
            raise SpecError("model", "an exact model needs fractions", "build a closed loop")
        cache: dict = {}      # a few distinct fractions c/k: one Rational each
        vals = []
        for key in zip(m.num.tolist(), m.den.tolist()):
            q = cache.get(key)
            if q is None:
                q = cache[key] = sp.Rational(key[0]) / sp.Rational(key[1])
            vals.append(q)
    else:
        vals = m.values().tolist()
    b = ds.SparseMatrixBuilder[vt](rows=m.n_choices, columns=m.n_states,
                                   entries=m.n_transitions, force_dimensions=True,
                                   has_custom_row_grouping=True, row_groups=m.n_states)
    b.add_next_values(rows, m.cols.tolist(), vals, m.groups[:-1].tolist())
    lab = md.StateLabeling(m.n_states)
    for name, mask in m.labels.items():
        lab.add_label(name)
        for s in np.flatnonzero(mask).tolist():
            lab.add_label_to_state(name, s)
    comp = md.SparseModelComponents[vt](transition_matrix=b.build(), state_labeling=lab)
    return md.SparseMdp[vt](comp)


@dataclass
class StormVerdict:
    """One property's verdict: the failing states (count) and the first few described."""

    property: str
    status: str
    states: int                       # states the property is checked on
    failing: int = 0
    first: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    detail: str = ""
    failing_cells: list[int] = field(default_factory=list)   # every failing state's cell


@dataclass
class StormReport:
    """Every Storm verdict of one ``check --storm`` (``to_json`` for ``--json``)."""

    name: str
    verdicts: list[StormVerdict]
    stats: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """Every property holds."""
        return all(v.status == HOLDS for v in self.verdicts)

    @property
    def verdict(self) -> str:
        """``certified``, ``refuted`` (a property fails) or ``not certified`` (nothing fails,
        but a row certifies nothing: an empty claim, docs/checking.md)."""
        if self.certified:
            return "certified"
        return "refuted" if any(v.status == FAILS for v in self.verdicts) else NOT_CERTIFIED

    def to_json(self) -> dict:
        """The report as a JSON-ready dict."""
        return {"name": self.name, "checker": "storm",
                "verdict": self.verdict,
                "properties": [{"property": v.property, "status": v.status, "states": v.states,
                                "failing": v.failing, "first": v.first, "detail": v.detail,
                                "failing_cells": v.failing_cells,
                                "seconds": round(v.seconds, 3)} for v in self.verdicts],
                "stats": self.stats}

    def format(self) -> str:
        """The text ``check --storm`` prints: one line per property, the first failures."""
        lines = [f"storm {self.name}: " + ", ".join(f"{k} {v}" for k, v in self.stats.items()
                                                    if not isinstance(v, dict))]
        for v in self.verdicts:
            lines.append(f"  {v.property:<44} {v.status.upper():<6} {v.failing}/{v.states} "
                         f"failing {v.detail}".rstrip())
            for f in v.first:
                lines.append(f"      {describe_failure(f)}")
        lines.append(f"{self.verdict.upper()} by Storm")
        return "\n".join(lines)


def describe_failure(f: dict) -> str:
    """One failure as text: a model state by its id and name, or a cell (the bound from the
    start fails on cells, SPEC §9 with §11, not on the model's states)."""
    where = f.get("name", "")
    if "centre" in f:
        where += f" (index {f['index']}, centre {f['centre']})"
    rest = ", ".join(f"{k} {v}" for k, v in f.items()
                     if k not in ("name", "index", "centre", "state", "cell"))
    head = f"state {f['state']} = {where}" if "state" in f else f"cell {f.get('cell')}{where}"
    return head + (f": {rest}" if rest else "")


def check_closed_loop(m: ExplicitModel, exact: bool = False) -> list[StormVerdict]:
    """The three almost-sure properties on every cell state of the closed loop."""
    return check_properties(m, BUCHI_PROPERTIES, np.flatnonzero(m.cells >= 0), exact)


def product_properties(m: ExplicitModel) -> tuple[str, ...]:
    """The properties of a product closed loop (:mod:`~satsynth.synthesis.explicit_product`):
    never φ, never out of W̲_product, and the parity condition as LTL over the priority
    labels."""
    return (BUCHI_PROPERTIES[0], BUCHI_PROPERTIES[1], f"Pmin>=1 [{m.info['parity_ltl']}]")


def check_product_closed_loop(m: ExplicitModel, exact: bool = False) -> list[StormVerdict]:
    """:func:`product_properties` on every product state of W̲_product (label ``init``; the
    reading states are not claimed states)."""
    return check_properties(m, product_properties(m), np.flatnonzero(m.labels["init"]), exact)


def check_properties(m: ExplicitModel, properties, states: np.ndarray,
                     exact: bool = False) -> list[StormVerdict]:
    """Each qualitative property (``Pmin>=1 [...]``) of ``properties`` on the ``states`` of the
    closed loop ``m``, built in memory once."""
    sp = stormpy_module()
    t0 = time.perf_counter()
    model = build(m, "rational" if exact else "float")
    t_build = time.perf_counter() - t0
    out = []
    for text in properties:
        t = time.perf_counter()
        prop = sp.parse_properties(text)[0]
        res = sp.model_checking(model, prop, only_initial_states=False)
        true = np.zeros(m.n_states, bool)
        true[list(res.get_truth_values_vector())] = True
        bad = states[~true[states]]
        v = StormVerdict(text + (" (Rational)" if exact else ""), FAILS if len(bad) else HOLDS,
                         len(states), len(bad), [m.describe(int(s)) for s in bad[:FIRST]],
                         time.perf_counter() - t,
                         failing_cells=[int(c) for c in m.cells[bad]])
        out.append(v)
    if out:
        out[0].detail = f"(model built in memory in {t_build:.3f} s)"
    return out


def _environment(sp):
    from stormpy import environments as envs
    env = sp.Environment()
    mm = env.solver().min_max()
    mm.method = envs.MinMaxMethod.VALUE_ITERATION
    mm.precision = sp.Rational(PRECISION)
    mm.relative_termination_criterion = False
    return env


def robust_values(m: ExplicitModel) -> np.ndarray:
    """``Pmax=? [F "goal"]`` on the interval MDP ``m`` (nature robust), per state."""
    sp = stormpy_module()
    model = build(m, "interval")
    prop = sp.parse_properties('Pmax=? [F "goal"]')[0]
    res = sp.model_checking(model, prop, only_initial_states=False, environment=_environment(sp),
                            uncertainty_resolution_mode=sp.UncertaintyResolutionMode.ROBUST)
    return np.array([res.get_value(s) for s in range(m.n_states)], dtype=float)


def _claimed(m: ExplicitModel) -> tuple[int, np.ndarray, np.ndarray]:
    """(n, cells, qs) of the first n states of an interval MDP, the band's (label ``init``;
    ``qs`` all 0 off a product)."""
    n = int(np.asarray(m.labels["init"]).sum())
    cells = np.asarray(m.cells[:n], np.int64)
    qs = np.asarray(getattr(m.space, "qs", np.zeros(len(m.cells), np.int64))[:n], np.int64)
    return n, cells, qs


def check_values(lower: ExplicitModel, upper: ExplicitModel, v: np.ndarray,
                 tolerance: float = 0.0, goal: np.ndarray | None = None,
                 v_start: np.ndarray | None = None, first: np.ndarray | None = None
                 ) -> list[StormVerdict]:
    """``merged ≤ V ≤ δ-upper`` on every band state with V > 0 (``lower``/``upper``: the
    ``merged``/``delta`` interval MDPs of the same band; ``upper`` should be the run's
    controller's, ``interval_mdp(..., controller=table)``, whose value V claims). ``v`` is V per
    cell (``[cells]``) or, on a product (:func:`~satsynth.synthesis.explicit_product.
    interval_mdp_product`), per product state (``[|Q|, cells]``). ``V ≤ δ-upper`` (soundness)
    fails beyond :data:`PRECISION`; ``merged ≤ V`` (quality) beyond :data:`PRECISION` plus the
    run's ``tolerance``: V is satsynth's iterate stopped at a residual below it, so it may lie
    that far below the fixed point. With ``goal`` (W̲, W̲_product), a first row says whether
    V > 0 only on the models' states and W̲ (a removed cell is no state); with ``v_start`` and
    ``first`` (a product run: the bound per cell from the start, and ``first[q, x]``: q =
    δ(q_init, v), v ∈ Labels(x)), a last row checks it against the upper reference of every
    first state (1 on W̲_product, 0 off the model)."""
    out = []
    n, cells, qs = _claimed(lower)
    if _claimed(upper)[0] != n or lower.names[:n] != upper.names[:n]:
        raise SpecError("model", "the two references have different states", "rebuild them")
    v2 = np.asarray(v, float).reshape(-1, np.asarray(v).shape[-1])
    if goal is not None:
        off = v2 > 0
        off[qs, cells] = False
        off &= ~np.asarray(goal, bool).reshape(v2.shape)
        bq, bx = np.nonzero(off)
        out.append(StormVerdict("V > 0 only on the models' states and W_under",
                                FAILS if len(bx) else HOLDS, int((v2 > 0).sum()), len(bx),
                                [{"cell": int(x), **({"q": int(q)} if v2.shape[0] > 1 else {}),
                                  "V": float(v2[q, x])} for q, x in zip(bq[:FIRST], bx[:FIRST])],
                                failing_cells=[int(c) for c in bx]))
    vv = v2[qs, cells]
    on = np.flatnonzero(vv > 0)
    ref = np.zeros(0)
    for name, m, sign in (("lower", lower, 1), ("upper", upper, -1)):
        t = time.perf_counter()
        ref = robust_values(m)[:n]
        slack = PRECISION + (tolerance if name == "lower" else 0.0)
        diff = sign * (ref[on] - vv[on])     # > slack: a failure
        bad = on[diff > slack]
        bad = bad[np.argsort(-diff[diff > slack], kind="stable")]
        what = ("merged ≤ V (p_lo = 0 successors merged into the sink)" if name == "lower"
                else f"V ≤ δ-upper (p_lo = 0 raised to δ = {upper.info.get('delta')}"
                + (", the run's controller)" if upper.info.get("controlled") else ")"))
        first_ = []
        for s in bad[:FIRST]:
            d = m.describe(int(s))
            d.update({"V": float(vv[s]), name: float(ref[s])})
            first_.append(d)
        out.append(StormVerdict(what, FAILS if len(bad) else HOLDS, len(on), len(bad), first_,
                                time.perf_counter() - t, f"(beyond {slack:g}: Storm's precision "
                                f"{PRECISION:g}, absolute, robust value iteration"
                                + (f", plus V's tolerance {tolerance:g})" if name == "lower"
                                   else ")"),
                                [int(c) for c in m.cells[bad]]))
    if v_start is not None and first is not None and goal is not None:
        out.append(_start_row(v_start, first, np.asarray(goal, bool), ref, qs, cells))
    return out


def _start_row(v_start: np.ndarray, first: np.ndarray, goal: np.ndarray, upper: np.ndarray,
               qs: np.ndarray, cells: np.ndarray) -> StormVerdict:
    """The bound per cell from the start ≤ the δ-upper value of every first state."""
    val = goal.astype(float)
    val[qs, cells] = upper
    worst = np.where(first, val, np.inf).min(axis=0)
    worst = np.where(first.any(axis=0), worst, 0.0)
    vs = np.asarray(v_start, float)
    on = np.flatnonzero(vs > 0)
    bad = on[vs[on] > worst[on] + PRECISION]
    return StormVerdict("V from the start ≤ δ-upper of every first state (x, δ(q_init, v))",
                        FAILS if len(bad) else HOLDS, len(on), len(bad),
                        [{"cell": int(x), "V": float(vs[x]), "upper": float(worst[x])}
                         for x in bad[:FIRST]], failing_cells=[int(x) for x in bad],
                        detail=f"(beyond {PRECISION:g})")


__all__ = ["stormpy_module", "build", "check_closed_loop", "check_product_closed_loop",
           "check_properties", "product_properties", "check_values", "robust_values",
           "StormReport", "StormVerdict", "BUCHI_PROPERTIES", "NOT_CERTIFIED", "PRECISION"]
