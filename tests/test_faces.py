"""SPEC §3 "Faces are decided exactly" and the per-point Fu, on grids small enough to know every
answer by hand; then soundness by sampling (Fo and Fu) and the z3 path.

Notation as in test_core_abstraction.py: cell i = [lo + iη, lo + (i+1)η]; S1 = [Φlo + dlo,
Φhi + dhi]; Fo = the cells overlapping S1 with positive volume; Fu = the cells j with
Φhi + dlo < b_j and Φlo + dhi > a_j (the per-point rule). The expected sets below are those of
the exact image f(cl(x̂)); the float rule alone (:func:`successors` without faces) is shown to
differ, so that each test can fail.
"""
from __future__ import annotations

from fractions import Fraction as Fr

import numpy as np
import pytest

from satsynth.abstraction import abstract, phi
from satsynth.abstraction.faces import FaceClaim
from satsynth.abstraction.successors import NoiseBounds, successors
from satsynth.model import expr as E
from satsynth.model.exact import ExactOps, QArray, QInterval
from satsynth.model.system import make_system
from satsynth.verify.faces import z3_face_decider
from satsynth.verify.prove import Status, cell_rational_box, check_face

from support import load_example, table

S = frozenset


def system1d(f, noise, region=(0, 1), eta=0.25, obstacles=()):
    return make_system(region=([region[0]], [region[1]]), eta=eta, inputs=[[]],
                       noise=([noise[0]], [noise[1]]), target=([region[0]], [region[1]]),
                       dynamics=[f], obstacles=[([a], [b]) for a, b in obstacles])


def rows(a):
    """{cell: (Fo cells, Fo sink, Fu cells, Fu sink)} for input 0."""
    return {x: (fo[0], fo[1], fu[0], fu[1]) for (x, u), (fo, fu) in table(a).items()}


def float_rule(s):
    """{cell: (Fo cells, Fo sink, Fu cells, Fu sink)} of the float rule alone (no face decided),
    for a 1-D system without obstacles."""
    g = s.grid
    ids = np.arange(g.size)
    lo, hi = g.cell_box(ids)
    p_lo, p_hi = phi(s, 0, lo, hi)
    r = successors(g, NoiseBounds(s.noise, s.noise_under), [p_lo[:, 0]], [p_hi[:, 0]])
    out = {}
    for x in ids:
        fo = S(range(int(np.broadcast_to(r[0][0], (g.size,))[x]),
                     int(np.broadcast_to(r[1][0], (g.size,))[x]) + 1))
        fu = S(range(int(np.broadcast_to(r[3][0], (g.size,))[x]),
                     int(np.broadcast_to(r[4][0], (g.size,))[x]) + 1))
        out[int(x)] = (fo, bool(np.broadcast_to(r[2], (g.size,))[x]), fu,
                       bool(np.broadcast_to(r[5], (g.size,))[x]))
    return out


def counts(a, kind):
    return a.info["faces"][kind]


# -- by hand -----------------------------------------------------------------------------------
def test_face_exactly_on_a_line():
    """f = x + 1/10 on [0, 1], η = 1/10 (n = 10), D = ±1/10 — no number here is a double.
    Exactly: Φ(i) = [(i+1)/10, (i+2)/10], S1 = [i/10, (i+3)/10]: both faces ON grid lines, so
    Fo(i) = {i, i+1, i+2} ∩ {0..9}, φ iff (i+3)/10 > 1, i.e. i ≥ 8 (i = 7: S1_hi = 1 exactly,
    i = 0: S1_lo = 0 exactly: no φ). Rounded outward, S1 sticks out by an ulp on both sides:
    the float rule adds cells i-1 and i+3 and φ at i = 0 and i = 7 (probability-zero layers).
    Fu (per point): (i+2)/10 - 1/10 < b_j and (i+1)/10 + 1/10 > a_j: j = i+1 only (the faces
    of S2 on lines exclude their neighbours); φ iff (i+2)/10 > 1: i = 9, Fu(9) = {φ}."""
    s = system1d("x1 + 1/10", (Fr(-1, 10), Fr(1, 10)), eta=Fr(1, 10))
    a = abstract(s)
    exp = {i: (S(j for j in (i, i + 1, i + 2) if j <= 9), i >= 8,
               S({i + 1}) if i < 9 else S(), i == 9) for i in range(10)}
    assert rows(a) == exp
    fl = float_rule(s)
    assert fl[3][0] == S({2, 3, 4, 5, 6}) and fl[0][1] and fl[7][1]     # the spurious layers
    # top layers i+3 (i = 0..6) and bottom layers i-1 (i = 1..9) dropped; φ dropped at 0 and 7
    assert counts(a, "fo_layer")["changed"] == 16
    assert counts(a, "sink")["changed"] == 2
    assert all(counts(a, k)["z3"] == 0 and counts(a, k)["undecided"] == 0
               for k in ("fo_layer", "fu_layer", "sink"))
    assert counts(a, "fu_layer")["changed"] == 0
    # every dropped layer is a proved claim kept for a checker (SPEC §10)
    claims = a.faces.claims(s.grid, s.noise, s.noise_under)
    assert len(claims) == 18 and all(how == "exact" for _, how in claims)
    c, _ = claims[0]          # cell 0: its bottom layer -1 (φ): f ≥ line(0) - (-1/10)
    assert c == FaceClaim(0, 0, 0, "lo", Fr(1, 10), False)


