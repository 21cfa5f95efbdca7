"""The SAT backend's generic predecessor engine (docs/sat-backend.md "Operators"): pairs (x, u)
whose successors meet a target, by enumeration over (x, u, x′) with x′ fixed in the lift — for
``ListRelation`` abstractions and ``Pre_{Fo∖Fu}`` with wrapped boxes, where the structural ∃x′ of
:mod:`satsynth.algebra.sat_circuits` does not apply."""
from __future__ import annotations

from typing import Any

from .aig import FALSE, neg
from .sat_solver import SolverContext


def enumerate_pairs(alg: Any, ctx: SolverContext, guard: int, rel: str, target: int,
                    outside: bool = False) -> list[tuple]:
    """Cubes over (x, u) covering exactly ``{(x,u) ∈ guard | valid(x) ∧ valid(u) ∧
    F_rel(x,u) ∩ target ≠ ∅}`` (``guard`` a formula over x and u, ``target`` over x).
    With ``outside``: successors that are grid cells not in ``valid ∧ target`` (every
    successor cell when the target is empty). ``alg`` is the
    :class:`~satsynth.algebra.sat.SatAlgebra`, ``ctx`` the solver context of the relation."""
    if guard == FALSE or (target == FALSE and not outside):
        return []
    aig, c, e = alg.aig, alg.c, alg.enc
    g = aig.and_all([guard, c.valid_x, c.valid_u])
    core_f = aig.AND(g, c.box[rel])
    if outside:
        q = aig.and_all([core_f, neg(aig.AND(alg.prime(target), c.valid_xp)), c.cell_xp])
    else:
        q = aig.and_all([core_f, alg.prime(target), c.valid_xp])
    if q == FALSE:
        return []
    # the guard-including negation; invalid (x,u) codes are don't-cares, so the lifted
    # cube may span phantom codes (every query conjoins the validity anyway)
    lift_f = aig.and_all([c.valid_x, c.valid_u, neg(aig.AND(guard, c.box[rel]))])
    sq, sneg = ctx.encode([q, lift_f])
    xs = list(range(1, e.n_state_bits + 1))
    us = [e.input_var(k) for k in range(e.n_input_bits)]
    xps = [e.state_var(*e.bit_owner(j), True) for j in range(e.n_index_bits)] + [e.sink_var(True)]
    refine = None
    if alg.minimize_cores:
        def refine(cube, core, kept):
            rest = [l for l in core if l not in kept]
            if not ctx.solve(cube + rest, lift=True):
                cube2 = [l for l in ctx.core() if l in kept]
                if len(cube2) < len(cube):
                    return cube2
            return cube
    alg.counters["enumerations"] += 1
    cubes = ctx.enumerate_cubes([sq], [sneg], xs + us + xps, keep_vars=set(xs) | set(us),
                                refine=refine)
    alg.counters["cubes"] += len(cubes)
    return cubes
