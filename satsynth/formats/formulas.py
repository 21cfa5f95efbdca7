"""Formula-level inspection of a synthesis run (the SAT backend's sets as Boolean formulas).

::

    from satsynth.formats.formulas import compute
    fs = compute(abstraction)                 # runs W̄, W̲ (warm start), controller, L̄ on "sat"
    w = fs["w_under"]                         # a Formula over the state bits
    w.size(); w.count_cells(); w.contains_point([1.8, 1.8]); w.boxes()
    w.to_dimacs("w.cnf"); w.to_aiger("w.aag"); w.to_smt2("w.smt2"); w.var_map()
    fs["controller"]                          # a relation x → u (state and input bits)
    fs["f_over"], fs["f_under"]               # relations over (x, u, x′), φ as the sink code

Every exported formula includes the validity constraint (no phantom code, no removed cell,
sink bit 0; inputs below |U|), so its models over the declared variables are exactly the cells
(or cell–input pairs, or transitions) it denotes. Variables are numbered as in
:class:`satsynth.encoding.Encoding`: state bits 1..S (dimension 0 first, LSB first, then the
sink bit), input bits S+1..S+I, successor bits after that. A DIMACS file declares exactly the
variables of its kind first (Tseitin gate variables follow and are functionally determined,
so the model count over all variables equals the count over the declared ones).

CLI: ``satsynth export SPEC.toml --what w_under|w_over|l_over|controller|f_over|f_under
--format dimacs|aiger|smt2 -o FILE [--eta E ...] [--varmap FILE.json]`` (:mod:`satsynth.cli.export`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..algebra import aig as A
from ..algebra.aig import TRUE
from ..algebra.sat import SatAlgebra
from ..errors import SpecError
from ..synthesis import fixpoints as fp
from . import formula_files as F

KINDS = ("set", "controller", "relation")
WHATS = ("w_under", "w_over", "l_over", "controller", "f_over", "f_under", "b_under", "b_over",
         "worst_case")
FORMATS = ("dimacs", "aiger", "smt2")


@dataclass
class Formula:
    """One formula of a run: ``root`` is an AIG literal of the backend's AIG (validity
    included); ``kind`` says which variables it is over."""

    alg: SatAlgebra      # the SatAlgebra that owns the AIG
    root: int
    kind: str
    name: str
    _cover: list | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def enc(self):
        return self.alg.enc

    @property
    def n_vars(self) -> int:
        e = self.enc
        return {"set": e.n_state_bits, "controller": e.n_state_bits + e.n_input_bits,
                "relation": len(e.all_vars)}[self.kind]

    @property
    def var_names(self) -> list[str]:
        return self.enc.all_vars[:self.n_vars]

    def var_map(self) -> list[dict]:
        return [m for m in self.enc.var_map() if m["var"] <= self.n_vars]

    def size(self) -> dict:
        n, clauses = A.to_cnf(self.alg.aig, self.root, self.n_vars)
        return {"and_gates": self.alg.aig.size([self.root]), "variables": self.n_vars,
                "cnf_vars": n, "cnf_clauses": len(clauses)}

    # -- exports -----------------------------------------------------------------------------
    def _comments(self):
        e = self.enc
        return [f"satsynth formula {self.name} ({self.kind})",
                f"grid {list(e.n)} periodic {list(e.periodic)} inputs {e.n_inputs}",
                "bit order: per dimension LSB first, dimension 0 first, then the sink bit; "
                "inputs LSB first; successor copy after the inputs"]

    def to_dimacs(self, path) -> dict:
        return F.write_dimacs(path, self.alg.aig, self.root, self.n_vars, self.var_names,
                              self._comments())

    def to_aiger(self, path) -> dict:
        return F.write_aiger(path, self.alg.aig, [self.root], self.n_vars, self.var_names,
                             [self.name])

    def to_smt2(self, path) -> dict:
        names = {i + 1: n for i, n in enumerate(self.var_names)}
        text = F.to_smt2(self.alg.aig, self.root, names, self._comments())
        # declare every variable of the kind (an unused one is still a free variable)
        decl = "".join(f"(declare-const {n} Bool)\n" for v, n in names.items()
                       if v not in set(self.alg.aig.support([self.root])))
        text = text.replace("(set-logic QF_UF)\n", "(set-logic QF_UF)\n" + decl, 1)
        with open(path, "w") as f:
            f.write(text)
        return {"and_gates": self.alg.aig.size([self.root])}

    def write(self, path, fmt: str) -> dict:
        if fmt not in FORMATS:
            raise SpecError("--format", f"unknown format {fmt!r}", f"choose one of {list(FORMATS)}")
        return {"dimacs": self.to_dimacs, "aiger": self.to_aiger, "smt2": self.to_smt2}[fmt](path)

    # -- queries (SAT calls on the backend's solver) --------------------------------------------
    def _sat(self, assumptions_lits: list[int], extra: int = TRUE) -> bool:
        return self.alg.satisfiable([self.root, extra], assumptions_lits)

    def contains_cell(self, cell: int, u: int | None = None) -> bool:
        """Is the cell (with input u, for the controller) a model? (one SAT call)"""
        if self.kind == "relation":
            raise ValueError("a relation's members are transitions; use contains_transition")
        cell = int(cell)
        if not (0 <= cell < self.enc.n_cells):
            return False
        lits = list(self.enc.cell_cube(cell))
        if self.kind == "controller" and u is not None:
            lits += list(self.enc.input_cube(u))
        return self._sat(lits)

    def contains_transition(self, cell: int, u: int, succ: int | None) -> bool:
        """For Fo/Fu: is ``succ`` (a cell id, or None for φ) a successor of (cell, u)?"""
        e = self.enc
        lits = list(e.cell_cube(cell)) + list(e.input_cube(u))
        lits += list(e.sink_cube(True) if succ is None else e.cell_cube(succ, primed=True))
        return self._sat(lits)

    def contains_point(self, point) -> bool:
        """Membership of a state point through the grid's cell locator (False outside)."""
        if self.enc.grid is None:
            raise ValueError("a finite abstraction has no points")
        cell = int(self.enc.grid.cell_of(np.asarray(point, dtype=float)[None, :])[0])
        return cell >= 0 and self.contains_cell(cell)

    def control(self, cell: int) -> int | None:
        """For the controller relation: the input of a cell, or None outside its domain."""
        if self.kind != "controller":
            raise SpecError("formula", f"{self.name} is a {self.kind}, not a controller",
                            "call control() on the controller formula")
        for u in range(self.enc.n_inputs):
            if self.contains_cell(cell, u):
                return u
        return None

    def cubes(self) -> list[tuple]:
        """A cube cover of a set by SAT enumeration (each model lifted by an unsat core),
        enumerated once: every call returns the same cover."""
        if self.kind != "set":
            raise ValueError("cubes() is defined for sets")
        if self._cover is None:
            self._cover = list(self.alg.model_cubes(self.root))
        return list(self._cover)

    def cell_mask(self) -> np.ndarray:
        """The set's cells, decoded from its SAT-enumerated cube cover."""
        out = np.zeros(self.enc.n_cells, dtype=bool)
        for c in self.cubes():
            out |= self.enc.cube_cells(c)
        return out

    def count_cells(self) -> int:
        """Model count in cells (exact: from the enumerated cover, phantom codes excluded)."""
        return int(self.cell_mask().sum())

    def boxes(self, real: bool = False) -> list:
        """The set as index boxes ``(lo, hi)`` (inclusive) or exact real boxes
        ``[line(lo), line(hi + 1)]`` — one cover, the same on every call, so that
        ``boxes()[i]`` and ``boxes(real=True)[i]`` are the same box (:meth:`box_pairs`)."""
        if real:
            return [r for _, r in self.box_pairs()]
        return [b for c in self.cubes() for b in self.enc.cube_boxes(c)]

    def box_pairs(self) -> list[tuple[tuple, tuple]]:
        """``(index box, real box)`` per box of the set's cover (requires a grid)."""
        g = self.enc.grid
        if g is None:
            raise ValueError("a finite abstraction has no geometry")
        return [((lo, hi), (tuple(g.line(d, a) for d, a in enumerate(lo)),
                            tuple(g.line(d, b + 1) for d, b in enumerate(hi))))
                for lo, hi in self.boxes()]

    def varmap(self, fmt: str) -> dict:
        """The variable map ``export --varmap`` writes: every variable (state bits named after
        the spec's variables, ``x1_*``), and what another tool needs to map real points to
        bits — the region bounds, η, cell counts, periodic flags and input vectors."""
        e = self.enc
        a = self.alg.abstraction
        grid = grid_info(e)
        return {"formula": self.name, "kind": self.kind, "format": fmt,
                "variables": self.var_map(), "encoding": e.describe(), "grid": grid,
                "inputs": a.inputs, "input_code": "input k (0-based, the order of inputs) "
                "is the code of the bits u_*, LSB first",
                "cell_names": a.cell_names}


