"""A product run's sets and controller as ONE formula over the automaton-state bits and the cell
bits (SPEC §11, issue 18 item 4): a product set ``T = (T_0, …, T_{|Q|−1})`` is written as
``⋁_q (qbits = q ∧ T_q)``, the controller with memory as ``⋁_{q,u} (qbits = q ∧ ubits = u ∧
C_{q,u})`` with ``C_{q,u}`` the cells of W̲ where state q plays input u.

The q bits are :class:`~satsynth.algebra.encoding.ProductEncoding`'s (``q_0`` … LSB first;
numbered after the state bits, before the input bits). Each backend gives the formula its own
way, all into one fresh AIG that the writers of :mod:`.formula_files` take:

* sat, sat-qe — the per-q AIG literals (validity included) are copied into it;
* bdd — the BDD ``⋁_q (qbits = q ∧ T_q)`` is built in the backend's manager with the q
  variables added, then copied node by node (one multiplexer per BDD node);
* explicit — built from the masks, one exact cube cover per q (as the cell-level export).

The controller is an array on every backend (:func:`~satsynth.synthesis.parity_controller.
parity_controller`), so its formula is built from the arrays. Every formula includes the
validity: its models over the declared variables are exactly the product states (or
state–input pairs) it denotes, no phantom q code, no phantom or removed cell.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..algebra.aig import AIG, FALSE, TRUE
from ..algebra.bdd import BddAlgebra
from ..algebra.encoding import Encoding, ProductEncoding
from ..algebra.product import ProductAlgebra
from ..algebra.protocol import make_backend
from ..algebra.sat import SatAlgebra
from ..errors import SpecError
from ..synthesis.parity import priority_classes, w_over_parity, w_under_parity
from ..synthesis.parity_controller import parity_controller
from ..synthesis.parity_iterates import w_over_iterates, w_under_iterates
from ..synthesis.product_run import labels_of
from . import formula_files as F
from .formulas import FORMATS, grid_info

#: what ``export --what`` offers for a spec with ``[spec]``
PRODUCT_WHATS = ("w_under_product", "w_over_product", "controller")


@dataclass
class ProductFormula:
    """One product formula: ``root`` a literal of ``aig`` over the product numbering of
    ``penc`` (kind ``set``: state and q bits; ``controller``: and the input bits)."""

    aig: AIG
    root: int
    kind: str
    name: str
    penc: ProductEncoding
    abstraction: Any
    automaton: Any

    @property
    def n_vars(self) -> int:
        """The declared variables: state and q bits (a set), and the input bits (controller)."""
        p = self.penc
        return p.n_set_vars if self.kind == "set" else p.n_controller_vars

    @property
    def var_names(self) -> list[str]:
        """Names of the declared variables, in numbering order."""
        return self.penc.names(self.kind)

    def _comments(self) -> list[str]:
        e = self.penc.enc
        return [f"satsynth product formula {self.name} ({self.kind})",
                f"grid {list(e.n)} periodic {list(e.periodic)} inputs {e.n_inputs} "
                f"automaton states {self.penc.n_states}",
                "bit order: cell bits (per dimension LSB first, then the sink bit), then the "
                "automaton-state bits q_* (LSB first), then the inputs"]

    def write(self, path, fmt: str) -> dict:
        """Write DIMACS, AIGER or SMT-LIB2 (as :meth:`.formulas.Formula.write`)."""
        if fmt not in FORMATS:
            raise SpecError("--format", f"unknown format {fmt!r}", f"choose one of {list(FORMATS)}")
        names = self.var_names
        if fmt == "dimacs":
            return F.write_dimacs(path, self.aig, self.root, self.n_vars, names, self._comments())
        if fmt == "aiger":
            return F.write_aiger(path, self.aig, [self.root], self.n_vars, names, [self.name])
        by_var = {i + 1: n for i, n in enumerate(names)}
        text = F.to_smt2(self.aig, self.root, by_var, self._comments())
        used = set(self.aig.support([self.root]))
        decl = "".join(f"(declare-const {n} Bool)\n" for v, n in by_var.items() if v not in used)
        with open(path, "w") as f:
            f.write(text.replace("(set-logic QF_UF)\n", "(set-logic QF_UF)\n" + decl, 1))
        return {"and_gates": self.aig.size([self.root])}

    def varmap(self, fmt: str) -> dict:
        """The variable map: every variable (the q bits with role ``automaton``), the table of
        automaton state codes, and the grid and inputs as for a cell formula."""
        p, a, aut = self.penc, self.abstraction, self.automaton
        return {"formula": self.name, "kind": self.kind, "format": fmt,
                "variables": p.var_map(self.kind),
                "encoding": dict(p.enc.describe(), q_vars=list(p.q_vars), bit_order=(
                    "cell bits (per dimension, LSB first; dimension 0 first; then the sink "
                    "bit s), then the automaton-state bits q_* (LSB first), then the inputs")),
                "automaton": {"states": p.n_states, "init": int(aut.init),
                              "propositions": list(aut.aps),
                              "q_code": "automaton state q is the code of the bits q_*, LSB "
                                        "first; codes >= states name no state",
                              "codes": p.q_codes(list(aut.names or ()), aut.priority)},
                "grid": grid_info(p.enc), "inputs": a.inputs,
                "input_code": "input k (0-based, the order of inputs) is the code of the bits "
                              "u_*, LSB first", "cell_names": a.cell_names}


# -- building the formula ------------------------------------------------------------------------
def copy_cone(src: AIG, dst: AIG, root: int, rename) -> int:
    """The literal ``root`` of ``src`` rebuilt in ``dst``, variable v of src becoming variable
    ``rename(v)`` of dst."""
    memo: dict[int, int] = {0: FALSE}

    def lit(x: int) -> int:
        n = x >> 1
        if n not in memo:
            memo[n] = dst.var(rename(src.input_var[n]))
        return memo[n] ^ (x & 1)

    for n in src.cone([root]):
        memo[n] = dst.AND(lit(src.left[n]), lit(src.right[n]))
    return lit(root)


def bdd_to_aig(bdd, f, dst: AIG, var_of) -> int:
    """A BDD (``dd``) as an AIG literal: one multiplexer per node, variables by ``var_of(name)``;
    an explicit stack, never recursion. ``dd.cudd`` gives a complemented node the children of
    its regular node, so they are negated there."""
    memo: dict = {}
    stack = [f]
    while stack:
        u = stack[-1]
        if u in memo:
            stack.pop()
            continue
        if u == bdd.true or u == bdd.false:
            memo[u] = TRUE if u == bdd.true else FALSE
            stack.pop()
            continue
        lo, hi = u.low, u.high
        if getattr(u, "negated", False):   # dd.cudd: the children of the regular node
            lo, hi = ~lo, ~hi
        need = [c for c in (lo, hi) if c not in memo]
        if need:
            stack.extend(need)
            continue
        memo[u] = dst.MUX(dst.var(var_of(u.var)), memo[hi], memo[lo])
        stack.pop()
    return memo[f]


def product_set_formula(alg: ProductAlgebra, s, name: str, abstraction) -> ProductFormula:
    """A product set of ``alg`` as one formula ``⋁_q (qbits = q ∧ T_q)`` (module doc), built
    the base backend's way."""
    base, aut = alg.base, alg.automaton
    enc = Encoding(abstraction)
    penc = ProductEncoding(enc, alg.n_states)
    dst = AIG()
    comps = alg.components(s)
    if isinstance(base, SatAlgebra):             # sat, sat-qe: the AIG literals themselves
        parts = [dst.AND(dst.cube(penc.q_cube(q)),
                         copy_cone(base.aig, dst, base.aig.AND(base.c.valid_x, t),
                                   penc.renumber))
                 for q, t in enumerate(comps)]
        root = dst.or_all(parts)
    elif isinstance(base, BddAlgebra):           # bdd: the BDD with the q variables
        bdd = base.bdd
        for v in penc.q_vars:
            if v not in bdd.vars:
                bdd.add_var(v)
        f = bdd.false
        for q, t in enumerate(comps):
            qc = bdd.cube({v: bool((q >> k) & 1) for k, v in enumerate(penc.q_vars)})
            f = f | (qc & t & base.full())
        qnum = {v: penc.q_var(k) for k, v in enumerate(penc.q_vars)}
        root = bdd_to_aig(bdd, f, dst, lambda n: qnum.get(n) or penc.renumber(enc.var(n)))
    else:                                        # explicit (or any): from the masks
        m = alg.to_mask(s)
        root = dst.or_all(dst.AND(dst.cube(penc.q_cube(q)), dst.cover(enc.mask_cubes(m[q])))
                          for q in range(alg.n_states))
    return ProductFormula(dst, root, "set", name, penc, abstraction, aut)


