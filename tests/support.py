"""What the tests share (imported as ``support``; no test module imports another).

* the examples: :func:`load_example`, :func:`example_run` (runs cached per session);
* :func:`succ`, :func:`table`, :func:`mask_set` — an abstraction's successor sets as Python sets;
* :class:`RefSolver` — an independent, deliberately naive implementation of the fixed points of
  SPEC §4 and the controller of SPEC §5 over plain Python sets;
* :func:`random_abstraction` and the hypothesis strategy :func:`abstractions` — the one
  generator of random abstractions (index boxes on 1-D to 3-D grids, or named finite ones);
* :func:`assert_same` — every set and the controller of several backends, cell by cell (and
  against :class:`RefSolver`); :func:`assert_operators_agree` — every operator on random sets.
"""
from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import hashlib
import json

import numpy as np
from hypothesis import strategies as st

from satsynth.abstraction import Abstraction, finite, load
from satsynth.cli import main as cli_main
from satsynth.abstraction.relation import BoxRelation
from satsynth.algebra import make_backend
from satsynth.model.grid import Grid
from satsynth.synthesis import pipeline
from satsynth.synthesis.controller import NO_INPUT

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
#: a 2-D spec of the identity on [0, 2]² at η = 0.5 (16 cells): the small plane the output
#: and stream tests draw and run
TWO_D = """name = "plane"
[region]
lo = [0, 0]
hi = [2, 2]
[grid]
eta = 0.5
[inputs]
values = [[]]
[noise]
lo = [-0.01, -0.01]
hi = [0.01, 0.01]
[target]
lo = [0, 0]
hi = [1, 1]
[dynamics]
x1 = "x1"
x2 = "x2"
"""
DATA = Path(__file__).resolve().parent / "data"


# -- the examples -------------------------------------------------------------------------------
COARSE = {"robot": [0.1], "spiral": [0.1], "vanderpol": [0.25], "dubins-paper": [0.2], "dubins": [0.2],
          "two-cell": None, "two-cell-no-epsilon": None}


def load_example(name, eta=None):
    """An example spec (``examples/NAME.toml``), on another grid when ``eta`` is given."""
    s = load(EXAMPLES / f"{name}.toml")
    if eta is not None:
        s = s.with_eta(eta)
    return s


_RUNS: dict = {}


def example_run(name, eta="coarse", warm_start=True):
    """(spec, RunResult) of an example, computed once per session (``"coarse"``: COARSE)."""
    eta = COARSE[name] if eta == "coarse" else eta
    key = (name, tuple(eta) if eta else None, warm_start)
    if key not in _RUNS:
        s = load_example(name, eta)
        _RUNS[key] = (s, pipeline.run(s, warm_start=warm_start))
    return _RUNS[key]


def mp_ops():
    """The mpmath interpretation of expressions (constants exactly as rationals)."""
    from satsynth.model.expr import MpOps
    return MpOps


# -- successor sets as Python sets --------------------------------------------------------------
def succ(rel, valid, cell, u, n_inputs):
    """Successor set of (cell, u): the valid cells in it and whether φ is in it (a removed
    cell is φ, SPEC §2)."""
    p = cell * n_inputs + u
    members = [int(c) for c in rel.members(p)]
    cells = frozenset(c for c in members if valid[c])
    return cells, bool(rel.sink[p]) or len(cells) < len(members)


def table(a):
    """{(cell, u): ((Fo cells, Fo sink), (Fu cells, Fu sink))} over the valid cells."""
    out = {}
    for x in np.flatnonzero(a.valid):
        for u in range(a.n_inputs):
            out[(int(x), u)] = (succ(a.f_over, a.valid, int(x), u, a.n_inputs),
                                succ(a.f_under, a.valid, int(x), u, a.n_inputs))
    return out


def mask_set(mask):
    """The cells of a mask as a frozenset of ids."""
    return frozenset(int(i) for i in np.flatnonzero(mask))


