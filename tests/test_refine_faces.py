"""Issue 21, gap 1: on a partition, the faces of a coarse source's successors that lie on lines
of a finer level are decided exactly (SPEC §3), and ``check`` re-proves each decision a used
pair relies on, on the source's own box.

The systems are 1-D on [0, 1] at η = 1/4, cells 2 and 3 split once (partition cells 0, 1 of
level 0; 2..5 the level-1 cells [1/2, 5/8], [5/8, 3/4], [3/4, 7/8], [7/8, 1]). The expected
successor sets are those of the exact image, computed here in rationals from each cell's box
(:func:`oracle`): no face code, no float.
"""
from __future__ import annotations

from fractions import Fraction as Fr

import numpy as np
import pytest

import satsynth.abstraction.fine_faces as ff
from satsynth.abstraction.finite import load
from satsynth.abstraction.refine import LevelCache, partition_abstraction
from satsynth.abstraction.relation import ListRelation
from satsynth.abstraction.successors import NoiseBounds, successors
from satsynth.model.partition import Partition
from satsynth.model.system import make_system
from satsynth.verify.check import inline_runner
from satsynth.verify.check_boxes import STRICT_MARGIN
from satsynth.verify.check_partition import _fo_claims, _fu_claims, prove_partition_boxes
from satsynth.verify.faces import z3_face_decider

from support import EXAMPLES

EPS = Fr(1, 2 ** 54)


def system(f: str, d: Fr):
    return make_system(region=([0], [1]), eta=Fr(1, 4), inputs=[[]], noise=([-d], [d]),
                       target=([0], [1]), dynamics=[f])


def split(s) -> Partition:
    return Partition.uniform(s.grid).split(np.array([False, False, True, True]))[0]


def oracle(p: Partition, image, d: Fr) -> dict:
    """{cell: (Fo, φ ∈ Fo, Fu, φ ∈ Fu)} of SPEC §3 per partition cell for noise [−d, d]:
    ``image(a, b)`` is the exact [inf, sup] of f over the closed cell [a, b]."""
    boxes = [tuple(v[0] for v in p.box(c)) for c in range(p.size)]
    out = {}
    for x, (a, b) in enumerate(boxes):
        lo, hi = image(a, b)
        s1 = (lo - d, hi + d)
        fo = frozenset(j for j, (c, e) in enumerate(boxes) if min(e, s1[1]) > max(c, s1[0]))
        fu = frozenset(j for j, (c, e) in enumerate(boxes) if hi - d < e and lo + d > c)
        out[x] = (fo, s1[1] > 1 or s1[0] < 0, fu, lo + d > 1 or hi - d < 0)
    return out


def rows(a) -> dict:
    return {x: (frozenset(a.f_over.members(x).tolist()), bool(a.f_over.sink[x]),
                frozenset(a.f_under.members(x).tolist()), bool(a.f_under.sink[x]))
            for x in range(a.n_cells)}


def float_rule(s, p, cache, cell: int) -> tuple[range, range]:
    """The fine Fo and Fu index ranges (unwrapped) of the level-0 cell ``cell`` (its id on the
    base grid) by the float rule alone — what the abstraction had before the fine faces were
    decided."""
    lv = cache.get(p, 0, np.array([cell]))
    r = successors(p.grid(), NoiseBounds(s.noise, s.noise_under), [lv["phi_lo"][0, 0, 0]],
                   [lv["phi_hi"][0, 0, 0]])
    fo_f, fo_l, _, fu_f, fu_l, _ = (int(np.ravel(v[0])[0]) if isinstance(v, list) else v
                                    for v in r)
    return range(fo_f, fo_l + 1), range(fu_f, fu_l + 1)


def linear(c: Fr):
    return lambda a, b: (a + c, b + c)


def test_fo_loses_a_layer_on_a_finer_line():
    """f = x + 1/10, D = ±1/40. Cell 1 = [1/4, 1/2]: S1 = [13/40, 5/8] exactly, its top ON the
    level-1 line 5/8 (no level-0 line): Fo(1) = {1, 2}. Rounded outward S1 sticks out an ulp
    and the float rule keeps fine cell 5 = partition cell 3; the exact decision drops it."""
    s = system("x1 + 1/10", Fr(1, 40))
    p = split(s)
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    want = oracle(p, linear(Fr(1, 10)), Fr(1, 40))
    assert rows(a) == want
    assert want[1][0] == {1, 2}
    fo, _ = float_rule(s, p, cache, 1)
    assert fo == range(2, 6)                      # fine cells 2..5: partition cells 1, 2, 3
    [(claim, how)] = [c for c in cache.fine_record(0).claims(p.grid(), s.noise, s.noise_under)
                      if c[0].cell == 1]
    assert (claim.side, claim.bound, claim.strict, how) == ("hi", Fr(3, 5), False, "exact")
    assert a.info["faces_fine"]["fo_layer"]["changed"] == 2      # cells 0 (line 3/8) and 1