def test_face_on_an_obstacle_line():
    """As above with the obstacle [1/2, 3/5]: cell 5 is removed (φ). S1(2) = [2/10, 5/10] and
    S1(6) = [6/10, 9/10] only touch it: exactly, Fo(2) = {2, 3, 4} and Fo(6) = {6, 7, 8}
    without φ; rounded outward both meet cell 5 (→ φ). S1(3), S1(4) overlap it: φ."""
    s = system1d("x1 + 1/10", (Fr(-1, 10), Fr(1, 10)), eta=Fr(1, 10),
                 obstacles=[(Fr(1, 2), Fr(3, 5))])
    a = abstract(s)
    r = rows(a)
    assert r[2][:2] == (S({2, 3, 4}), False) and r[6][:2] == (S({6, 7, 8}), False)
    assert r[3][:2] == (S({3, 4}), True) and r[4][:2] == (S({4, 6}), True)
    assert counts(a, "obstacle")["changed"] == 2


def test_face_one_ulp_past_the_line_is_kept():
    """f = x + c, c = 1/8 + 2^-55 (a double), on [0, 1], η = 1/8, D = ±1/8: lines are dyadic.
    sup f + 1/8 = (i+3)/8 + 2^-55 lies past the line (i+3)/8: cell i+3 is a genuine successor
    (a sliver of 2^-55): Fo(i) = {i .. i+3} ∩ {0..7}, φ iff i ≥ 5; inf f - 1/8 = i/8 + 2^-55:
    cell i-1 is not. Fu: (i+1)/8 + 2^-55 < b_j and (i+2)/8 + 2^-55 > a_j: {i+1, i+2}, φ iff
    i ≥ 6. Rounded to doubles, Φlo = i/8 + c loses its 2^-55 for i ≥ 3, Φlo + 1/8 lands ON the
    line (i+2)/8 and the float rule drops Fu's cell i+2: the exact decision restores it."""
    c = Fr(1, 8) + Fr(1, 2 ** 55)
    s = system1d(f"x1 + {c.numerator}/{c.denominator}", (Fr(-1, 8), Fr(1, 8)), eta=Fr(1, 8))
    a = abstract(s)
    exp = {i: (S(j for j in range(i, i + 4) if j <= 7), i >= 5,
               S(j for j in (i + 1, i + 2) if j <= 7), i >= 6) for i in range(8)}
    assert rows(a) == exp
    fl = float_rule(s)
    assert fl[4][2] == S({5}) and fl[4][0] == exp[4][0]
    assert counts(a, "fu_layer")["changed"] > 0 and counts(a, "fo_layer")["changed"] == 0