# -- an independent reference of SPEC §4-5 over Python sets ----------------------------------
class RefSolver:
    """SPEC §4 and §5 literally, over Python sets; ``fo[x][u] = (cells, sink)``, same for fu."""

    def __init__(self, cells, n_inputs, fo, fu, b_under, b_over):
        self.X = frozenset(cells)
        self.U = range(n_inputs)
        self.fo, self.fu = fo, fu
        self.bu, self.bo = frozenset(b_under), frozenset(b_over)

    @staticmethod
    def from_abstraction(a):
        t = table(a)
        fo = {x: {} for x in np.flatnonzero(a.valid).tolist()}
        fu = {x: {} for x in fo}
        for (x, u), (o, un) in t.items():
            fo[x][u], fu[x][u] = o, un
        return RefSolver(fo.keys(), a.n_inputs, fo, fu, mask_set(a.b_under), mask_set(a.b_over))

    # F(x,u) ⊆ T: no sink, every cell in T;  F(x,u) ∩ T ≠ ∅: some cell in T (φ never in T)
    def _sub(self, F, x, u, T):
        cells, sink = F[x][u]
        return not sink and cells <= T

    def _meet(self, F, x, u, T):
        return bool(F[x][u][0] & T)

    def cpre(self, F, T):
        return frozenset(x for x in self.X if any(self._sub(F, x, u, T) for u in self.U))

    def pre(self, F, T):
        return frozenset(x for x in self.X if any(self._meet(F, x, u, T) for u in self.U))

    def pre_diff(self, T):
        return frozenset(x for x in self.X if any((self.fo[x][u][0] - self.fu[x][u][0]) & T
                                                  for u in self.U))

    def apre(self, T, S):
        return frozenset(x for x in self.X if any(
            self._sub(self.fo, x, u, T) and self._meet(self.fu, x, u, S) for u in self.U))

    def upre(self, T, S):
        return frozenset(x for x in self.X if any(
            self._sub(self.fu, x, u, T) and self._meet(self.fo, x, u, S) for u in self.U))

    @staticmethod
    def lfp(f):
        z = frozenset()
        while True:
            n = f(z)
            if n == z:
                return z
            z = n

    @staticmethod
    def gfp(f, y):
        while True:
            n = f(y)
            if n == y:
                return y
            y = n

    def nu_mu(self, g, y0=None):
        return self.gfp(lambda y: self.lfp(lambda z: g(y, z)), self.X if y0 is None else y0)

    def w_under(self, y0=None):
        nb = self.X - self.bu
        return self.nu_mu(lambda y, z: (nb & (self.apre(y, z) | self.cpre(self.fo, z)))
                          | (self.bu & self.cpre(self.fo, y)), y0)

    def w_over(self):
        nb = self.X - self.bo
        return self.nu_mu(lambda y, z: (nb & self.upre(y, z))
                          | (self.bo & (self.cpre(self.fu, y) | self.pre_diff(y))))

    def as_reach(self):
        nb = self.X - self.bu
        return self.nu_mu(lambda y, z: (nb & (self.apre(y, z) | self.cpre(self.fo, z))) | self.bu)

    def wc_reach(self):
        return self.lfp(lambda z: self.cpre(self.fo, z) | self.bu)

    def wc_buchi(self):
        return self.nu_mu(lambda y, z: (self.bu & self.cpre(self.fo, y)) | self.cpre(self.fo, z))

    def l_over(self, wu):
        return self.X - self.lfp(lambda x: self.pre(self.fu, x) | wu)

    def controller(self, w):
        """SPEC §5: replay the last outer iteration with Y = W̲; lowest index first."""
        c = {}
        nb = self.X - self.bu
        z = frozenset()
        while True:
            new = ((nb & (self.apre(w, z) | self.cpre(self.fo, z)))
                   | (self.bu & self.cpre(self.fo, w))) - z
            if not new:
                break
            for x in new & nb:
                c[x] = min(u for u in self.U
                           if (self._sub(self.fo, x, u, w) and self._meet(self.fu, x, u, z))
                           or self._sub(self.fo, x, u, z))
            z = z | new
        assert z == w
        for x in self.bu & w:
            c[x] = min(u for u in self.U if self._sub(self.fo, x, u, w))
        return c

    def expected(self):
        """Every set of the pipeline and the controller table, as the reference computes them."""
        wu = self.w_under()
        sets = dict(w_under=wu, w_over=self.w_over(), l_over=self.l_over(wu),
                    almost_sure_reach=self.as_reach(), worst_case_reach=self.wc_reach(),
                    worst_case=self.wc_buchi())
        return sets, self.controller(wu)


