"""The controller with memory on the system and step two on the product (issue 18 items 6 and 8;
SPEC §11 "Controller", §9): point labels exactly, q tracked by ``simulate`` (its table and
``--json``), ``plot --q K`` by content, ``run --probability`` on a product spec (its bound per
product state, from the start per cell, ``probability.npz``'s product arrays and their
readers), ``GF b`` with b = the target giving today's Büchi bound exactly, and a finite
product example checked by hand."""
from __future__ import annotations

import json
import re
from fractions import Fraction

import numpy as np
import pytest

from satsynth import cli
from satsynth.abstraction.finite import load
from satsynth.errors import SpecError
from satsynth.formats import manifest
from satsynth.formats.run_dir import load_run
from satsynth.model.geometry import Geometry
from satsynth.plot import figure as F, parse_view
from satsynth.synthesis import pipeline
from satsynth.synthesis.memory_controller import (MemoryController, PointLabels,
                                                  last_half_priority, simulate_memory)

from support import EXAMPLES, one_error, reseal, run_cli

ETA = ["--eta", "0.1"]


@pytest.fixture(scope="module")
def reach_avoid(tmp_path_factory):
    """robot-reach-avoid (F b ∧ G ¬c) at η = 0.1 with step two: (spec path, run dir)."""
    d = tmp_path_factory.mktemp("ra")
    spec = str(EXAMPLES / "robot-reach-avoid.toml")
    assert cli.main(["-q", "run", spec, *ETA, "--probability", "--out", str(d / "run")]) == 0
    return spec, d / "run"


# -- L(s) of a point, exactly --------------------------------------------------------------
def test_point_labels_are_exact_on_closed_boxes():
    """The box [0, 2/5] × [0, 1] (2/5 as written: ``0.4``); the double 0.4 is above 2/5, so it
    is outside; the double just below is inside; the closed edges hold."""
    lab = PointLabels(("p",), {"p": [((Fraction(0), Fraction(0)), (Fraction(2, 5), Fraction(1)))]})
    assert Fraction(0.4) > Fraction(2, 5)
    pts = np.array([[0.4, 0.5], [np.nextafter(0.4, 0), 0.5], [0.0, 0.0], [0.0, 1.0],
                    [-1e-300, 0.5], [0.2, np.nan]])
    assert lab.valuation(pts).tolist() == [0, 1, 1, 1, 0, 0]
    for s in pts[:5]:     # against Fraction(float) directly
        inside = all(Fraction(0) <= Fraction(float(c)) <= b
                     for c, b in zip(s, (Fraction(2, 5), Fraction(1))))
        assert lab.valuation(s[None])[0] == int(inside)


def test_one_closed_loop_with_and_without_memory():
    """The loop with memory is the memoryless one plus the q hook (issue 18 duplicate D1): a
    memory that never moves and asks the memoryless controller gives the same trajectories,
    inputs and statuses for the same seed, and q is its constant while a trajectory lives."""
    from support import load_example
    from satsynth.synthesis.controller import closed_loop, simulate
    s = load_example("robot", [0.25])
    c = pipeline.run(s, extras=False).controller

    class Still:
        def start(self, states):
            return np.full(len(states), 2, dtype=np.int64)

        def advance(self, q, states):
            return q

        def input_index(self, states, q):
            return c.input_index(np.nan_to_num(states, nan=np.inf))
    x0 = np.random.default_rng(4).uniform(0, 2, size=(25, 2))
    states, used, status = simulate(s, c, x0, 40, seed=5)
    m_states, m_used, m_status, qs = closed_loop(s, None, x0, 40, seed=5, memory=Still())
    np.testing.assert_array_equal(states, m_states)
    np.testing.assert_array_equal(used, m_used)
    assert list(status) == list(m_status) and {"ok", "no-input"} & set(status)
    alive = ~np.isnan(m_states).any(axis=2)
    assert (qs[alive] == 2).all() and (qs[~alive] == -1).all()