def product_controller_formula(input_product: np.ndarray, automaton, abstraction,
                               name: str = "controller") -> ProductFormula:
    """The controller with memory ``(x, q) → u`` from its array ``input_product`` (|Q|, cells;
    −1 outside W̲) as ``⋁_{q,u} (qbits = q ∧ ubits = u ∧ C_{q,u})``."""
    enc = Encoding(abstraction)
    inp = np.asarray(input_product)
    penc = ProductEncoding(enc, inp.shape[0])
    dst = AIG()
    parts = []
    for q in range(inp.shape[0]):
        for u in range(enc.n_inputs):
            cells = (inp[q] == u) & enc.valid
            if cells.any():
                parts.append(dst.and_all([dst.cube(penc.q_cube(q)), dst.cube(penc.input_cube(u)),
                                          dst.cover(enc.mask_cubes(cells))]))
    return ProductFormula(dst, dst.or_all(parts), "controller", name, penc, abstraction,
                          automaton)


class ProductFormulas(dict):
    """name → :class:`ProductFormula`, plus ``iterates`` (when requested): per fixed point
    (``w_over_product``, ``w_under_product``) the outer iterates ``Y⁽⁰⁾ ⊇ … ⊇ Y⁽ᵏ⁾`` = the set,
    each a set formula over the q and cell bits named ``NAME_Yk``
    (:mod:`~satsynth.synthesis.parity_iterates`), as :class:`.formulas.FormulaSet`'s."""

    iterates: dict[str, list[ProductFormula]]