# -- the one generator of random abstractions --------------------------------------------------
def random_abstraction(rng: np.random.Generator, kind: str = "box", dims=(5,), periodic=None,
                       n_inputs: int = 2, p_removed: float = 0.1,
                       sink_on_removed: bool = True) -> Abstraction:
    """A random abstraction with ``Fu ⊆ Fo`` (SPEC §3).

    ``kind="box"``: index boxes on a grid of ``dims`` cells (sizes not powers of two, periodic
    dimensions wrapped), shifted boxes of extent ≤ 4 around each cell, some empty, sink flags,
    removed cells (φ); ``sink_on_removed`` flags φ where a box meets a removed cell, as the grid
    abstraction always does (without it, a removed cell is a successor outside every set).
    ``kind="finite"``: a named finite abstraction of ``dims[0]`` cells built by
    :func:`satsynth.abstraction.finite` (explicit lists; a missing pair means Fo = {φ}).
    """
    if kind == "finite":
        return _random_finite(rng, int(dims[0]), n_inputs, p_removed)
    dims = tuple(int(k) for k in dims)
    periodic = tuple(bool(p) for p in (periodic or [False] * len(dims)))
    grid = Grid(tuple(Fraction(0) for _ in dims), tuple(Fraction(k) for k in dims), dims,
                periodic)
    N, U, D = grid.size, n_inputs, len(dims)
    valid = rng.random(N) >= p_removed
    if not valid.any():
        valid[0] = True
    P = N * U
    idx = grid.unflat(np.repeat(np.arange(N), U))
    lo_o, hi_o, lo_u, hi_u = (np.empty((P, D), dtype=np.int64) for _ in range(4))
    for d, n in enumerate(dims):
        ext = rng.integers(1, min(n, 4) + 1, size=P)
        a = idx[:, d] + rng.integers(-2, 3, size=P) - ext // 2
        b = a + ext - 1
        if periodic[d]:
            a2 = np.mod(a, n)
            a, b = a2, a2 + (b - a)
        else:
            a, b = np.clip(a, 0, n - 1), np.clip(b, 0, n - 1)
        lo_o[:, d], hi_o[:, d] = a, b
        ia, ib = a + rng.integers(0, 2, size=P), b - rng.integers(0, 2, size=P)  # Fu inside
        lo_u[:, d], hi_u[:, d] = np.minimum(ia, b + 1), ib
        if periodic[d]:      # the relation's convention: lo in [0, n)
            sh = np.where(lo_u[:, d] >= n, n, 0)
            lo_u[:, d] -= sh
            hi_u[:, d] -= sh
    empty_o = rng.random(P) < 0.05
    hi_o[empty_o, 0] = lo_o[empty_o, 0] - 1
    empty_u = (hi_u < lo_u).any(axis=1) | empty_o | (rng.random(P) < 0.1)
    lo_u[empty_u, 0], hi_u[empty_u, 0] = 1, 0
    sink_o = rng.random(P) < 0.15
    sink_u = sink_o & (rng.random(P) < 0.5)
    sink_o |= empty_o          # Fo(x,u) is never empty: the noise has a density (SPEC §3)
    removed_pair = ~np.repeat(valid, U)
    lo_o[removed_pair], hi_o[removed_pair] = 1, 0
    lo_u[removed_pair], hi_u[removed_pair] = 1, 0
    sink_o |= removed_pair
    sink_u |= removed_pair
    return _box_abstraction(rng, grid, U, valid, (lo_o, hi_o, sink_o), (lo_u, hi_u, sink_u),
                            sink_on_removed)


def _box_abstraction(rng, grid, U, valid, over, under, sink_on_removed=True) -> Abstraction:
    """The abstraction of per-pair index boxes ``over``/``under`` = (lo, hi, sink) on
    ``grid``, with random target sets B̲ ⊆ B̄ (φ flagged where a box meets a removed cell)."""
    fo = BoxRelation(grid, U, over[0].astype(np.int32), over[1].astype(np.int32), over[2])
    fu = BoxRelation(grid, U, under[0].astype(np.int32), under[1].astype(np.int32), under[2])
    if sink_on_removed:
        fo.sink |= fo.count_in(~valid) > 0
        fu.sink |= fu.count_in(~valid) > 0
        fo.sink |= fu.sink
    N = grid.size
    bu = (rng.random(N) < 0.2) & valid
    bo = (bu | (rng.random(N) < 0.1)) & valid
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=grid, inputs=list(range(U)))


