"""Invariants of SPEC §4-5 on every example of SPEC §6 at a coarse grid, plus the exact cell
counts of the geometry (hand-computed in the comments)."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.synthesis import pipeline
from support import COARSE, example_run, load_example


def check_invariants(a, sets, ctrl, cold_w_under=None):
    wu, wo, lo = sets["w_under"], sets["w_over"], sets["l_over"]
    bu, bo = sets["b_under"], sets["b_over"]
    valid = a.valid
    for k, v in sets.items():
        assert not (v & ~valid).any(), f"{k} contains a removed cell"
    assert not (bu & ~bo).any(), "B̲ ⊄ B̄"
    assert not (wu & ~wo).any(), "W̲ ⊄ W̄"
    assert not (lo & wu).any(), "L̄ ∩ W̲ ≠ ∅"
    assert not (sets["worst_case"] & ~wu).any(), "worst-case Büchi ⊄ W̲"
    if "almost_sure_reach" in sets:
        assert not (wu & ~sets["almost_sure_reach"]).any(), "W̲ ⊄ a.s. reach"
        assert not (sets["worst_case_reach"] & ~sets["almost_sure_reach"]).any()
    assert np.array_equal(ctrl.table != -1, wu), "controller domain ≠ W̲"
    if cold_w_under is not None:
        assert np.array_equal(cold_w_under, wu), "warm-started W̲ ≠ cold W̲"
    if wu.any():
        assert (wu & bu).any(), "a non-empty W̲ must contain target cells"
    U = a.n_inputs
    chosen = np.zeros(a.n_cells * U, dtype=bool)            # the pairs (x, C(x)), x ∈ W̲
    ids = np.flatnonzero(wu)
    chosen[ids * U + ctrl.table[ids]] = True
    assert not (a.f_over.sink & chosen).any(), "Fo(x, C(x)) reaches φ"
    for pairs, cells in a.f_over.edges():                   # every (pair, successor) once
        sel = chosen[pairs]
        bad = pairs[sel][~wu[cells[sel]]]
        assert len(bad) == 0, f"Fo(x, C(x)) ⊄ W̲ at cells {np.unique(bad // U)[:10]}"


@pytest.mark.parametrize("name", sorted(COARSE))
def test_invariants(name):
    s, r = example_run(name)
    _, cold = example_run(name, warm_start=False)
    check_invariants(r.abstraction, r.sets, r.controller, cold.sets["w_under"])
    for k in r.sets:
        assert np.array_equal(r.sets[k], cold.sets[k]), k


def test_invariants_dubins_fine(dubins_fine):
    s, r = dubins_fine
    assert r.sets["w_under"].sum() > 0
    check_invariants(r.abstraction, r.sets, r.controller)


def test_robot_geometry():
    """robot at η = 0.1: 20 × 20 = 400 cells; obstacle [0.6,1.2]×[0.6,1.0] removes cells 6..11 ×
    6..9 = 6·4 = 24 → 376 states; B = [1.6,2]²: B̲ = cells 16..19 per dimension = 16,
    B̄ adds cell 15 ([1.5,1.6] touches 1.6) → 5² = 25. Worst-case Büchi is empty (SPEC §6.4:
    noise 0.09 against moves of 0.2 on cells of 0.1: each step may land in 3×3 cells)."""
    s, r = example_run("robot")
    assert s.grid.n == (20, 20)
    summ = r.summary()
    assert (summ["cells"], summ["b_under"], summ["b_over"]) == (376, 16, 25)
    assert summ["worst_case"] == 0
    # "W̲ covers almost all free cells"
    assert summ["w_under"] >= 0.95 * 376


def test_vanderpol_geometry():
    """VdP at η = 0.25: 40 × 40 = 1600 cells. B = [-1.2,-0.9] × [-2.9,-2.0]: in x1 the lines are
    -1.25, -1.0, -0.75 — no cell inside [-1.2,-0.9] (B̲ = ∅, hence W̲ = ∅); B̄: x1 cells
    [-1.25,-1], [-1,-0.75] (2), x2 cells [-3,-2.75] … [-2.25,-2], and [-2,-1.75] touching (5)
    → 10."""
    s, r = example_run("vanderpol")
    summ = r.summary()
    assert (summ["cells"], summ["b_under"], summ["b_over"], summ["w_under"]) == (1600, 0, 10, 0)
    assert summ["ratio"] == 0.0


@pytest.mark.parametrize("name", ["dubins", "dubins-paper"])
def test_dubins_geometry(name):
    """η = 0.2: n = (10, 15, ceil(2π/0.2) = 32) = 4800; the obstacle removes 2 × 2 × 32 = 128;
    B̲ = 2 × 2 × 32 = 128, B̄ = 4 × 4 × 32 = 512 (x1: [1.2,1.4] and [1.8,2] touch B).
    W̲ = ∅ and the worst-case set too. (Every cell of W̲ has an input with Fo ⊆ W̲, so W̲ lies
    in the worst-case invariant set, which depends on Fo alone: empty here, SPEC §6.3 — whatever
    Fu is. At η = 0.2 > 0.12 = |D| S2 is empty in x3, but the per-point Fu is not.)
    Fu(cell 0, u = -1) has no cell: f1 = x1 - (V/u)·(sin(x3 - 1) - sin x3) ≈ x1 - V·[0.841,
    0.915] on x3 ∈ [-π, -π + 0.196], so Φ1 ≈ [-0.915V, 0.2 - 0.841V]; a cell j in Fu needs
    a_j < Φ1_lo + 0.06 < 0 (only j = -1, outside). φ ∈ Fu all the same: for V = 0.2 since
    Φ1_hi - 0.06 < 0 (every point's noise box pokes out below x1 = 0), for V = 0.1 (heading not
    periodic) since Φ3_hi - 0.06 = -π - 1 + 0.196 - 0.06 < -π."""
    s, r = example_run(name)
    assert s.grid.n == (10, 15, 32)
    summ = r.summary()
    assert (summ["cells"], summ["b_under"], summ["b_over"]) == (4672, 128, 512)
    assert summ["w_under"] == 0 and summ["worst_case"] == 0
    assert not r.abstraction.f_under.members(0).size
    assert r.abstraction.f_under.sink[0]


def test_vanderpol_s2_empty_for_coarse_eta():
    """SPEC §6.2: for η ≥ 0.04 S2 is empty almost everywhere and W̲ = ∅ (checked at 0.05).
    S2 = [Φhi - 0.02, Φlo + 0.02] is empty wherever Φ is wider than D (0.04) in a dimension —
    in x1 always (f1 = x1 + 0.1·x2 spreads a cell 0.05 wide to 0.055). Fu, by the per-point
    rule of SPEC §3, is still non-empty on some of those pairs (a line within the right 0.035
    of the cell), and each of its cells satisfies the per-point condition exactly."""
    from fractions import Fraction
    s = load_example("vanderpol", [0.05])
    r = pipeline.run(s, extras=False)
    a = r.abstraction
    v = a.valid
    lo, hi = a.phi_lo[v, 0], a.phi_hi[v, 0]
    s2_empty = (hi - 0.02 >= lo + 0.02).any(axis=1)
    assert s2_empty.all()
    assert r.sets["w_under"].sum() == 0
    ids = np.flatnonzero(v)
    fu = ~a.f_under.empty()[ids]
    assert 0 < fu.sum() < len(ids)
    g = s.grid
    d = Fraction(1, 50)
    for x in ids[fu][:: max(1, int(fu.sum()) // 200)]:
        i, j = a.f_under.lo[x], a.f_under.hi[x]
        for dim in range(2):
            for c in range(int(i[dim]), int(j[dim]) + 1):
                p_lo = Fraction(float(a.phi_lo[x, 0, dim]))
                p_hi = Fraction(float(a.phi_hi[x, 0, dim]))
                assert p_hi - d < g.line(dim, c + 1) and p_lo + d > g.line(dim, c)
