"""Incremental solver contexts (satsynth/algebra/sat_incremental.py) and plain contexts that
retire their queries' gates (sat_solver.py, ``retire_limit``): queries' gates under
activation literals answer every query as a fresh solver would (the AIG's own simulation on
every code), the SAT backend with them gives the explicit backend's sets and controller, and a
clause holding a gate variable is refused."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra.aig import AIG, neg
from satsynth.algebra.sat_incremental import IncrementalContext
from satsynth.algebra.sat_solver import SolverContext
from satsynth.errors import InternalError

from support import random_abstraction, sat_as_explicit

N_VARS = 6


def _random_formulas(rng, aig: AIG, n: int) -> list[int]:
    """Formulas over variables 1..N_VARS that share sub-formulas (each built from earlier ones)."""
    pool = [aig.var(v) for v in range(1, N_VARS + 1)]
    for _ in range(n):
        a, b = (pool[int(i)] ^ int(rng.integers(2)) for i in rng.integers(len(pool), size=2))
        pool.append(aig.AND(a, b) if rng.random() < 0.7 else aig.XOR(a, b))
    return pool[N_VARS:]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), share=st.sampled_from([0.0, 0.6, 1.0]),
       dead=st.sampled_from([5, 10_000]))
def test_queries_answer_as_the_simulation(seed, share, dead):
    """Every query (a conjunction of two shared formulas, under a cube of assumptions) is
    satisfiable iff some code of the 2^N_VARS satisfies it, whatever was encoded before, with
    groups reused or copied (``share``) and with rebuilds (``dead``)."""
    rng = np.random.default_rng(seed)
    aig = AIG()
    fs = _random_formulas(rng, aig, 40)
    base = fs[:3]
    counters = {"sat_calls": 0, "lift_calls": 0, "solver_rebuilds": 0}
    ctx = IncrementalContext(aig, lambda: base, N_VARS, counters, "minisat22",
                             dead_vars=dead, share=share)
    _queries_answer_as_the_simulation(ctx, aig, fs, rng)
    assert counters["groups"] > 0


def _queries_answer_as_the_simulation(ctx, aig: AIG, fs: list[int], rng) -> None:
    """30 queries ``f ∧ ¬g`` under a cube of two assumptions, each refreshed first: the
    solver's answer is whether some of the 2^N_VARS codes satisfies it."""
    codes = np.arange(1 << N_VARS)
    values = {v: ((codes >> (v - 1)) & 1).astype(bool) for v in range(1, N_VARS + 1)}
    for _ in range(30):
        f, g = (fs[int(i)] ^ int(rng.integers(2)) for i in rng.integers(len(fs), size=2))
        cube = [int(v) * (1 if rng.random() < 0.5 else -1)
                for v in rng.choice(np.arange(1, N_VARS + 1), size=2, replace=False)]
        ctx.refresh(0)
        lits = ctx.encode([f, neg(g)])
        got = ctx.solve(lits + cube)
        val = aig.evaluate([aig.AND(f, neg(g))], values)[0]
        for l in cube:
            val = val & (values[abs(l)] if l > 0 else ~values[abs(l)])
        assert got == bool(val.any())


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), limit=st.sampled_from([40, 100_000]))
def test_retired_groups_answer_as_the_simulation(seed, limit):
    """A plain context with ``retire_limit`` (satsynth/algebra/sat_solver.py): past queries'
    gate clauses switched off by one unit clause instead of a rebuild; later queries sharing
    their sub-formulas (encoded again in the new group) answer as a fresh solver, and with a
    large limit nothing is rebuilt."""
    rng = np.random.default_rng(seed)
    aig = AIG()
    fs = _random_formulas(rng, aig, 40)
    counters = {"sat_calls": 0, "lift_calls": 0, "solver_rebuilds": 0}
    ctx = SolverContext(aig, lambda: fs[:3], N_VARS, counters, "minisat22", retire_limit=limit)
    _queries_answer_as_the_simulation(ctx, aig, fs, rng)
    assert counters.get("retired_groups", 0) > 0
    if limit == 100_000:
        assert counters["solver_rebuilds"] == 0


def test_a_clause_with_a_gate_variable_is_refused():
    """Blocking and selector clauses hold encoding variables only (the module's contract)."""
    aig = AIG()
    x, y = aig.var(1), aig.var(2)
    ctx = IncrementalContext(aig, lambda: [], 2, {"sat_calls": 0, "lift_calls": 0,
                                                  "solver_rebuilds": 0}, "minisat22")
    (q,) = ctx.encode([aig.AND(x, y)])
    ctx.add([-1, 2])                     # encoding variables: fine
    with pytest.raises(InternalError):
        ctx.add([q, 1])


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), kind=st.sampled_from(["box", "finite"]),
       guide=st.booleans(), blocks=st.booleans(), dead=st.sampled_from([50, 20_000]))
def test_backend_with_incremental_solvers_agrees_with_explicit(seed, kind, guide, blocks, dead):
    """``dead_vars`` (incremental contexts) gives the explicit backend's sets and canonical
    controller: guided covers and SAT enumeration, blocks, the generic engine (finite)."""
    rng = np.random.default_rng(seed)
    dims = (12,) if kind == "finite" else (7, 6)
    a = random_abstraction(rng, kind, dims, [True, False][:len(dims)], 3)
    opts: dict = {"dead_vars": dead, "guide": guide, "block_gates": None}
    if blocks:
        opts.update(block_gates=0, block_bits=1)
    assert sat_as_explicit(a, opts).stats["groups"] > 0