def test_fu_gains_a_layer_on_a_finer_line():
    """f = x + 1/4 + 2^-54 (a double), D = ±1/8. Cell 1: inf f + 1/8 = 5/8 + 2^-54, just past
    the level-1 line 5/8, and sup f − 1/8 = 5/8 + 2^-54 < 3/4: every point's noise box meets
    fine cell 5 = partition cell 3 with positive length, so Fu(1) = {3}. Rounded to doubles
    Φ_lo loses the 2^-54, the float bound lands ON 5/8 and the float rule leaves Fu(1) empty."""
    c = Fr(1, 4) + EPS
    s = system(f"x1 + {c.numerator}/{c.denominator}", Fr(1, 8))
    p = split(s)
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    want = oracle(p, linear(c), Fr(1, 8))
    assert rows(a) == want
    assert want[1][2] == {3}
    _, fu = float_rule(s, p, cache, 1)
    assert len(fu) == 0
    claims = cache.fine_record(0).claims(p.grid(), s.noise, s.noise_under)
    assert [(k.cell, k.side, k.bound, k.strict) for k, _ in claims] == [(1, "lo", Fr(1, 2),
                                                                         True)]


def test_every_cell_split_once_asks_no_fine_face():
    """A partition of one level has its faces decided on that level's grid alone: nothing is
    asked twice (and the uniform η/2 abstraction is unchanged, tests/test_refine.py)."""
    s = system("x1 + 1/10", Fr(1, 40))
    p, _ = Partition.uniform(s.grid).split(np.ones(4, dtype=bool))
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    assert all(v["faces"] == 0 for k, v in a.info["faces_fine"].items() if isinstance(v, dict))
    assert rows(a) == oracle(p, linear(Fr(1, 10)), Fr(1, 40))


# -- the z3 route: a source whose extreme is not at a corner -----------------------------------
def parabola(shift: Fr):
    """f = 2(x − 3/8)² + 91/160 + shift: on cell 1 = [1/4, 1/2] f' changes sign at 3/8, so no
    corner is the extreme (z3 decides); sup f = 3/5 + shift at both ends, inf 91/160 + shift."""
    k = Fr(91, 160) + shift
    f = f"2*(x1 - 3/8)^2 + {k.numerator}/{k.denominator}"

    def image(a, b):
        vals = [2 * (v - Fr(3, 8)) ** 2 for v in (a, b)]
        low = 0 if a <= Fr(3, 8) <= b else min(vals)
        return low + k, max(vals) + k
    return system(f, Fr(1, 40)), image


class Liar:
    """A face decider that proves every claim it is asked (a flipped decision, for mutants)."""

    def __call__(self, claims):
        return [True] * len(claims)


def test_z3_decides_a_face_on_a_finer_line():
    """sup f + 1/40 = 5/8 exactly on cell 1: z3 proves ``f ≤ 3/5`` over [1/4, 1/2] and fine cell
    5 leaves Fo(1); without a decider it stays (undecided: the float rule's answer)."""
    s, image = parabola(Fr(0))
    p = split(s)
    want = oracle(p, image, Fr(1, 40))
    z3 = z3_face_decider(s)
    cache = LevelCache(s, face_decider=z3)
    a = partition_abstraction(s, p, cache, lists=True)
    assert rows(a)[1] == want[1] and want[1][0] == {2}
    assert a.info["faces_fine"]["fo_layer"]["z3_decided"] >= 1 and z3.stats["proved"] >= 1
    claims = [c for c in cache.fine_record(0).claims(p.grid(), s.noise, s.noise_under)
              if c[0].cell == 1]
    assert [(k.side, k.bound, how) for k, how in claims] == [("hi", Fr(3, 5), "decider")]
    b = partition_abstraction(s, p, LevelCache(s), lists=True)
    assert rows(b)[1][0] == {2, 3}


