"""SPEC §5: the refined controller C(s) = Ĉ(Q(s)) and the closed loop (seeded): from W̲ the
state never leaves W̲ and keeps returning to the target."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.synthesis.controller import NO_INPUT, simulate

from support import example_run


def _start_states(s, wu, n, seed):
    rng = np.random.default_rng(seed)
    ids = rng.choice(np.flatnonzero(wu), n)
    lo, hi = s.grid.cell_box(ids)
    return lo + (hi - lo) * rng.uniform(0.01, 0.99, lo.shape)


def _closed_loop(s, r, n=16, steps=300, seed=3):
    wu, bu = r.sets["w_under"], r.sets["b_under"]
    x0 = _start_states(s, wu, n, seed)
    states, used, status = simulate(s, r.controller, x0, steps, seed=seed)
    assert list(status) == ["ok"] * n
    assert not np.isnan(states).any()
    cells = s.grid.cell_of(states.reshape(-1, s.dim)).reshape(steps + 1, n)
    assert (cells >= 0).all()
    assert wu[cells].all(), "a trajectory left W̲"
    # the inputs used are the controller's: Ĉ(Q(s))
    assert (used == r.controller.table[cells[:-1]]).all()
    # in B infinitely often: every trajectory visits B̲ in each third of the horizon
    in_b = bu[cells]
    for part in np.array_split(in_b, 3):
        assert part.any(axis=0).all(), "a trajectory stopped returning to B"
    # the noise really is drawn from D (uniform, within bounds): check the residuals
    for t in range(steps):
        for k in np.unique(used[t]):
            sel = used[t] == k
            f = s.f_float(int(k), states[t, sel])
            w = s.grid.wrap(states[t + 1, sel]) - s.grid.wrap(f)
            if any(s.periodic):      # wrapped coordinates: compare modulo the period
                for d in np.flatnonzero(s.periodic):
                    span = float(s.grid.hi[d] - s.grid.lo[d])
                    w[:, d] = (w[:, d] + span / 2) % span - span / 2
            d_lo = np.array([float(v) for v in s.noise[0]])
            d_hi = np.array([float(v) for v in s.noise[1]])
            assert (w >= d_lo - 1e-12).all() and (w <= d_hi + 1e-12).all()
    return states


def test_robot_closed_loop():
    s, r = example_run("robot")
    _closed_loop(s, r)


def test_dubins_closed_loop(dubins_fine):
    s, r = dubins_fine
    _closed_loop(s, r, n=8, steps=240)


def test_simulation_is_seeded():
    s, r = example_run("robot")
    x0 = _start_states(s, r.sets["w_under"], 4, 0)
    a = simulate(s, r.controller, x0, 50, seed=11)[0]
    b = simulate(s, r.controller, x0, 50, seed=11)[0]
    c = simulate(s, r.controller, x0, 50, seed=12)[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_refined_controller_outside_w_under_says_none():
    s, r = example_run("robot")
    ctrl = r.controller
    wu = r.sets["w_under"]
    # a point in the obstacle (removed cells are never in W̲), and points outside the region
    assert ctrl([0.9, 0.8]) is None
    assert ctrl([-0.5, 1.0]) is None and ctrl([2.0000001, 1.0]) is None
    # inside W̲ the input vector is the table's, located by Q (half-open cells, last closed)
    x = int(np.flatnonzero(wu)[0])
    # (the cell's float box is rounded outward — its corner may lie in the neighbour — so use
    # the centre)
    assert ctrl(s.grid.cell_center(np.array([x]))[0]) == r.controller.inputs[r.controller.table[x]]
    # x1 = 2 is in the last cell (closed): (2, 1.05) → cell (19, 10) = 219, which is in W̲
    # (input (-0.2, 0) keeps S1 = [1.61, 1.89] × [0.96, 1.24] inside); the corner cell (19, 19)
    # is not: every input has S1 beyond 2 in some dimension (noise 0.09 > 0)
    assert s.grid.cell_of(np.array([[2.0, 1.05]])).tolist() == [219] and wu[219]
    assert ctrl([2.0, 1.05]) == r.controller.inputs[r.controller.table[219]]
    assert not wu[399] and ctrl([2.0, 2.0]) is None
    # simulation from outside W̲ stops with "no-input", outside the region with "left-region"
    states, used, status = simulate(s, ctrl, np.array([[0.9, 0.8], [3.0, 3.0]]), 5)
    assert list(status) == ["no-input", "left-region"]
    assert (used == NO_INPUT).all() and np.isnan(states[1:]).all()


def test_two_cell_controller_no_grid():
    """A finite abstraction's controller has no geometry: the table is all there is."""
    from satsynth.synthesis import pipeline
    from support import EXAMPLES
    from satsynth.abstraction import load
    r = pipeline.run(load(EXAMPLES / "two-cell-no-epsilon.toml"))
    assert r.controller.grid is None
    assert r.controller.table.tolist() == [NO_INPUT, 0]
