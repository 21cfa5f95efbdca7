"""Step two on a refined *product* run (issue 21 item 4 with SPEC §9 and §11; docs/method.md,
"Step two on a refined product run"): ``run SPEC --refine K --probability`` for a spec with
``[spec]``, its V per (partition cell, q) and the bound from the start, checked by ``check``
(V domain, V step, V reach, V start on the rebuilt partition's interval MDP) and by ``check
--storm``, exported by ``export --what imdp|closed-loop``, and used by ``simulate``.

The exact answers: splitting every cell once is the uniform η/2 run (on a spec without removed
cells: removed cells are never split, and a whole removed base cell is one successor whose
mass is bounded as one, which the η/2 grid bounds as the sum over its fine cells), and a
refinement that splits nothing is the uniform run, array for array."""
from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from satsynth.formats import manifest

from support import probability_mutant as _mutant
from support import (EXAMPLES, one_error, run_cli, storm_models,
                     tightest_product_v_state)

SPEC = EXAMPLES / "robot-reach-avoid.toml"
UPPER = "V ≤ δ-upper (p_lo = 0 raised to δ = 1e-09, the run's controller)"


def _open_field(tmp):
    """robot-reach-avoid without its obstacle (no removed cell), beside a copy of its
    automaton."""
    text = SPEC.read_text()
    start = text.index("[[obstacles]]")
    end = text.index("[inputs]")
    spec = tmp / "ra-open.toml"
    spec.write_text(text[:start] + text[end:])
    shutil.copy(EXAMPLES / "robot-reach-avoid.hoa", tmp / "robot-reach-avoid.hoa")
    return spec


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Runs with --probability: the open field at η 0.2 with every cell split once (a band
    wider than the region) and uniform at η 0.1; robot-reach-avoid refined once (the default
    band: levels 0 and 1), every cell split once at η 0.2, and at η 0.1 refined by 0 rounds
    and uniform."""
    from satsynth.cli.main import main
    base = tmp_path_factory.mktemp("refined-product-value")
    open_spec = _open_field(base)
    out = {"open_spec": open_spec}
    for key, spec, extra in (
            ("open_all", open_spec, ["--eta", "0.2", "--refine", "1", "--refine-band", "1000"]),
            ("open_u01", open_spec, ["--eta", "0.1"]),
            ("mixed", SPEC, ["--eta", "0.2", "--refine", "1"]),
            ("none", SPEC, ["--eta", "0.1", "--refine", "0"]),
            ("all", SPEC, ["--eta", "0.2", "--refine", "1", "--refine-band", "1000"]),
            ("u01", SPEC, ["--eta", "0.1"])):
        out[key] = base / key
        assert main(["run", str(spec), *extra, "--probability", "--out", str(out[key]),
                     "-q"]) == 0
    return out


def _probability(d, refined=True):
    run = manifest.open_run(d, refined=refined)
    return run, run.probability()


def test_every_cell_split_once_is_the_uniform_half_run(runs):
    """V per (cell, q), the bound from the start and both step-two tables, fine cell for fine
    cell, exactly (the open field: no removed cell)."""
    ref, pr = _probability(runs["open_all"])
    _, pu = _probability(runs["open_u01"], refined=False)
    p = ref.partition()
    assert set(p.counts()) == {1} and p.size == 400
    own = p.owner()
    assert np.array_equal(pr.v_product[:, own], pu.v_product)
    assert np.array_equal(pr.table_product[:, own], pu.table_product)
    assert np.array_equal(p.to_fine(pr.v_lower), pu.v_lower)
    assert np.array_equal(p.to_fine(pr.table), pu.table)
    assert int(((pu.v_product > 0) & (pu.v_product < 1)).sum()) > 50   # not all 0 and 1


def test_with_removed_cells_the_refined_bound_is_at_least_the_uniform_one(runs):
    """robot-reach-avoid keeps its obstacle's six base cells whole: from a cell beside it the
    adversary may put at most 0.5 on the one removed cell [0.6, 0.8] × [0.6, 0.8], where the
    η/2 grid sums 0.278 + 0.25 over two of its fine cells. So V is never lower, the inputs are
    the same, and V is higher at the fine cell (4, 5), for every q (each state of the
    automaton there has the same successors' values)."""
    ref, pr = _probability(runs["all"])
    _, pu = _probability(runs["u01"], refined=False)
    p = ref.partition()
    own = p.owner()
    vr = pr.v_product[:, own]
    assert (vr >= pu.v_product).all()
    assert np.array_equal(pr.table_product[:, own], pu.table_product)
    x = int(p.grid().flat(np.array([[4, 5]]))[0])
    assert (vr[:2, x] > pu.v_product[:2, x] + 0.006).all()
    assert round(float(vr[0, x]), 6) == 0.3125 and round(float(pu.v_product[0, x]), 6) == 0.305556


def test_no_split_is_the_uniform_product_run(runs, capsys):
    """Array for array; and ``check`` certifies it on the partition's own bounds (the
    unsplit partition rebuilt as lists, ``partition_bounds``), which the value iteration did
    not use (it ran on the uniform abstraction's)."""
    run, pn = _probability(runs["none"])
    _, pu = _probability(runs["u01"], refined=False)
    assert run.partition().depth == 0
    for k in ("v_product", "table_product", "v_lower", "table"):
        assert np.array_equal(getattr(pn, k), getattr(pu, k)), k
    assert int(((pn.v_product > 0) & (pn.v_product < 1)).sum()) == 124
    rows = _check(capsys, runs["none"], 0)
    assert all(rows[c]["status"] == "holds" for c in ("V domain", "V step", "V reach",
                                                       "V start"))


def _check(capsys, d, rc_expected):
    rc, out, err = run_cli(capsys, ["check", str(SPEC), "--run", str(d), "--no-z3", "--json",
                                    "-q", "--checkpoint", str(d.parent / f"{d.name}.jsonl")])
    assert out.startswith("{"), err
    assert rc == rc_expected, out
    return {c["condition"]: c for c in json.loads(out)["conditions"]}


def _storm(capsys, d, rc_expected):
    rc, out, err = run_cli(capsys, ["check", str(SPEC), "--run", str(d), "--storm", "--json"])
    assert out.startswith("{"), err
    assert rc == rc_expected, out
    return {p["property"]: p for p in json.loads(out)["properties"] if p["failing"]}




def test_check_certifies_the_refined_product_v(runs, capsys):
    run, p = _probability(runs["mixed"])
    assert set(run.partition().counts()) == {0, 1}
    n = int(((p.v_product > 0) & ~run.product_sets()["w_under_product"]).sum())
    assert n > 50
    rows = _check(capsys, runs["mixed"], 0)
    for cond in ("V domain", "V step", "V reach", "V start"):
        assert rows[cond]["status"] == "holds" and rows[cond]["failing"] == 0, rows[cond]
    assert rows["V step"]["detail"].startswith(f"{n} state(s)")


def test_check_storm_certifies_the_refined_product_v(runs, capsys):
    pytest.importorskip("stormpy")
    assert _storm(capsys, runs["mixed"], 0) == {}


def test_a_raised_v_is_refused_at_its_cell_and_q(runs, tmp_path, capsys):
    """V + 10⁻³ at the product state where Storm's upper reference of the run's controller is
    within 10⁻⁴ of V: ``check`` refuses ``V step`` there alone, Storm its δ-upper property
    there alone."""
    pytest.importorskip("stormpy")
    _, p = _probability(runs["mixed"])
    q, x, gap = tightest_product_v_state(runs["mixed"], SPEC, p)
    assert gap < 1e-4
    vp = p.v_product.copy()
    vp[q, x] += 1e-3
    m = _mutant(runs["mixed"], tmp_path, "raised", replace(p, v_product=vp))
    bad = {k: r for k, r in _check(capsys, m, 1).items() if r["status"] == "fails"}
    assert set(bad) == {"V step"} and bad["V step"]["failing"] == 1, bad
    f = bad["V step"]["failure"]
    assert (f["cell"], f["automaton_state"]) == (x, q) and "level" in f
    theirs = _storm(capsys, m, 1)
    assert list(theirs) == [UPPER] and theirs[UPPER]["failing_cells"] == [x]
    assert theirs[UPPER]["first"][0]["q"] == q


def test_v_outside_is_refused_at_its_cell_and_q(runs, tmp_path, capsys):
    """V = 0.3 with an input on a state of L̄_product (no path reaches W̲_product)."""
    run, p = _probability(runs["mixed"])
    lp = run.product_sets()["l_over_product"]
    valid = storm_models(runs["mixed"], SPEC).abstraction.valid
    lq, lx = np.nonzero(lp & np.asarray(valid, bool)[None, :] & (p.v_product == 0))
    q, x = int(lq[0]), int(lx[0])
    vp, tp = p.v_product.copy(), p.table_product.copy()
    vp[q, x], tp[q, x] = 0.3, 0
    m = _mutant(runs["mixed"], tmp_path, "outside", replace(p, v_product=vp, table_product=tp))
    bad = {k: (r["failure"]["cell"], r["failure"]["automaton_state"])
           for k, r in _check(capsys, m, 1).items() if r["status"] == "fails"}
    assert bad == {"V step": (x, q), "V reach": (x, q)}, bad
    pytest.importorskip("stormpy")
    theirs = _storm(capsys, m, 1)
    assert list(theirs) == [UPPER] and theirs[UPPER]["failing_cells"] == [x]


@pytest.mark.parametrize("what", ["imdp", "closed-loop"])
def test_export_of_a_refined_product_run(runs, tmp_path, capsys, what):
    """The models ``check --storm`` builds, written as DRN and read back by stormpy with the
    same sizes; the δ reference's robust value bounds V from above on every product state."""
    stormpy = pytest.importorskip("stormpy")
    d = runs["mixed"]
    out = tmp_path / f"{what}.drn"
    extra = ["--reference", "delta"] if what == "imdp" else []
    rc, _, err = run_cli(capsys, ["export", str(SPEC), "--run", str(d), "--what", what, *extra,
                                  "-o", str(out)])
    assert rc == 0, err
    rm = storm_models(d, SPEC)
    ours = rm.interval_mdp("delta") if what == "imdp" else rm.closed_loop()
    m = (stormpy.build_model_from_drn[stormpy.Interval] if what == "imdp" else
         stormpy.build_model_from_drn)(str(out))
    assert (m.nr_states, m.nr_choices, m.nr_transitions) == \
        (ours.n_states, ours.n_choices, ours.n_transitions)
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["product_states"] == ours.info["product_states"]
    if what == "imdp":
        res = stormpy.model_checking(m, stormpy.parse_properties('Pmax=? [F "goal"]')[0],
                                     only_initial_states=False,
                                     uncertainty_resolution_mode=stormpy.
                                     UncertaintyResolutionMode.ROBUST)
        _, p = _probability(d)
        prod = [(i, s) for i, s in enumerate(side["states"]) if s.get("kind") == "product"]
        assert len(prod) == side["product_states"] > 50
        for i, s in prod:
            assert p.v_product[s["q"], s["cell"]] <= res.get_value(i) + 1e-9, s


def test_simulate_uses_step_two_input_on_its_partition_cell(runs, capsys):
    """From the corner (0.05, 1.93) — outside W̲, its first state (x, q) with 0 < V < 1 — the
    controller with memory takes step two's input of x's row (on the finest grid, each fine
    cell its partition cell's): the trajectory has an input, and leaves the corner."""
    run, p = _probability(runs["mixed"])
    part = run.partition()
    x = int(part.locate(np.array([[0.05, 1.93]]))[0])
    assert not run.sets()["w_under"][x] and 0 < p.v_lower[x] < 1
    rc, out, err = run_cli(capsys, ["simulate", str(SPEC), "--run", str(runs["mixed"]),
                                    "--x0", "0.05,1.93", "--steps", "30", "--seed", "1",
                                    "--json"])
    assert rc == 0, err
    t = json.loads(out)["trajectories"][0]
    assert t["status"] != "no-input" and t["steps"] > 0, t


def test_step_two_options_of_a_refined_product_run_are_checked_first(tmp_path, capsys):
    rc, _, err = run_cli(capsys, ["run", str(SPEC), "--eta", "0.2", "--refine", "1",
                                  "--probability", "--tolerance", "2", "--out",
                                  str(tmp_path / "r")])
    one_error(rc, err, "--tolerance", "(0, 1)")
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("key", ["mixed", "robot"])
def test_simulate_probability_reads_a_refined_run(runs, tmp_path, capsys, key):
    """``simulate --probability`` (refused on refined runs before) sees the run on its finest
    grid: every start's bound is V of its partition cell — on the product, V of the start's own
    first state, one of the cell's ``V(J, q)`` and at least the bound from the start — and the
    frequencies stay above V − 3σ."""
    if key == "robot":     # a Büchi run (SPEC §9 per partition cell)
        spec, d = EXAMPLES / "robot.toml", tmp_path / "robot"
        rc, _, err = run_cli(capsys, ["run", str(spec), "--eta", "0.2", "--refine", "1",
                                      "--probability", "--out", str(d), "-q"])
        assert rc == 0, err
    else:
        spec, d = SPEC, runs[key]
    out = tmp_path / "freq.npz"
    rc, text, err = run_cli(capsys, ["simulate", str(spec), "--run", str(d), "--probability",
                                     "--states", "25", "--runs", "60", "--horizon", "200",
                                     "--seed", "2", "--out", str(out)])
    assert rc == 0, err
    assert "25 start states x 60 runs" in text
    run, p = _probability(d)
    got = np.load(out)
    cells = run.partition().locate(got["x0"])
    v = got["v"]
    assert (v >= p.v_lower[cells]).all() and (v > 0).all()
    if p.v_product is None:
        assert np.array_equal(v, p.v_lower[cells])
    else:
        assert all(float(v[k]) in p.v_product[:, c].tolist() for k, c in enumerate(cells))
    freq = got["hits"] / got["runs"]
    assert (freq >= v - 3 * np.sqrt(v * (1 - v) / got["runs"]) - 1e-12).mean() > 0.9


def test_the_probability_file_is_version_two_with_product_arrays(runs):
    """probability.npz of a refined product run: version 2 (its cells the partition's), the
    product arrays ``(|Q|, partition cells)``; a reader of version 1 refuses it, and the
    uniform run's file is still version 1 and read."""
    from satsynth.formats.npz import npz_meta, open_npz
    run, p = _probability(runs["mixed"])
    arch = open_npz(run.open("probability.npz"), "probability.npz")
    meta = npz_meta(arch, "satsynth-probability", "probability.npz", newest=2)
    assert meta["version"] == 2 and meta["automaton_states"] == 3
    assert meta["partition"]["cells"] == run.partition().size
    assert p.v_product.shape == p.table_product.shape == (3, run.partition().size)
    with pytest.raises(Exception, match="newer than 1"):
        npz_meta(arch, "satsynth-probability", "probability.npz")
    uni = manifest.open_run(runs["u01"])
    old = npz_meta(open_npz(uni.open("probability.npz"), "p"), "satsynth-probability", "p")
    assert old["version"] == 1 and uni.probability().v_product.shape == (3, 400)


def test_the_summary_gives_step_two_volumes_of_the_partition_cells(runs):
    """summary.json's step-two volumes of a refined run are volumes (they were cell counts:
    the partition abstraction has no grid, so its cell volume was 1): every cell split once
    gives the uniform η/2 run's."""
    ref = manifest.open_run(runs["open_all"], refined=True).summary()["probability"]
    uni = manifest.open_run(runs["open_u01"]).summary()["probability"]
    assert 0.1 < uni["volume_v_positive"] < 1     # 0.01 per cell: not a count
    for k in ("volume_v_ge_0.5", "volume_v_ge_0.9", "volume_v_positive"):
        assert ref[k] == pytest.approx(uni[k], rel=1e-12, abs=1e-15), k
