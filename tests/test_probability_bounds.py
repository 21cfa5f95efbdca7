"""Transition-probability bounds of the interval MDP (SPEC §9; abstraction/probability.py,
model/noise.py): masses computed by hand, 10⁵ sampled points, Σ p_lo ≤ 1 ≤ Σ p_hi, the
densities' validation."""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from satsynth import abstract, make_system
from satsynth.abstraction.probability import transition_bounds
from satsynth.errors import SpecError
from satsynth.model.noise import make_noise

from support import load_example

_erf = np.vectorize(math.erf)


def exact_probabilities(system, u, x, cells):
    """P(f(x) + w ∈ cell) for points x (K, n) and cell ids (m,), by the closed forms of the
    two densities (periodic dimensions summed over the neighbouring copies)."""
    g = system.grid
    nm = system.noise_model
    fx = system.f_float(u, x)
    jlo, jhi = g.cell_box(cells)
    out = np.ones((len(x), len(cells)))
    for d in range(g.dim):
        dlo, dhi = float(nm.box[0][d]), float(nm.box[1][d])

        def mass(lo, hi):
            lo, hi = np.maximum(lo, dlo), np.minimum(hi, dhi)
            if nm.density == "uniform":
                m = (hi - lo) / (dhi - dlo)
            else:
                s = float(nm.sigma[d]) * math.sqrt(2)
                m = (_erf(hi / s) - _erf(lo / s)) / (math.erf(dhi / s) - math.erf(dlo / s))
            return np.where(hi > lo, m, 0.0)

        shifts = (-1, 0, 1) if g.periodic[d] else (0,)
        span = float(g.hi[d] - g.lo[d])
        m = sum(mass(jlo[None, :, d] + t * span - fx[:, d, None],
                     jhi[None, :, d] + t * span - fx[:, d, None]) for t in shifts)
        out *= m
    return out


def check_pairs(system, pairs, points_per_pair, rng):
    a = abstract(system)
    tb = transition_bounds(a, system.noise_model, pairs)
    g = a.grid
    checked = 0
    for row, cell, lo, hi in tb.edges():
        for r in np.unique(row):
            m = row == r
            c, u = divmod(int(pairs[r]), a.n_inputs)
            clo, chi = g.cell_box(np.array([c]))
            x = clo + (chi - clo) * rng.random((points_per_pair, g.dim))
            corners = np.array(np.meshgrid(*[[clo[0, d], chi[0, d]] for d in range(g.dim)],
                                           indexing="ij")).reshape(g.dim, -1).T
            x[:len(corners)] = corners       # the closed cell's corners too
            P = exact_probabilities(system, u, x, cell[m])
            assert (P >= lo[m][None, :] - 1e-12).all(), (pairs[r], (P - lo[m]).min())
            assert (P <= hi[m][None, :] + 1e-12).all(), (pairs[r], (hi[m] - P).min())
            out = 1 - P.sum(axis=1)      # every cell of the box, removed ones too: the rest left
            assert (out >= tb.out_lo[r] - 1e-12).all() and (out <= tb.out_hi[r] + 1e-12).all()
            checked += len(x)
    return checked


@pytest.mark.parametrize("name,eta,n_pairs", [("vanderpol", [0.25], 40), ("dubins", [0.2], 30),
                                               ("spiral", [0.1], 20), ("spiral-gauss", [0.1], 20),
                                               ("robot", [0.1], 20)])