def test_memory_controller_follows_the_automaton(reach_avoid):
    """Along simulated trajectories: q_0 = δ(q_init, L(s_0)), q_{k+1} = δ(q_k, L(s_{k+1})) with
    L recomputed from Fraction(float) of every point, and the input at step k is
    input_product[q_k, Q(s_k)] (step two's outside W̲)."""
    spec, run = reach_avoid
    r = load_run(run, spec=spec)
    s = r.system
    aut = r.automaton
    boxes = s.omega.label_map()
    mc = r.memory_controller()       # loadable from the run: input_product, the automaton
    assert isinstance(mc, MemoryController) and mc.reach_product is not None
    with pytest.raises(SpecError, match="labels"):
        load_run(run).memory_controller()          # no spec: no label boxes
    rng = np.random.default_rng(1)
    x0 = rng.uniform(0, 2, size=(30, 2))
    states, used, status, qs = simulate_memory(s, mc, x0, 60, seed=3)

    def exact_v(pt):
        v = 0
        for k, p in enumerate(aut.aps):
            if any(all(Fraction(lo[d]) <= Fraction(float(pt[d])) <= Fraction(hi[d])
                       for d in range(2)) for lo, hi in boxes[p]):
                v |= 1 << k
        return v

    delta = np.asarray(aut.delta)
    ip, rp = r.controller.input_product, r.probability.table_product
    checked = 0
    for k in range(len(x0)):
        q = int(delta[aut.init, exact_v(states[0, k])])
        for t in range(60):
            if np.isnan(states[t, k, 0]):
                break
            assert qs[t, k] == q
            if t < 60 and used[t, k] >= 0:
                c = int(s.grid.cell_of(states[t, k][None])[0])
                want = ip[q, c] if ip[q, c] >= 0 else rp[q, c]
                assert used[t, k] == want
                checked += 1
            if t + 1 <= 60 and not np.isnan(states[t + 1, k, 0]):
                q = int(delta[q, exact_v(states[t + 1, k])])
    assert checked > 300
    top, even = last_half_priority(aut, qs)
    assert top.shape == (30,) and (even == (top % 2 == 0)).all()


def test_simulate_reports_priorities(reach_avoid, capsys):
    spec, run = reach_avoid
    rc, out, _ = run_cli(capsys, ["simulate", spec, "--run", str(run), "--samples", "6",
                                  "--steps", "80", "--json"])
    assert rc == 0
    doc = json.loads(out)
    assert doc["product"] and doc["priorities"] == [1, 2, 1]
    for t in doc["trajectories"]:
        assert {"q0", "q_end", "max_priority_last_half", "max_priority_even"} <= set(t)
        # started in W̲ from the start: the run reaches b and stays clear of c (priority 2)
        assert t["status"] == "ok" and t["max_priority_last_half"] == 2
        assert t["max_priority_even"] and t["share_in_w_under"] == 1.0
    rc, out, _ = run_cli(capsys, ["simulate", spec, "--run", str(run), "--samples", "3",
                                  "--steps", "40"])
    assert rc == 0 and "max priority (last half)" in out and "q start→end" in out
    assert "yes" in out
    # a Büchi run's table is unchanged (no automaton columns)
    rc, out, _ = run_cli(capsys, ["simulate", str(EXAMPLES / "robot.toml"), *ETA,
                                  "--samples", "2", "--steps", "10"])
    assert rc == 0 and "max priority" not in out
    with pytest.raises(SpecError, match="not a product run"):
        pipeline.run(load(EXAMPLES / "robot.toml").with_eta(("0.1", "0.1")),
                     extras=False).memory_controller()


# -- plot --q K ------------------------------------------------------------------------------
def _captured_plot(monkeypatch, capsys, argv):
    """Run ``satsynth plot ARGV`` and return the keyword arguments its figure was drawn with."""
    from satsynth.cli import simulate as sim
    seen = {}
    real = sim.write_figure

    def spy(path, kind, geo, view, **kw):
        seen.update(kw, kind=kind, geo=geo, view=view)
        return real(path, kind, geo, view, **kw)

    monkeypatch.setattr(sim, "write_figure", spy)
    rc, out, err = run_cli(capsys, argv)
    assert rc == 0, err
    return seen