def test_rounded_down_bound_is_not_snapped():
    """f = x + c, c = 1/8 - 2^-56 (a double), η = 1/8 on [0, 1], D = ±1/8. inf f - 1/8 =
    i/8 - 2^-56 lies just BELOW the line i/8: cell i-1 (and φ at i = 0) are genuine successors
    and must not be snapped away; sup f + 1/8 = (i+3)/8 - 2^-56: cell i+3 is not.
    Fo(i) = {i-1 .. i+2} ∩ {0..7}, φ iff i = 0 or (i+3)/8 - 2^-56 > 1 (i ≥ 6).
    Fu: (i+1)/8 - 2^-56 < b_j and (i+2)/8 - 2^-56 > a_j: {i, i+1}, φ iff i = 7. The double
    Φhi rounds up onto (i+2)/8 and the float rule loses Fu's cell i: restored exactly."""
    c = Fr(1, 8) - Fr(1, 2 ** 56)
    s = system1d(f"x1 + {c.numerator}/{c.denominator}", (Fr(-1, 8), Fr(1, 8)), eta=Fr(1, 8))
    a = abstract(s)
    exp = {i: (S(j for j in range(i - 1, i + 3) if 0 <= j <= 7), i == 0 or i >= 6,
               S(j for j in (i, i + 1) if j <= 7), i == 7) for i in range(8)}
    assert rows(a) == exp
    assert counts(a, "fo_layer")["changed"] == 0 and counts(a, "sink")["changed"] == 0
    assert counts(a, "fo_layer")["faces"] + counts(a, "sink")["faces"] > 0   # they were asked


def test_fu_nonempty_where_s2_is_empty_2d():
    """f = (x1, x2), D = ±1/10 on cells of 1/4 (2-D, [0,1]²): S2 is empty in both dimensions,
    yet each point's noise box meets its own cell in a square ≥ 1/10 wide: Fu(x) = {x} for
    every cell, without φ (SPEC §3's per-point rule); the old S2 rule gave ∅."""
    s = make_system(region=([0, 0], [1, 1]), eta=0.25, inputs=[[]],
                    noise=([-0.1, -0.1], [0.1, 0.1]), target=([0, 0], [1, 1]),
                    dynamics=["x1", "x2"])
    a = abstract(s)
    for (x, u), (fo, fu) in table(a).items():
        assert fu == (S({x}), False)
        assert x in fo[0]


# -- the z3 path -------------------------------------------------------------------------------
def _z3_case():
    """f = x(1 - x)/10 on cells of 1/2 of [-1/4, 3/4], D = ±17/80. Cell 1 = [1/4, 3/4]: f' has
    no sign there (no point face box); centred form: f(1/2) ± 1/20·1/4 = [1/80, 3/80], so S1_hi
    = 3/80 + 17/80 = 1/4 = the line 1 (rounded: just past it). The true sup is f(1/2) = 1/40:
    sup + 17/80 = 19/80 < 1/4, so cell 1 is no successor of cell 1 — only z3 can tell."""
    return system1d("x1*(1 - x1)/10", (Fr(-17, 80), Fr(17, 80)), region=(Fr(-1, 4), Fr(3, 4)),
                    eta=Fr(1, 2))


def test_face_decided_by_z3():
    s = _z3_case()
    assert rows(abstract(s))[1][0] == S({0, 1})          # no decider: undecided, layer kept
    a0 = abstract(s)
    assert counts(a0, "fo_layer")["undecided"] == 1
    dec = z3_face_decider(s)
    a = abstract(s, face_decider=dec)
    assert rows(a)[1] == (S({0}), False, S({0}), False)
    assert counts(a, "fo_layer") == {"faces": 1, "exact": 0, "z3": 1, "z3_decided": 1,
                                     "undecided": 0, "changed": 1}
    assert dec.stats["proved"] == 1
    [(claim, how)] = a.faces.claims(s.grid, s.noise, s.noise_under)
    assert how == "decider" and claim == FaceClaim(1, 0, 0, "hi", Fr(3, 80), False)


def test_undecided_face_keeps_the_float_rule():
    """A decider that cannot decide (unknown, a timeout) changes nothing."""
    s = _z3_case()
    seen = []

    def unknown(claims):
        seen.extend(claims)
        return [None] * len(claims)

    a = abstract(s, face_decider=unknown)
    assert rows(a)[1][0] == S({0, 1})
    assert len(seen) == 1 and counts(a, "fo_layer")["undecided"] == 1