def test_bounds_hold_on_sampled_points(name, eta, n_pairs):
    """10⁵ points in all: every sampled point's exact probability lies within the bounds."""
    s = load_example(name, eta)
    rng = np.random.default_rng(7)
    a = abstract(s)
    some = np.repeat(a.valid, a.n_inputs) & (a.f_over.sizes() > 0)
    pairs = rng.choice(np.flatnonzero(some), n_pairs, replace=False)
    assert check_pairs(s, pairs, 100_000 // (5 * n_pairs), rng) >= 100_000 // 5 - 8 * n_pairs


@pytest.mark.parametrize("name,eta", [("vanderpol", [0.1]), ("dubins", [0.2]), ("robot", [0.05]),
                                      ("spiral-gauss", [0.05])])
def test_sums_bracket_one(name, eta):
    """Σ p_lo ≤ 1 ≤ Σ p_hi per pair, the sink's share included (the polytope is not empty)."""
    s = load_example(name, eta)
    a = abstract(s)
    pairs = np.flatnonzero(np.repeat(a.valid, a.n_inputs))
    tb = transition_bounds(a, s.noise_model, pairs)
    lo_sum, hi_sum = tb.out_lo.copy(), tb.out_hi.copy()
    for row, _, lo, hi in tb.edges():
        lo_sum += np.bincount(row, weights=lo, minlength=len(pairs))
        hi_sum += np.bincount(row, weights=hi, minlength=len(pairs))
    assert (lo_sum <= 1 + 1e-12).all() and (hi_sum >= 1 - 1e-12).all()
    assert (lo_sum > 0).any()     # not vacuous


def robot_cell_pair():
    s = load_example("robot", [0.1])
    a = abstract(s)
    return s, a, transition_bounds(a, s.noise_model, np.array([0]))   # cell (0, 0), u = (0, 0)


def test_uniform_masses_by_hand():
    """Robot, cell [0, 0.1]², u = 0, D = [−0.09, 0.09]²: f(x) = x ranges over the cell. Per
    dimension cell 0 keeps [0.5, 5/9] (0.09/0.18 at either end, 0.1/0.18 at the mode 0.05),
    cell 1 [0, 0.5]; the working box keeps [0.5, 1]."""
    _, a, tb = robot_cell_pair()
    (row, cell, lo, hi), = list(tb.edges())
    got = {int(c): (l, h) for c, l, h in zip(cell, lo, hi)}
    n0 = a.grid.n[0]
    want = {0: (0.25, 25 / 81), 1: (0.0, 5 / 18), n0: (0.0, 5 / 18), n0 + 1: (0.0, 0.25)}
    assert set(got) == set(want)
    for c, (l, h) in want.items():
        assert got[c][0] <= l and l - got[c][0] < 1e-15, (c, got[c])
        assert got[c][1] >= h and got[c][1] - h < 1e-15, (c, got[c])
    assert tb.out_lo[0] == 0.0 and 0.75 <= tb.out_hi[0] < 0.75 + 1e-15


def test_truncated_normal_masses_by_hand():
    """1-D, x⁺ = x, cell [3/8, 1/2], D = [−1/8, 1/8], σ = 1/16 (binary grid lines, so Φ is the
    cell exactly): the home cell's mass is smallest
    at either end, (Φ(2) − Φ(0))/(Φ(2) − Φ(−2)), largest at the centre, (Φ(1) − Φ(−1))/(…);
    the next cell up gets 0 at Φ_lo and (Φ(0) − Φ(−2))/(…) at Φ_hi."""
    s = make_system(region=([0], [1]), eta=0.125, inputs=[[]], noise=([-0.125], [0.125]),
                    target=([0.875], [1]), dynamics=["x1"], density="truncated-normal",
                    sigma=[0.0625])
    a = abstract(s)
    tb = transition_bounds(a, s.noise_model, np.array([3]))
    (row, cell, lo, hi), = list(tb.edges())
    Z = math.erf(2 / math.sqrt(2))
    home = (math.erf(2 / math.sqrt(2)) / 2 / Z, math.erf(1 / math.sqrt(2)) / Z)
    up = (0.0, math.erf(2 / math.sqrt(2)) / 2 / Z)
    got = dict(zip(cell.tolist(), zip(lo, hi)))
    assert set(got) == {2, 3, 4}
    for c, (l, h) in ((3, home), (4, up), (2, up)):
        assert got[c][0] <= l + 1e-15 and l - got[c][0] < 1e-12, (c, got[c], l)
        assert got[c][1] >= h - 1e-15 and got[c][1] - h < 1e-12, (c, got[c], h)


@pytest.mark.parametrize("density,sigma,field", [
    ("gaussian", None, "noise.density"),
    ("truncated-normal", None, "noise.sigma"),
    ("truncated-normal", [0.0], "noise.sigma[0]"),
    ("truncated-normal", [-0.1], "noise.sigma[0]"),
    ("truncated-normal", [0.1, 0.1], "noise.sigma"),
    ("uniform", [0.1], "noise.sigma"),
    (3, None, "noise.density"),
])
def test_bad_density_fields(density, sigma, field):
    with pytest.raises(SpecError) as e:
        make_noise(((Fraction(-1),), (Fraction(1),)), density, sigma)
    assert e.value.field == field


def test_sampling_follows_the_density():
    """Draws stay in D; the truncated normal's second moment matches its closed form."""
    nm = make_noise(((Fraction(-1, 10),), (Fraction(1, 10),)), "truncated-normal", [0.05])
    w = nm.sample(np.random.default_rng(0), 200_000)[:, 0]
    assert w.min() >= -0.1 and w.max() <= 0.1
    a = 2.0      # E[w²] of N(0, σ²) truncated to ±aσ: σ²(1 − 2aφ(a)/(2Φ(a) − 1))
    var = 0.05 ** 2 * (1 - 2 * a * math.exp(-a * a / 2) / math.sqrt(2 * math.pi) / math.erf(a / math.sqrt(2)))
    assert abs((w ** 2).mean() - var) < 3e-5
    u = make_noise(((Fraction(-1, 10),), (Fraction(1, 10),))).sample(np.random.default_rng(0), 100_000)
    assert abs((u ** 2).mean() - 0.01 / 3) < 5e-5