def separable_abstraction(rng: np.random.Generator, dims=(5, 5), periodic=None,
                          n_inputs: int = 2, p_removed: float = 0.1, monotone: bool = True,
                          wrap: bool = True) -> Abstraction:
    """A random box abstraction (``Fu ⊆ Fo``, SPEC §3) whose bounds in each dimension d read
    the index of one dimension ``src[d]`` only — a monotone shift of it with ``monotone`` —
    as the robot's ``x + u`` does: the bound predicates' one-dimension shortcuts
    (satsynth/algebra/sat_predicates.py), which :func:`random_abstraction`'s per-pair shifts
    never reach. ``wrap=False`` keeps periodic boxes from wrapping (so ``Pre_{Fo∖Fu}`` is
    structural on periodic grids)."""
    dims = tuple(int(k) for k in dims)
    D = len(dims)
    periodic = tuple(bool(p) for p in (periodic or [False] * D))
    grid = Grid(tuple(Fraction(0) for _ in dims), tuple(Fraction(k) for k in dims), dims,
                periodic)
    U = n_inputs
    N, P = grid.size, grid.size * U
    valid = rng.random(N) >= p_removed
    valid[0] = True
    idx = grid.unflat(np.repeat(np.arange(N), U))
    uu = np.tile(np.arange(U), N)
    src = [int(rng.integers(0, D)) for _ in range(D)]
    lo_o, hi_o, lo_u, hi_u = (np.empty((P, D), dtype=np.int64) for _ in range(4))
    for d, n in enumerate(dims):
        m = dims[src[d]]
        if monotone:        # per input and source index a centre, non-decreasing
            cen = np.sort(rng.integers(-1, n + 1, size=(U, m)), axis=1)
            ext = np.full((U, m), int(rng.integers(1, min(n, 3) + 1)), dtype=np.int64)
        else:
            cen = rng.integers(-1, n + 1, size=(U, m))
            ext = rng.integers(1, min(n, 4) + 1, size=(U, m))
        j = idx[:, src[d]]
        a = cen[uu, j] - ext[uu, j] // 2
        b = a + ext[uu, j] - 1
        if periodic[d] and wrap:
            a2 = np.mod(a, n)
            a, b = a2, a2 + (b - a)
        else:
            a, b = np.clip(a, 0, n - 1), np.clip(b, 0, n - 1)
        lo_o[:, d], hi_o[:, d] = a, b
        sh = rng.integers(0, 2, size=(U, m, 2))     # Fu inside Fo, per source index too
        ia, ib = a + sh[uu, j, 0], b - sh[uu, j, 1]
        lo_u[:, d], hi_u[:, d] = np.minimum(ia, b + 1), ib
        if periodic[d]:
            s2 = np.where(lo_u[:, d] >= n, n, 0)
            lo_u[:, d] -= s2
            hi_u[:, d] -= s2
    empty_u = (hi_u < lo_u).any(axis=1) | (rng.random(P) < 0.1)
    lo_u[empty_u, 0], hi_u[empty_u, 0] = 1, 0
    sink_o = rng.random(P) < 0.1
    sink_u = sink_o & (rng.random(P) < 0.5)
    removed_pair = ~np.repeat(valid, U)
    for lo, hi in ((lo_o, hi_o), (lo_u, hi_u)):
        lo[removed_pair], hi[removed_pair] = 1, 0
    sink_o |= removed_pair
    sink_u |= removed_pair
    return _box_abstraction(rng, grid, U, valid, (lo_o, hi_o, sink_o), (lo_u, hi_u, sink_u))