def test_z3_decider_strict_claims():
    """Fu's claims are strict: f(x) = x on [0, 1/2] has sup 1/2, so f ≤ 1/2 is proved but
    f < 1/2 is refuted (the point x = 1/2 touches the line)."""
    s = system1d("x1", (-0.1, 0.1), eta=0.5)
    dec = z3_face_decider(s)
    got = dec([FaceClaim(0, 0, 0, "hi", Fr(1, 2), False), FaceClaim(0, 0, 0, "hi", Fr(1, 2), True),
               FaceClaim(0, 0, 0, "lo", Fr(0), True), FaceClaim(0, 0, 0, "lo", Fr(-1, 9), True)])
    assert got == [True, False, False, True]


# -- soundness by sampling -------------------------------------------------------------------
def _exact_f(s, k, pts):
    """f(pts) exactly (rational f): pts a list of rational tuples → per output a list."""
    env = {x: QInterval(QArray(np.array([p[j].numerator for p in pts], dtype=object),
                               np.array([p[j].denominator for p in pts], dtype=object)))
           for j, x in enumerate(s.state_names)}
    return [E.evaluate(s.dynamics[k][d], env, ExactOps).lo.fractions(len(pts))
            for d in range(s.dim)]


def _samples(g, cell, rng, m):
    lo, hi = cell_rational_box(g, cell)
    ts = [Fr(0), Fr(1)]
    pts = [tuple(lo[d] + (hi[d] - lo[d]) * t[d] for d in range(g.dim))
           for t in np.array(np.meshgrid(*[ts] * g.dim)).T.reshape(-1, g.dim).tolist()]
    for _ in range(m):
        pts.append(tuple(lo[d] + (hi[d] - lo[d]) * Fr(int(rng.integers(0, 1001)), 1000)
                         for d in range(g.dim)))
    return pts


def _locate(g, y):
    """Cells of a rational point: every cell whose closure holds it (two or more on a line),
    None for a coordinate outside the working box."""
    import math
    per = []
    for d in range(g.dim):
        t = (y[d] - g.lo[d]) * g.n[d] / (g.hi[d] - g.lo[d])
        k = math.floor(t)
        ks = {k - 1, k} if t == k else {k}
        if g.periodic[d]:
            ks = {q % g.n[d] for q in ks}
        else:
            ks = {q for q in ks if 0 <= q < g.n[d]}
        per.append(ks)
    return per


@pytest.mark.parametrize("name,eta", [("vanderpol", [0.25]), ("vanderpol", [0.1]),
                                      ("robot", [0.1])])
def test_fo_and_fu_sound_by_sampling(name, eta):
    """Points of each sampled cell (corners included) + noise (corners of D included), in exact
    rationals: every image point lies in a closed cell of Fo (or φ ∈ Fo), and every point's
    noise box meets every Fu cell with positive volume (the per-point condition, exactly)."""
    s = load_example(name, eta)
    a = abstract(s, face_decider=z3_face_decider(s))
    g = s.grid
    rng = np.random.default_rng(0)
    ids = rng.choice(np.flatnonzero(a.valid), size=60, replace=False)
    U = a.n_inputs
    corners = [tuple(s.noise[c][d] for d, c in enumerate(t))
               for t in np.array(np.meshgrid(*[[0, 1]] * g.dim)).T.reshape(-1, g.dim).tolist()]
    for x in ids:
        for k in range(U):
            pts = _samples(g, int(x), rng, 6)
            fx = list(zip(*_exact_f(s, k, pts)))
            p = int(x) * U + k
            fo = set(a.f_over.members(p).tolist())
            fu = a.f_under.members(p).tolist()
            for y0 in fx:
                ws = corners + [tuple(s.noise[0][d] + (s.noise[1][d] - s.noise[0][d])
                                      * Fr(int(rng.integers(1, 1000)), 1000)
                                      for d in range(g.dim)) for _ in range(4)]
                for w in ws:
                    y = [y0[d] + w[d] for d in range(g.dim)]
                    per = _locate(g, y)
                    if any(not c for c in per):
                        assert a.f_over.sink[p], (x, k, y)
                        continue
                    import itertools
                    cells = {int(g.flat(np.array(t))) for t in itertools.product(*per)}
                    if not (cells & fo) and not (any(not a.valid[c] for c in cells)
                                                 and a.f_over.sink[p]):
                        raise AssertionError(f"cell {x} u{k}: f + w = {y} in {cells} ∉ Fo")
                for j in fu:
                    lo, hi = cell_rational_box(g, j)
                    for d in range(g.dim):
                        assert y0[d] + s.noise_under[0][d] < hi[d], (x, k, j)
                        assert y0[d] + s.noise_under[1][d] > lo[d], (x, k, j)