def compute_product(abstraction, omega, backend: str = "sat", what=PRODUCT_WHATS,
                    backend_options: dict | None = None, keep_iterates: bool = False
                    ) -> tuple[ProductFormulas, dict[str, np.ndarray]]:
    """Run SPEC §11's W̄ and W̲ (warm start) and, if asked, the controller with memory on the
    product of ``abstraction`` with ``omega`` (the spec's
    :class:`~satsynth.model.system.OmegaSpec`) over ``backend``: their formulas by name (and,
    with ``keep_iterates``, the fixed points' iterates as formulas: ``.iterates``), and the
    product masks (|Q|, cells) of the two sets (``controller``: ``input_product``)."""
    a = abstraction
    if omega is None:
        raise SpecError("--what", "product sets need a spec with [spec]",
                        "export --what w_under|w_over|controller for a [target] spec")
    aut = omega.automaton
    base = make_backend(backend, a, **(backend_options or {}))
    masks = labels_of(a, omega).valuation_masks(aut.aps)
    alg = ProductAlgebra(base, aut, masks)
    C = priority_classes(alg)
    if keep_iterates:
        wo = w_over_iterates(alg, C)
        wu = w_under_iterates(alg, C, start=wo.set)
    else:
        wo = w_over_parity(alg, C)
        wu = w_under_parity(alg, C, start=wo.set)
    out = ProductFormulas(w_over_product=product_set_formula(alg, wo.set, "w_over_product", a),
                          w_under_product=product_set_formula(alg, wu.set, "w_under_product", a))
    out.iterates = {name: [product_set_formula(alg, y, f"{name}_Y{k}", a)
                           for k, y in enumerate(r.iterates)]
                    for name, r in (("w_over_product", wo), ("w_under_product", wu))
                    if keep_iterates}
    if "controller" in what:
        ctrl = parity_controller(alg, C, wu.set)
        out["controller"] = product_controller_formula(ctrl.input_product, aut, a)
        masks_out = {"controller": np.asarray(ctrl.input_product)}
    else:
        masks_out = {}
    masks_out.update(w_over_product=alg.to_mask(wo.set), w_under_product=alg.to_mask(wu.set))
    return out, masks_out


__all__ = ["PRODUCT_WHATS", "ProductFormula", "ProductFormulas", "bdd_to_aig", "compute_product", "copy_cone",
           "product_controller_formula", "product_set_formula"]