def _random_finite(rng, N, U, p_removed) -> Abstraction:
    cells = [f"q{i}" for i in range(N)]
    inputs = [f"u{j}" for j in range(U)]
    fo, fu = {}, {}
    for c in cells:
        for u in inputs:
            if rng.random() < 0.1:
                continue                                   # missing pair: Fo = {φ}, Fu = ∅
            o = sorted(set(rng.choice(cells, size=int(rng.integers(0, 4))).tolist()))
            sink = bool(rng.random() < 0.2) or not o      # Fo is never empty
            un = [x for x in o if rng.random() < 0.6]
            fo[(c, u)] = o + (["sink"] if sink else [])
            fu[(c, u)] = un + (["sink"] if sink and rng.random() < 0.5 else [])
    bu = [c for c in cells if rng.random() < 0.25]
    bo = sorted(set(bu) | {c for c in cells if rng.random() < 0.15})
    removed = [c for c in cells if rng.random() < p_removed][:max(0, N - 1)]
    return finite(cells, inputs, fo, fu, bu, bo, removed)


_DIMS = st.one_of(st.tuples(st.integers(1, 30)),
                  st.tuples(st.integers(1, 8), st.integers(1, 8)),
                  st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 5)))


@st.composite
def abstractions(draw, kind: str = "box", max_cells: int = 240, max_inputs: int = 4,
                 sink_on_removed=st.just(True)):
    """Hypothesis strategy over :func:`random_abstraction` (at most ``max_cells`` cells)."""
    seed = draw(st.integers(0, 2 ** 31 - 1))
    U = draw(st.integers(1, max_inputs))
    if kind == "finite":
        dims = (draw(st.integers(1, min(max_cells, 9))),)
        per = None
    else:
        dims = draw(_DIMS.filter(lambda t: int(np.prod(t)) <= max_cells))
        per = draw(st.lists(st.booleans(), min_size=len(dims), max_size=len(dims)))
    p_removed = draw(st.sampled_from([0.0, 0.1, 0.3]))
    return random_abstraction(np.random.default_rng(seed), kind, dims, per, U, p_removed,
                              draw(sink_on_removed))


# -- agreement --------------------------------------------------------------------------------
def assert_same(a: Abstraction, backends=("explicit", "bdd"), reference: bool = False,
                **synth):
    """Every set and the canonical controller of each backend, equal cell by cell to the first
    backend's (and, with ``reference``, to :class:`RefSolver`'s). Returns the first result."""
    runs = {b: pipeline.synthesize(a, backend=b, **synth) for b in backends}
    first = backends[0]
    ref = runs[first]
    for b, r in runs.items():
        assert set(r.sets) == set(ref.sets), (b, set(r.sets) ^ set(ref.sets))
        for k in ref.sets:
            diff = np.flatnonzero(ref.sets[k] != r.sets[k])
            assert len(diff) == 0, f"{k}: {first} and {b} differ at cells {diff[:10]}"
        diff = np.flatnonzero(ref.controller.table != r.controller.table)
        assert len(diff) == 0, f"controllers of {first} and {b} differ at cells {diff[:10]}"
    if reference:
        exp, ctrl = RefSolver.from_abstraction(a).expected()
        for k, v in exp.items():
            assert mask_set(ref.sets[k]) == v, f"{k}: {first} differs from the reference"
        assert ref.controller.table.tolist() == [ctrl.get(x, NO_INPUT) for x in range(a.n_cells)]
        assert exp["w_under"] <= exp["w_over"] and not (exp["w_under"] & exp["l_over"])
    return ref


def sat_as_explicit(a: Abstraction, options: dict):
    """The SAT backend with ``options`` on ``a``: every set and the canonical controller equal
    to the explicit backend's. Returns the SAT run (its ``stats`` are the backend's)."""
    ref = pipeline.synthesize(a, "explicit")
    r = pipeline.synthesize(a, "sat", backend_options=options)
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)
    return r


def operator_masks(alg, T, S, within=None) -> list[np.ndarray]:
    """Every predecessor operator of ``alg`` on the sets T, S inside ``within``, per input and
    for ∃u, as masks."""
    out = []
    for u in [None] + list(range(alg.n_inputs)):
        for rel in ("fo", "fu"):
            out.append(alg.to_mask(alg.cpre(rel, T, u=u, within=within)))
        for rel in ("fo", "fu", "fo-fu"):
            out.append(alg.to_mask(alg.pre(rel, T, u=u, within=within)))
        out.append(alg.to_mask(alg.apre(T, S, u=u, within=within)))
        out.append(alg.to_mask(alg.upre(T, S, u=u, within=within)))
    return out


