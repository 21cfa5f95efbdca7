"""Retired query groups of the plain solver contexts (SolverContext with ``retire_limit``,
satsynth/algebra/sat_solver.py): past queries' gate clauses switched off by one unit clause
instead of a rebuild answer every later query as a fresh solver would (the AIG's simulation on
every code), and a rebuild happens only past the limit."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra.aig import AIG, neg
from satsynth.algebra.sat_solver import SolverContext

N_VARS = 6


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), limit=st.sampled_from([40, 100_000]))
def test_retired_groups_answer_as_the_simulation(seed, limit):
    """Queries sharing sub-formulas with retired ones (their gates encoded again in the new
    group) are satisfiable iff some code satisfies them; with a large limit nothing is
    rebuilt, with a small one the solver is rebuilt now and then."""
    rng = np.random.default_rng(seed)
    aig = AIG()
    pool = [aig.var(v) for v in range(1, N_VARS + 1)]
    for _ in range(40):
        a, b = (pool[int(i)] ^ int(rng.integers(2)) for i in rng.integers(len(pool), size=2))
        pool.append(aig.AND(a, b) if rng.random() < 0.7 else aig.XOR(a, b))
    fs = pool[N_VARS:]
    counters = {"sat_calls": 0, "lift_calls": 0, "solver_rebuilds": 0}
    ctx = SolverContext(aig, lambda: fs[:3], N_VARS, counters, "minisat22", retire_limit=limit)
    codes = np.arange(1 << N_VARS)
    values = {v: ((codes >> (v - 1)) & 1).astype(bool) for v in range(1, N_VARS + 1)}
    for _ in range(30):
        f, g = (fs[int(i)] ^ int(rng.integers(2)) for i in rng.integers(len(fs), size=2))
        cube = [int(v) * (1 if rng.random() < 0.5 else -1)
                for v in rng.choice(np.arange(1, N_VARS + 1), size=2, replace=False)]
        ctx.refresh(0)
        lits = ctx.encode([f, neg(g)])
        val = aig.evaluate([aig.AND(f, neg(g))], values)[0]
        for l in cube:
            val = val & (values[abs(l)] if l > 0 else ~values[abs(l)])
        assert ctx.solve(lits + cube) == bool(val.any())
    assert counters.get("retired_groups", 0) > 0
    if limit == 100_000:
        assert counters["solver_rebuilds"] == 0