def test_z3_keeps_a_layer_the_image_reaches():
    """Shifted up by 2^-40: sup f + 1/40 = 5/8 + 2^-40 lies past the line (within the window,
    so it is asked): z3 refutes the claim and fine cell 5 stays in Fo(1)."""
    s, image = parabola(Fr(1, 2 ** 40))
    p = split(s)
    z3 = z3_face_decider(s)
    a = partition_abstraction(s, p, LevelCache(s, face_decider=z3), lists=True)
    assert rows(a)[1] == oracle(p, image, Fr(1, 40))[1]
    assert 3 in rows(a)[1][0] and z3.stats["refuted"] >= 1


# -- check re-proves the decisions; flipped ones are refuted -----------------------------------
def prove(s, p, a, cache, cells):
    stats: dict = {}
    v = prove_partition_boxes(s, p, a, cache, np.asarray(cells, dtype=np.int64), 10.0,
                              inline_runner, None, stats)
    return v, stats


def with_members(rel: ListRelation, pair: int, members) -> ListRelation:
    """``rel`` with the successors of ``pair`` replaced (a mutant)."""
    succ = [rel.members(q).tolist() for q in range(rel.n_pairs)]
    succ[pair] = sorted(members)
    return ListRelation.from_lists(rel.n_cells, rel.n_inputs, succ, rel.sink.tolist())


@pytest.mark.parametrize("case", ["fo", "fu"])
def test_check_reproves_fine_decisions_and_refutes_flipped_ones(case):
    """The hand cases above: ``check``'s z3 part proves on cell 1's own box the claim each fine
    decision rests on (the record's claim: Fo's bound is the record's, Fu's the record's less
    the strict margin) and certifies the boxes. A decision flipped to the next fine line — Fo
    dropping fine cell 4, which the image does meet; Fu adding fine cell 4, which one point's
    noise box misses — is refuted, naming cell 1 and its level 0."""
    if case == "fo":
        s = system("x1 + 1/10", Fr(1, 40))
    else:
        c = Fr(1, 4) + EPS
        s = system(f"x1 + {c.numerator}/{c.denominator}", Fr(1, 8))
    p = split(s)
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    [(rec, _)] = [k for k in cache.fine_record(0).claims(p.grid(), s.noise, s.noise_under)
                  if k[0].cell == 1]
    got = cache.get(p, 0, np.array([1]))
    P_lo, P_hi = got["phi_lo"][0, 0], got["phi_hi"][0, 0]
    if case == "fo":
        direct, _ = _fo_claims(s, p, p.owner(), 1, 1, a.f_over.members(1), False, P_lo, P_hi)
        assert direct == [(0, rec.side, rec.bound)]
    else:
        direct, _ = _fu_claims(s, p, a.f_under.members(1), P_lo, P_hi)
        margin = STRICT_MARGIN * max(abs(rec.bound), Fr(1))
        assert direct == [(0, rec.side, rec.bound + margin)]     # f > b proved as f ≥ b + δ
    v, stats = prove(s, p, a, cache, [1])
    assert v.status == "holds", v.failure
    assert stats["z3"]["direct_claims"] == 1
    if case == "fo":
        a.f_over = with_members(a.f_over, 1, {1})
    else:
        a.f_under = with_members(a.f_under, 1, {2, 3})
    v, _ = prove(s, p, a, cache, [1])
    assert v.status == "fails"
    assert (v.failure["cell"], v.failure["level"]) == (1, 0)


def test_check_refutes_a_lying_decider_on_a_finer_line():
    """The abstraction rebuilt with a decider that proves every claim drops fine cell 5 from
    Fo(1) although the image reaches it by 2^-40; check's own z3 claim refutes it at cell 1,
    level 0 — the record lists the lie, so a checker knows which claim to prove."""
    s, _ = parabola(Fr(1, 2 ** 40))
    p = split(s)
    cache = LevelCache(s, face_decider=Liar())
    a = partition_abstraction(s, p, cache, lists=True)
    assert 3 not in rows(a)[1][0]
    lies = [k for k, how in cache.fine_record(0).claims(p.grid(), s.noise, s.noise_under)
            if k.cell == 1 and how == "decider"]
    assert [(k.side, k.bound) for k in lies] == [("hi", Fr(3, 5))]
    v, _ = prove(s, p, a, cache, [1])
    assert v.status == "fails" and (v.failure["cell"], v.failure["level"]) == (1, 0)
    assert "3/5" in v.failure["reason"]