def test_plot_q_draws_one_automaton_state(reach_avoid, tmp_path, monkeypatch, capsys):
    """--q K: the figure's W̲/W̄ are row K of the product sets, its controller row K of
    input_product, and the image shows them; by default the cell-level sets."""
    from test_plot import render
    spec, run = reach_avoid
    r = load_run(run)
    ps = r.product_sets
    s = load(spec).with_eta(("0.1", "0.1"))
    geo = Geometry.of_system(s)
    for q in (0, 2):
        kw = _captured_plot(monkeypatch, capsys, ["plot", spec, "--run", str(run), "--q", str(q),
                                                  "--trajectories", "0",
                                                  "-o", str(tmp_path / f"q{q}.png")])
        assert np.array_equal(kw["sets"]["w_under"], ps["w_under_product"][q])
        assert np.array_equal(kw["sets"]["w_over"], ps["w_over_product"][q])
        assert f"automaton state {q} ({r.automaton.names[q]}" in kw["backend"]
        _, ax, _ = render("sets", geo, parse_view(geo), sets=kw["sets"], backend=kw["backend"])
        img = ax.images[0].get_array()
        wu = s.grid.to_grid(ps["w_under_product"][q]).T
        band = s.grid.to_grid(ps["w_over_product"][q] & ~ps["w_under_product"][q]).T
        assert np.allclose(img[wu], F.W_UNDER) and np.allclose(img[band], F.W_BAND)
        assert f"automaton state {q}" in ax.get_title()
        kw = _captured_plot(monkeypatch, capsys, ["plot", spec, "--run", str(run), "--q", str(q),
                                                  "--controller", "--trajectories", "0",
                                                  "-o", str(tmp_path / f"c{q}.png")])
        assert np.array_equal(kw["controller"].table, r.controller.input_product[q])
        assert np.array_equal(kw["controller"].reach_table, r.probability.table_product[q])
        kw = _captured_plot(monkeypatch, capsys, ["plot", spec, "--run", str(run), "--q", str(q),
                                                  "--probability", "--trajectories", "0",
                                                  "-o", str(tmp_path / f"p{q}.png")])
        assert np.array_equal(kw["probability"], r.probability.v_product[q])
    assert not ps["w_under_product"][2].any() and ps["w_under_product"][0].any()  # the sink
    kw = _captured_plot(monkeypatch, capsys, ["plot", spec, "--run", str(run),
                                              "-o", str(tmp_path / "cells.png")])
    assert np.array_equal(kw["sets"]["w_under"], r.sets["w_under"])
    assert "winning from the automaton's start" in kw["backend"]
    assert kw["states"] is not None      # a trajectory under the controller with memory


@pytest.mark.parametrize("argv,words", [
    (["robot-reach-avoid.toml", "--q", "3"], ["--q", "state 3", "0..2"]),
    (["robot-reach-avoid.toml", "--q", "-1"], ["--q", "0..2"]),
    (["robot.toml", "--q", "0"], ["--q", "not a product run"]),
])
def test_plot_q_bad_input(argv, words, tmp_path, capsys):
    rc, out, err = run_cli(capsys, ["plot", str(EXAMPLES / argv[0]), *ETA, *argv[1:],
                                    "-o", str(tmp_path / "x.png")])
    one_error(rc, err, *words)
    assert not (tmp_path / "x.png").exists()


# -- step two on the product -----------------------------------------------------------------
def _gf_target(tmp_path, name):
    """examples/NAME.toml with its [target] box as the label b and ``GF b`` as the spec."""
    text = (EXAMPLES / f"{name}.toml").read_text()
    m = re.search(r"\[target\]\n(lo = \[[^\]]*\])\n(hi = \[[^\]]*\])\n", text)
    assert m, name
    text = text.replace(m.group(0), "")
    text = text.replace("[dynamics]", f"[labels]\nb = {{ {m.group(1)}, {m.group(2)} }}\n\n"
                        '[spec]\nltl = "GF b"\n\n[dynamics]')
    p = tmp_path / f"{name}-gf.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name,eta", [("robot", "0.1"), ("spiral", "0.1"), ("spiral-gauss", "0.1")])
def test_gf_target_bound_equals_the_buchi_bound(name, eta, tmp_path):
    """GF b with b = the target: W̲ is eq. 4's, and the product bound is today's Büchi bound,
    cell by cell and bit for bit (both product rows equal it, and so do the inputs)."""
    e = (eta, eta)
    buchi = pipeline.run(load(EXAMPLES / f"{name}.toml").with_eta(e), probability=True,
                         extras=False)
    prod = pipeline.run(load(_gf_target(tmp_path, name)).with_eta(e), probability=True)
    assert np.array_equal(buchi.sets["w_under"], prod.sets["w_under"])
    vb, vp = buchi.probability.v_lower, prod.probability.v_lower
    assert ((vb > 0) & (vb < 1)).sum() >= 4
    assert np.array_equal(vb, vp)
    for q in range(2):
        assert np.array_equal(prod.probability.v_product[q], vb)
    assert np.array_equal(buchi.probability.table, prod.probability.table)


SEQ = """name = "seq"
kind = "finite"
cells = ["s", "h", "g"]
inputs = ["u"]

[labels]
h = ["p"]
g = ["r"]

[spec]
ltl = "F (p & F r)"

[[transitions]]
cell = "s"
f_over = ["h", "g"]
f_under = ["h", "g"]
p_lo = [0.3, 0.4]
p_hi = [0.6, 0.7]

[[transitions]]
cell = "h"
f_over = ["g"]
f_under = ["g"]
p_lo = [1]
p_hi = [1]

[[transitions]]
cell = "g"
f_over = ["g"]
f_under = ["g"]
p_lo = [1]
p_hi = [1]
"""


