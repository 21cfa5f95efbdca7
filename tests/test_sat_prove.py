"""``prove="simulation"`` of the SAT backend (docs/sat-backend.md "Simulation as the proof"):
the guided covers and emptiness tests decided by the exhaustive simulation on every cell code
give the explicit backend's sets and canonical controller, with no SAT call on box relations
without wrapped boxes; a bad value is refused with the field named."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra.sat import SatAlgebra
from satsynth.errors import SpecError

from support import random_abstraction, sat_as_explicit


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), kind=st.sampled_from(["box", "finite"]),
       periodic=st.booleans(), blocks=st.booleans(), n_inputs=st.integers(1, 3))
def test_simulation_proofs_agree_with_explicit(seed, kind, periodic, blocks, n_inputs):
    rng = np.random.default_rng(seed)
    dims = (14,) if kind == "finite" else (8, 7)
    a = random_abstraction(rng, kind, dims, [periodic, False][:len(dims)], n_inputs)
    opts: dict = {"prove": "simulation", "block_gates": None}
    if blocks:
        opts.update(block_gates=0, block_bits=1)
    r = sat_as_explicit(a, opts)
    if kind == "box":
        assert r.stats["guided"] > 0
        if not periodic:           # no wrapped box: every query is structural
            assert r.stats["sat_calls"] + r.stats["lift_calls"] == 0


def test_a_bad_prove_value_names_the_field():
    a = random_abstraction(np.random.default_rng(1), "box", (5,), [False], 2)
    with pytest.raises(SpecError, match="prove"):
        SatAlgebra(a, prove="z3")