def grid_info(e) -> dict | None:
    """What another tool needs to map real points to the cell bits of the encoding ``e``: the
    region bounds, η, cell counts and periodic flags (None for a finite abstraction)."""
    g = e.grid
    return None if g is None else {
        "lo": [str(v) for v in g.lo], "hi": [str(v) for v in g.hi],
        "lo_float": [float(v) for v in g.lo], "hi_float": [float(v) for v in g.hi],
        "eta": [str(v) for v in g.eta], "eta_float": [float(v) for v in g.eta],
        "n": list(g.n), "periodic": list(g.periodic),
        "state_names": [f"x{d + 1}" for d in range(g.dim)],
        "cell": "index i of x_d: lo_d + i*eta_d <= x_d < lo_d + (i+1)*eta_d (the last "
                "cell closed); the bits x{d+1}_k of a state (x{d+1} the spec variable) are i "
                "in binary, LSB first"}


class FormulaSet(dict):
    """name → :class:`Formula`, plus ``iterates`` (per fixed point, when requested)."""

    alg: SatAlgebra = None  # type: ignore[assignment]  # set by compute()
    iterates: dict


def set_formula(alg, s, name: str) -> Formula:
    """The set literal ``s`` of ``alg`` with the validity constraint, as a set formula."""
    return Formula(alg, alg.aig.AND(alg.c.valid_x, s), "set", name)