def test_proved_claims_hold():
    """Every face claim the abstraction proved (Abstraction.faces) is proved again by z3 from
    scratch — what the checker of SPEC §10 re-derives."""
    s = load_example("vanderpol", [0.1])
    a = abstract(s)
    claims = a.faces.claims(s.grid, s.noise, s.noise_under)
    assert claims
    for c, _ in claims[:: max(1, len(claims) // 40)]:
        lo, hi = cell_rational_box(s.grid, c.cell)
        r = check_face(s.dynamics[c.input][c.dim], s.state_names, lo, hi, c.side, c.bound, 10,
                       strict=c.strict)
        assert r["status"] == Status.PROVED, c


def test_faces_in_the_summary(tmp_path):
    """summary.json records the faces per kind under abstraction.faces (CLI, z3 decider)."""
    import json
    from satsynth.cli.main import main
    assert main(["run", "examples/vanderpol.toml", "--eta", "0.1", "--out", str(tmp_path),
                 "--quiet"]) == 0
    f = json.loads((tmp_path / "summary.json").read_text())["abstraction"]["faces"]
    assert set(f) >= {"fo_layer", "fu_layer", "sink", "obstacle", "decider_cpu_seconds"}
    assert f["fo_layer"]["changed"] > 0
    for kind in ("fo_layer", "fu_layer", "sink", "obstacle"):
        c = f[kind]
        assert c["faces"] == c["exact"] + c["z3_decided"] + c["undecided"]
        assert c["z3_decided"] <= c["z3"] and c["changed"] <= c["faces"]


def test_override_path_decides_faces_too():
    """A Φ from elsewhere (``phi_override``: z3 tightening's path) goes through the same rules:
    with the interval Φ itself as the override, every box, flag and face count equals the slab
    path's on VdP η = 0.1 (2,188 Fo layers dropped, two faces by z3)."""
    s = load_example("vanderpol", [0.1])
    a = abstract(s, face_decider=z3_face_decider(s))
    b = abstract(s, phi_override=lambda k, ids, lo, hi: phi(s, k, lo, hi),
                 face_decider=z3_face_decider(s))
    for r, q in ((a.f_over, b.f_over), (a.f_under, b.f_under)):
        assert np.array_equal(r.lo, q.lo) and np.array_equal(r.hi, q.hi)
        assert np.array_equal(r.sink, q.sink)
    assert a.info["faces"] == {**b.info["faces"],
                               "decider_cpu_seconds": a.info["faces"]["decider_cpu_seconds"]}
    assert a.info["faces"]["fo_layer"]["changed"] == 2188
    assert np.array_equal(a.faces.table(), b.faces.table())


def test_per_point_fu_survives_the_file_formats(tmp_path):
    """An abstraction whose Fu is non-empty where S2 is empty (test_1d_s2_empty_fu_per_point)
    round-trips through abstraction.npz and the JSON document; both readers still refuse a Fu
    cell outside Fo (the one check_fu_in_fo)."""
    import json
    from satsynth.errors import SpecError
    from satsynth.formats import abstraction_json, runs
    a = abstract(system1d("x1", (-0.1, 0.1)))
    runs.save_abstraction(a, tmp_path / "a.npz")
    abstraction_json.save(a, tmp_path / "a.json")
    for b in (runs.load_abstraction(tmp_path / "a.npz"), abstraction_json.load(tmp_path / "a.json")):
        assert rows(b) == rows(a)
        assert rows(b)[1][2] == S({1})
    d = json.loads((tmp_path / "a.json").read_text())
    d["f_under"]["lo"][0], d["f_under"]["hi"][0] = [3], [3]     # cell 3 ∉ Fo(0) = {0, 1}
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(SpecError, match="is not a subset of Fo"):
        abstraction_json.load(tmp_path / "bad.json")
