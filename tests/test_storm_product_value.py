"""Step two on the product (SPEC §9 with §11) checked by Storm and by ``satsynth check``
(issue 22: "the lower bound on P(spec) per product state"; docs/checking.md): the interval MDP
on the product states, with reading states where nature picks the resolution
(:func:`~satsynth.synthesis.explicit_product.interval_mdp_product`), exported and read back by
stormpy; a robot-reach-avoid run with ``--probability`` certified by both; V + 10⁻³ on the
product state where Storm's upper reference is tightest, V > 0 on a state of L̄_product and a
raised bound from the start refused by both, naming the state."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from satsynth.formats import manifest

from support import probability_mutant as _mutant
from support import EXAMPLES, run_cli, storm_models, tightest_product_v_state

stormpy = pytest.importorskip("stormpy")
from satsynth.verify import storm  # noqa: E402

SPEC = EXAMPLES / "robot-reach-avoid.toml"
UPPER = "V ≤ δ-upper (p_lo = 0 raised to δ = 1e-09, the run's controller)"
START = "V from the start ≤ δ-upper of every first state (x, δ(q_init, v))"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("product-value") / "ra"
    from satsynth.cli import main
    assert main(["run", str(SPEC), "--eta", "0.1", "--probability", "--out", str(d),
                 "-q"]) == 0
    r = manifest.open_run(d)
    return d, r.probability(), r.product_sets()


def _models(d):
    """The run's Storm models, as ``check --storm`` builds them."""
    return storm_models(d, SPEC)




def _both(capsys, m, refused=True):
    """(check's JSON, check --storm's JSON) of run ``m``; both exit 1 if ``refused``, else 0."""
    rc, out, err = run_cli(capsys, ["check", str(SPEC), "--run", str(m), "--no-z3", "--json",
                                    "-q", "--checkpoint", str(m.parent / f"{m.name}.jsonl")])
    assert out.startswith("{"), err
    own = json.loads(out)
    assert rc == int(refused), out
    rc, out, err = run_cli(capsys, ["check", str(SPEC), "--run", str(m), "--storm", "--json"])
    st = json.loads(out)
    assert rc == int(refused), out
    return own, st


def _fails(own, st):
    mine = {c["condition"]: c["failure"] for c in own["conditions"] if c["status"] == "fails"}
    theirs = {p["property"]: p for p in st["properties"] if p["failing"]}
    return mine, theirs


def test_the_run_is_certified_by_both(run, capsys):
    d, p, ps = run
    own, st = _both(capsys, d, refused=False)
    rows = {c["condition"]: c for c in own["conditions"]}
    n = int(((p.v_product > 0) & ~ps["w_under_product"]).sum())
    assert n > 50
    assert all(rows[c]["status"] == "holds" for c in ("V domain", "V step", "V reach",
                                                       "V start"))
    assert rows["V step"]["detail"].startswith(f"{n} state(s)")
    props = {x["property"]: x for x in st["properties"]}
    assert props[UPPER]["states"] == n and props[START]["failing"] == 0


def _tightest(d, p):
    """The product state (q, x) with V > 0 where Storm's controlled δ-upper is closest to V."""
    q, x, gap = tightest_product_v_state(d, SPEC, p)
    assert gap < 1e-4
    return q, x


def test_a_raised_product_v_is_refused_by_both(run, tmp_path, capsys):
    d, p, ps = run
    q, x = _tightest(d, p)
    vp = p.v_product.copy()
    vp[q, x] += 1e-3
    mine, theirs = _fails(*_both(capsys, _mutant(d, tmp_path, "raised",
                                                 replace(p, v_product=vp))))
    assert set(mine) == {"V step"}, mine
    assert (mine["V step"]["cell"], mine["V step"]["automaton_state"]) == (x, q)
    assert list(theirs) == [UPPER] and theirs[UPPER]["failing_cells"] == [x]
    assert theirs[UPPER]["first"][0]["q"] == q


def test_v_on_a_losing_product_state_is_refused_by_both(run, tmp_path, capsys):
    """V = 0.3 on a state of L̄_product (V = 0 there by SPEC §9: no path reaches W̲), with an
    input."""
    d, p, ps = run
    rm = _models(d)
    lq, lx = np.nonzero(ps["l_over_product"] & np.asarray(rm.abstraction.valid)[None, :])
    q, x = int(lq[0]), int(lx[0])
    vp, tp = p.v_product.copy(), p.table_product.copy()
    vp[q, x], tp[q, x] = 0.3, 0
    mine, theirs = _fails(*_both(capsys, _mutant(d, tmp_path, "losing",
                                                 replace(p, v_product=vp, table_product=tp))))
    assert {k: (f["cell"], f["automaton_state"]) for k, f in mine.items()} == \
        {"V step": (x, q), "V reach": (x, q)}, mine
    assert list(theirs) == [UPPER] and theirs[UPPER]["failing_cells"] == [x]


def test_a_raised_bound_from_the_start_is_refused_by_both(run, tmp_path, capsys):
    """The cell-level bound v_lower of a cell with two first states (its label straddles a
    proposition) raised between their values: above the lower one, which it must not exceed
    (the file's reader accepts it: it is below the higher one)."""
    d, p, ps = run
    from satsynth.synthesis.explicit_product import first_states
    rm = _models(d)
    first = first_states(rm.automaton, rm.masks)
    worst = np.where(first, p.v_product, np.inf).min(axis=0)
    best = np.where(first, p.v_product, -np.inf).max(axis=0)
    cand = np.flatnonzero((first.sum(axis=0) > 1) & (best - worst > 1e-3))
    assert len(cand)
    x = int(cand[0])
    v = p.v_lower.copy()
    v[x] = (worst[x] + best[x]) / 2
    mine, theirs = _fails(*_both(capsys, _mutant(d, tmp_path, "start",
                                                 replace(p, v_lower=v))))
    assert set(mine) == {"V start"} and mine["V start"]["cell"] == x, mine
    assert list(theirs) == [START] and theirs[START]["failing_cells"] == [x]


def test_imdp_export_of_a_product_run(run, tmp_path, capsys):
    """The δ reference on the product, written as DRN: stormpy reads it with the same numbers,
    and its robust value bounds the run's V on every product state from above."""
    d, p, ps = run
    out = tmp_path / "ra.drn"
    rc, text, err = run_cli(capsys, ["export", str(SPEC), "--run", str(d), "--what", "imdp",
                                     "--reference", "delta", "-o", str(out)])
    assert rc == 0, err
    m = stormpy.build_model_from_drn[stormpy.Interval](str(out))
    ours = _models(d).interval_mdp("delta")
    assert (m.nr_states, m.nr_choices, m.nr_transitions) == \
        (ours.n_states, ours.n_choices, ours.n_transitions)
    assert ours.info["reading_states"] > 0
    res = stormpy.model_checking(m, stormpy.parse_properties('Pmax=? [F "goal"]')[0],
                                 only_initial_states=False,
                                 uncertainty_resolution_mode=stormpy.UncertaintyResolutionMode.
                                 ROBUST)
    side = json.loads(out.with_suffix(".json").read_text())
    prod = [(i, s) for i, s in enumerate(side["states"]) if s.get("kind") == "product"]
    assert len(prod) == side["product_states"]
    for i, s in prod:
        assert p.v_product[s["q"], s["cell"]] <= res.get_value(i) + 1e-6, s
    assert "reading" in out.read_text().split("@model")[0]