def assert_operators_agree(a: Abstraction, backends, seed: int, rounds: int = 4):
    """Every predecessor operator, with and without ``u`` and ``within``, on random sets: the
    same mask from every backend."""
    algs = {b: make_backend(b, a) for b in backends}
    rng = np.random.default_rng(seed)
    for _ in range(rounds):
        t, s, w = (rng.random(a.n_cells) < p for p in (0.6, 0.4, 0.7))
        res = {}
        for b, alg in algs.items():
            T, S, W = alg.from_mask(t), alg.from_mask(s), alg.from_mask(w)
            res[b] = [m for within in (None, W) for m in operator_masks(alg, T, S, within)]
        ref = res[backends[0]]
        for b in backends[1:]:
            for i, (x, y) in enumerate(zip(ref, res[b])):
                assert np.array_equal(x, y), (b, i, np.flatnonzero(x != y))


# -- the command line: one run and its one-line error ----------------------------------------
def run_cli(capsys, argv):
    """``satsynth ARGV`` in this process: (exit code, stdout, stderr)."""
    rc = cli_main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def one_error(rc, err, *words):
    """Exit 2 with one ``satsynth: error:`` line holding every word (the bad-input promise)."""
    assert rc == 2, err
    assert err.startswith("satsynth: error: ") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "internal error" not in err
    for w in words:
        assert w in err, (w, err)


def reseal(d, names=None):
    """Recompute the manifest's hashes of a hand-edited run directory (of ``names``, default
    every listed file): a forger's run, whose content the loaders must still check."""
    d = Path(d)
    m = json.loads((d / "manifest.json").read_text())
    for name in (names if names is not None else list(m["files"])):
        data = (d / name).read_bytes()
        m["files"][name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    (d / "manifest.json").write_text(json.dumps(m))


def tightest_v_cell(a, noise, sets, p) -> tuple[int, float]:
    """The cell with V > 0 where step two's V is closest to Storm's δ-upper reference of the
    run's own controller (an upper bound on the true value), and that gap: V + 10⁻³ there
    exceeds the true value whenever the gap is below 10⁻³ (needs stormpy)."""
    from satsynth.synthesis.explicit_models import interval_mdp
    from satsynth.verify import storm
    hi = interval_mdp(a, sets["w_under"], sets["l_over"], noise, "delta", controller=p.table)
    cells = hi.space.cells
    gap = storm.robust_values(hi)[: len(cells)] - p.v_lower[cells]
    k = int(np.argmin(np.where(p.v_lower[cells] > 0, gap, np.inf)))
    return int(cells[k]), float(gap[k])


def storm_models(d, spec):
    """The Storm models of run ``d`` of ``spec``, as ``check --storm`` builds them
    (:func:`satsynth.cli.storm.load_run_models`, with step two's V)."""
    from satsynth.cli.storm import load_run_models

    class Args:
        run, eta = str(d), None
        face_decider, faces = None, None
    Args.spec = str(spec)
    return load_run_models(Args(), need_v=True)


def tightest_product_v_state(d, spec, p) -> tuple[int, int, float]:
    """``(q, x, gap)``: the product state with V > 0 of run ``d`` (its probability ``p``) where
    Storm's δ-upper reference of the run's own controller (an upper bound on the true value)
    is closest to V, and that gap (needs stormpy)."""
    from satsynth.verify import storm
    hi = storm_models(d, spec).interval_mdp("delta", controlled=True)
    n = hi.info["product_states"]
    up = storm.robust_values(hi)[:n]
    xs, qs = hi.space.cells[:n], hi.space.qs[:n]
    v = p.v_product[qs, xs]
    gap = np.where(v > 0, up - v, np.inf)
    k = int(np.argmin(gap))
    return int(qs[k]), int(xs[k]), float(gap[k])


def probability_mutant(d, tmp_path, name, p):
    """A copy of run ``d`` (uniform or refined) named ``name`` with the step-two result ``p``
    as its probability.npz (over the run's own cells), the manifest resealed."""
    import shutil
    from satsynth.formats import manifest
    from satsynth.formats.probability import load_probability, save_probability
    m = Path(tmp_path) / name
    shutil.copytree(d, m)
    run = manifest.open_run(d, refined=True)
    _, grid = load_probability(run.open("probability.npz"), "probability.npz")
    save_probability(p, grid, m / "probability.npz", partition=run.partition())
    reseal(m)
    return m