def test_finite_product_value_by_hand(tmp_path, capsys):
    """F (p & F r): from s the point goes to h (p) with probability in [.3, .6], else to g (r,
    absorbing). Through h the automaton has seen p and g then gives r: won. Straight to g it
    never sees p: lost (L̄). The adversary gives h its lower bound: V(s, q_init) = 0.3; from
    the start V = (0.3, 1, 0); on the states that have seen p, V = 1 everywhere."""
    p = tmp_path / "seq.toml"
    p.write_text(SEQ)
    rc, out, err = run_cli(capsys, ["run", str(p), "--probability", "--tolerance", "1e-12",
                                    "--out", str(tmp_path / "run")])
    assert rc == 0, err
    r = load_run(tmp_path / "run")
    pr = r.probability
    names = list(r.automaton.names)
    assert r.automaton.n_states == 3 and len(names) == 3
    v = pr.v_lower
    assert 0.3 - 1e-12 < v[0] <= 0.3 and v[1] == 1.0 and v[2] == 0.0
    assert 0.3 - 1e-12 < pr.v_product[0, 0] <= 0.3 and pr.v_product[0, 2] == 0.0
    assert (pr.v_product[1:] == 1).all()
    assert pr.table[0] == 0 and pr.table_product[0, 0] == 0 and (pr.table_product[1:] == -1).all()


def test_probability_npz_product_arrays_are_checked(reach_avoid, tmp_path):
    """The readers refuse a product run's probability.npz without product arrays, or with a V
    below 1 on W̲_product."""
    import shutil
    spec, run = reach_avoid
    r = load_run(run)
    assert r.probability.v_product.shape == r.product_sets["w_under_product"].shape
    assert ((r.probability.v_lower > 0) & (r.probability.v_lower < 1)).any()
    # the cell-level bound is the minimum over the first states (SPEC §11 "Cells")
    assert (r.probability.v_lower <= r.probability.v_product.max(axis=0)).all()
    for what in ("drop", "lower"):
        d = tmp_path / what
        shutil.copytree(run, d)
        z = dict(np.load(d / "probability.npz"))
        if what == "drop":
            z.pop("v_product")
            z.pop("controller_product")
        else:
            wp = r.product_sets["w_under_product"]
            z["v_product"] = z["v_product"].copy()
            z["v_product"][wp] = 0.5
        np.savez(d / "probability.npz", **z)
        reseal(d)
        with pytest.raises(Exception, match="probability.npz") as exc:
            manifest.open_run(d).probability()
        assert type(exc.value).__name__ == "SpecError"


def test_simulate_probability_on_a_product_run(reach_avoid, tmp_path, capsys):
    """``simulate --probability`` on a product run (issue 18 item 8; it was refused): each start
    state's bound is V(Q(s_0), q_0) of its own first automaton state (q_0 = δ(q_init, L(s_0)),
    L recomputed here exactly from the label boxes), the closed loop with memory meets it, and a
    bound raised by a forger (v_product 0.999 where 0 < V < 1) is caught as a soundness alarm."""
    import shutil
    spec, run = reach_avoid
    r = load_run(run, spec=spec)
    aut, boxes, grid = r.automaton, r.system.omega.label_map(), r.system.grid
    out = tmp_path / "chk.npz"
    argv = ["simulate", spec, "--run", str(run), "--probability", "--states", "25",
            "--runs", "60", "--horizon", "200", "--seed", "2"]
    rc, text, err = run_cli(capsys, argv + ["--out", str(out)])
    assert rc == 0, err
    z = np.load(out)
    assert len(z["x0"]) == 25 and 0 < z["v"].min() and z["v"].max() <= 1
    for x, v in zip(z["x0"], z["v"]):
        val = sum(1 << k for k, p in enumerate(aut.aps)
                  if any(all(Fraction(lo[d]) <= Fraction(float(x[d])) <= Fraction(hi[d])
                             for d in range(2)) for lo, hi in boxes[p]))
        q0 = int(aut.delta[aut.init][val])
        cell = int(grid.cell_of(x[None, :])[0])
        assert v == r.probability.v_product[q0, cell]
    assert (z["hits"] / z["runs"] >= z["v"] - 3 * np.sqrt(z["v"] * (1 - z["v"]) / z["runs"])).all()
    d = tmp_path / "raised"
    shutil.copytree(run, d)
    p = dict(np.load(d / "probability.npz"))
    vp = p["v_product"].copy()
    vp[(vp > 0) & (vp < 1)] = 0.999
    p["v_product"] = vp
    np.savez(d / "probability.npz", **p)
    reseal(d)
    argv[3] = str(d)
    rc, text, err = run_cli(capsys, argv)
    assert rc == 1 and "soundness bug" in text, text