def test_fine_decisions_on_van_der_pol_are_proved_by_check(monkeypatch):
    """Van der Pol, η 0.2, cells split at random twice (levels 0..2): deciding the fine faces
    only ever drops Fo layers and adds Fu cells against the float rule (never the reverse), it
    changes some pairs, and check's z3 part proves the changed pairs' boxes on their own cells."""
    s = load(EXAMPLES / "vanderpol.toml").with_eta(["0.2"])
    rng = np.random.default_rng(1)
    p = Partition.uniform(s.grid)
    for _ in range(2):
        p, _ = p.split(rng.random(p.size) < 0.3)
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    with monkeypatch.context() as m:                  # the float rule on the fine lines
        m.setattr(ff, "FaceBatch", lambda *args, **kw: None)
        b = partition_abstraction(s, p, cache, lists=True)
    changed = []
    for q in np.flatnonzero(np.repeat(a.valid, a.n_inputs)):
        fo_a, fo_b = set(a.f_over.members(q).tolist()), set(b.f_over.members(q).tolist())
        fu_a, fu_b = set(a.f_under.members(q).tolist()), set(b.f_under.members(q).tolist())
        assert fo_a <= fo_b and fu_b <= fu_a, q
        if fo_a != fo_b or fu_a != fu_b:
            changed.append(int(q))
    assert len(changed) > 100 and p.level[np.array(changed) // a.n_inputs].min() < 2
    pick = np.array(changed[:: len(changed) // 8][:8])
    v, stats = prove(s, p, a, cache, pick)
    assert v.status == "holds", v.failure
    assert stats["z3"]["direct_claims"] >= len(pick)


class Counting:
    """A face decider that answers like ``inner`` and counts the claims it is asked."""

    def __init__(self, inner):
        self.inner, self.asked = inner, 0

    def __call__(self, claims):
        self.asked += len(claims)
        return self.inner(claims)


def test_a_fine_claim_is_asked_of_the_decider_once():
    """The fine boxes are rebuilt for every partition (every round); a claim the decider has
    answered is not asked again, and gets the same answer."""
    s, image = parabola(Fr(0))
    p = split(s)
    dec = Counting(z3_face_decider(s))
    cache = LevelCache(s, face_decider=dec)
    first = rows(partition_abstraction(s, p, cache, lists=True))
    asked = dec.asked
    assert asked >= 1
    again = rows(partition_abstraction(s, p, cache, lists=True))
    assert dec.asked == asked and again == first and again[1] == oracle(p, image, Fr(1, 40))[1]
    # the record is this partition's: the remembered proof is listed again, once
    claims = [(k.cell, k.side, k.bound, how)
              for k, how in cache.fine_record(0).claims(p.grid(), s.noise, s.noise_under)]
    assert claims.count((1, "hi", Fr(3, 5), "decider")) == 1


def test_a_fine_face_across_the_wrap_of_a_periodic_dimension():
    """x1 periodic on [0, 1), f = x + 1/10, D = ±1/40, cells 0 and 1 split (partition cells
    0..3 the level-1 cells [0, 1/8] … [3/8, 1/2], then the level-0 cells 2, 3 as 4, 5). Cell 3 =
    [3/4, 1]: S1 = [33/40, 9/8] wraps onto [0, 1/8], its top ON the level-1 line 1/8 (1 + 1/8
    unwrapped): Fo(5) = {5, 0} and no φ on a circle; the float rule keeps level-1 cell [1/8, 1/4]."""
    s = make_system(region=([0], [1]), eta=Fr(1, 4), inputs=[[]], noise=([-Fr(1, 40)],
                    [Fr(1, 40)]), target=([0], [1]), dynamics=["x1 + 1/10"], periodic=[0])
    p = Partition.uniform(s.grid).split(np.array([True, True, False, False]))[0]
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    boxes = [tuple(v[0] for v in p.box(c)) for c in range(p.size)]
    for x, (lo, hi) in enumerate(boxes):       # the exact image, overlaps taken modulo 1
        s1 = (lo + Fr(1, 10) - Fr(1, 40), hi + Fr(1, 10) + Fr(1, 40))
        fo = {j for j, (c, e) in enumerate(boxes) for t in (-1, 0, 1)
              if min(e + t, s1[1]) > max(c + t, s1[0])}
        assert set(a.f_over.members(x).tolist()) == fo and not a.f_over.sink[x], x
    assert set(a.f_over.members(5).tolist()) == {0, 5}
    fo_float, _ = float_rule(s, p, cache, 3)     # level-0 id 3 is partition cell 5
    assert len(fo_float) == 4 and fo_float[-1] == 9  # fine 6, 7 and (wrapped) 8 ≡ 0, 9 ≡ 1