def controller_formula(alg, per_input: list, name: str = "controller") -> Formula:
    """The controller relation x → u from the per-input sets of its domain (valid x and u)."""
    aig, e = alg.aig, alg.enc
    parts = [aig.AND(s, aig.cube(e.input_cube(u))) for u, s in enumerate(per_input)]
    return Formula(alg, aig.and_all([alg.c.valid_x, alg.c.valid_u, aig.or_all(parts)]),
                   "controller", name)


def relation_formula(alg, rel: str) -> Formula:
    """F(x,u,x′): successor cells (valid, in the box) or φ (the sink code) when flagged."""
    aig, c, e = alg.aig, alg.c, alg.enc
    phi = aig.cube(e.sink_cube(True))
    body = aig.OR(aig.AND(c.box[rel], c.valid_xp), aig.AND(phi, c.sink[rel]))
    return Formula(alg, aig.and_all([c.valid_x, c.valid_u, body]), "relation",
                   {"fo": "f_over", "fu": "f_under"}[rel])


def compute(abstraction, keep_iterates: bool = False, what=None, alg=None,
            progress=None) -> FormulaSet:
    """Run the fixed points on the SAT backend and return their formulas;
    ``progress(name, outer, inner, size)`` reports each fixed point."""
    alg = alg or SatAlgebra(abstraction)
    out = FormulaSet()
    out.alg = alg
    out.iterates = {}
    want = set(WHATS if what is None else what)
    a = abstraction
    bu, bo = alg.from_mask(a.b_under), alg.from_mask(a.b_over)
    out["b_under"] = set_formula(alg, bu, "b_under")
    out["b_over"] = set_formula(alg, bo, "b_over")
    out["f_over"] = relation_formula(alg, "fo")
    out["f_under"] = relation_formula(alg, "fu")
    if want & {"w_over", "w_under", "controller", "l_over"}:
        wo = fp.w_over(alg, bo, keep_iterates=keep_iterates, progress=progress)
        out["w_over"] = set_formula(alg, wo.set, "w_over")
        wu = fp.w_under(alg, bu, start=wo.set, keep_iterates=keep_iterates, progress=progress)
        out["w_under"] = set_formula(alg, wu.set, "w_under")
        for r in (wo, wu):
            if keep_iterates:
                out.iterates[r.name] = [
                    {"Y": set_formula(alg, it["Y"], f"{r.name}_Y{i}"),
                     "Z": [set_formula(alg, z, f"{r.name}_Y{i}_Z{j}") for j, z in enumerate(it["Z"])]}
                    for i, it in enumerate(r.iterates)]
        if want & {"controller"}:
            out["controller"] = controller_formula(alg, fp.controller(alg, bu, wu.set))
        if want & {"l_over"}:
            out["l_over"] = set_formula(alg, fp.l_over(alg, wu.set).set, "l_over")
    if "worst_case" in want:
        out["worst_case"] = set_formula(alg, fp.worst_case_buchi(alg, bu, progress=progress).set,
                                        "worst_case")
    return out
