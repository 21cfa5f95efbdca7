"""Storm checks every answer (issue 22; SPEC §9, §10; docs/checking.md, "Checking with Storm"):
runs certified by Storm, mutants refused by Storm and by ``satsynth check`` alike, the DRN and
PRISM exports, and the exit 2 without stormpy."""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from satsynth.synthesis.explicit_models import closed_loop, interval_mdp
from satsynth.verify.check import check

from support import EXAMPLES, example_run, one_error, run_cli

stormpy = pytest.importorskip("stormpy")
from satsynth.verify import storm  # noqa: E402


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("storm")
    out = {}
    for key, argv in {"robot-0.1": ["robot.toml", "--eta", "0.1"],
                      "robot-0.05": ["robot.toml", "--eta", "0.05"],
                      "two-cell": ["two-cell.toml"],
                      "spiral": ["spiral.toml", "--eta", "0.1", "--probability"]}.items():
        from satsynth.cli import main
        assert main(["run", str(EXAMPLES / argv[0]), *argv[1:], "--out", str(d / key),
                     "-q"]) == 0
        out[key] = (EXAMPLES / argv[0], d / key)
    return d, out


@pytest.mark.parametrize("key", ["robot-0.1", "robot-0.05", "two-cell", "spiral"])
def test_runs_are_certified_by_storm(key, runs, capsys):
    spec, d = runs[1][key]
    extra = ["--storm-exact"] if key in ("robot-0.1", "two-cell") else []
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(d), "--storm", "--json",
                                    *extra])
    rep = json.loads(out)
    assert rc == 0 and rep["verdict"] == "certified", out
    props = [p["property"] for p in rep["properties"]]
    assert props[:3] == list(storm.BUCHI_PROPERTIES)
    assert len(props) == 3 + 3 * bool(extra) + 3 * (key == "spiral")
    assert all(p["failing"] == 0 for p in rep["properties"])


def _storm_verdict(a, w, A):
    vs = storm.check_closed_loop(closed_loop(a, w, A))
    return [v.property for v in vs if v.status == storm.FAILS]


def _mutants(a, c):
    """(name, w, allowed, rank, condition today's checker names) of the issue's mutants."""
    U, w = a.n_inputs, c.w_under
    A, rank = c.allowed_inputs(U), c.rank.astype(np.int64)
    out = []
    for x in np.flatnonzero(w):      # an input that leaves W̲
        bad = [u for u in range(U) if a.f_over.sink[x * U + u]
               or not w[a.f_over.members(x * U + u)].all()]
        if bad:
            A1 = A.copy()
            A1[x] = False
            A1[x, bad[0]] = True
            out.append(("leaves W", w, A1, rank, "closure"))
            break
    for x in np.flatnonzero(w & ~a.b_under):   # stay put (Fu = {x}): a no-progress cycle
        p = x * U
        if not a.f_over.sink[p] and w[a.f_over.members(p)].all() and \
                list(a.f_under.members(p)) == [x]:
            A2 = A.copy()
            A2[x] = False
            A2[x, 0] = True
            out.append(("no progress", w, A2, rank, "progress"))
            break
    for y in np.flatnonzero(a.valid & ~w):     # W̲ grown by one cell
        w3, A3, r3 = w.copy(), A.copy(), rank.copy()
        w3[y], A3[y, 0], r3[y] = True, True, rank.max() + 1
        out.append(("grown", w3, A3, r3, "closure"))
        break
    return out


def test_mutants_are_refused_by_storm_and_by_check():
    s, r = example_run("robot")
    a, c = r.abstraction, r.certificate
    assert _storm_verdict(a, c.w_under, c.allowed_inputs(a.n_inputs)) == []
    muts = _mutants(a, c)
    assert [m[0] for m in muts] == ["leaves W", "no progress", "grown"]
    for what, w, A, rank, cond in muts:
        failed = _storm_verdict(a, w, A)
        rep = check(s, w, A, rank, z3=False)
        assert rep.refuted and rep.first_failure.condition == cond, (what, rep.format())
        assert failed, what
        if what == "no progress":
            assert failed == ['Pmin>=1 [G F "target"]'], failed
        else:
            assert set(failed) & {'Pmin>=1 [G !"sink"]', 'Pmin>=1 [G !"leaveW"]'}, failed


def test_a_raised_v_is_refused_by_storm():
    s, r = example_run("spiral")
    a = r.abstraction
    w, lo_ = r.sets["w_under"], r.sets["l_over"]
    from satsynth.synthesis.value import reach_probability
    p = reach_probability(a, w, lo_, s.noise_model)
    lo = interval_mdp(a, w, lo_, s.noise_model, "merged")
    hi = interval_mdp(a, w, lo_, s.noise_model, "delta")
    assert [v.status for v in storm.check_values(lo, hi, p.v_lower)] == ["holds"] * 2
    upper = storm.robust_values(hi)[: hi.space.n]
    cells = hi.space.cells
    gap = upper - p.v_lower[cells]
    k = int(np.argmin(np.where(p.v_lower[cells] > 0, gap, np.inf)))
    assert gap[k] < 1e-4
    v = p.v_lower.copy()
    v[cells[k]] += 1e-3
    vs = storm.check_values(lo, hi, v)
    assert [x.status for x in vs] == ["holds", "fails"]
    assert vs[1].failing == 1 and vs[1].first[0]["cell"] == int(cells[k])


def test_drn_round_trip_and_prism_files(runs, tmp_path, capsys):
    spec, d = runs[1]["robot-0.1"]
    rc, out, err = run_cli(capsys, ["export", str(spec), "--run", str(d), "--what",
                                    "closed-loop", "-o", str(tmp_path / "cl.drn")])
    assert rc == 0, err
    m = stormpy.build_model_from_drn(str(tmp_path / "cl.drn"))
    s, r = example_run("robot")
    mine = closed_loop(r.abstraction, r.certificate.w_under,
                       r.certificate.allowed_inputs(r.abstraction.n_inputs))
    assert (m.nr_states, m.nr_choices, m.nr_transitions) == \
        (mine.n_states, mine.n_choices, mine.n_transitions)
    assert " 1/" in (tmp_path / "cl.drn").read_text()   # exact fractions
    side = json.loads((tmp_path / "cl.json").read_text())
    assert side["states"][0]["cell"] == int(np.flatnonzero(r.certificate.w_under)[0])
    rc, out, err = run_cli(capsys, ["export", str(spec), "--run", str(d), "--what",
                                    "closed-loop", "--format", "prism", "-o",
                                    str(tmp_path / "cl.tra")])
    assert rc == 0, err
    head = (tmp_path / "cl.tra").read_text().splitlines()[0]
    assert head == f"{mine.n_states} {mine.n_choices} {mine.n_transitions}"
    assert (tmp_path / "cl.lab").exists() and (tmp_path / "cl.sta").exists()
    rc, out, err = run_cli(capsys, ["export", str(runs[1]["spiral"][0]), "--run",
                                    str(runs[1]["spiral"][1]), "--what", "imdp", "-o",
                                    str(tmp_path / "im.drn")])
    assert rc == 0, err
    assert "[0.0, " in (tmp_path / "im.drn").read_text()   # the plain model keeps p_lo = 0


def test_bad_input(runs, tmp_path, capsys, monkeypatch):
    spec, d = runs[1]["robot-0.1"]
    rc, out, err = run_cli(capsys, ["export", str(spec), "--run", str(d), "--what",
                                    "closed-loop", "--format", "dimacs", "-o",
                                    str(tmp_path / "x")])
    one_error(rc, err, "--format")
    rc, out, err = run_cli(capsys, ["check", str(spec), "--certificate", "x.npz", "--storm"])
    one_error(rc, err, "--run")
    monkeypatch.setitem(sys.modules, "stormpy", None)
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(d), "--storm"])
    one_error(rc, err, "satsynth[storm]")


def test_a_mutated_run_is_refused_by_both_commands(runs, tmp_path, capsys):
    """The no-progress mutant written into a run (certificate and controller, resealed):
    ``check --storm`` and ``check --no-z3`` both exit 1, naming the same cell."""
    import shutil
    from dataclasses import replace
    from satsynth.formats import certificate as cert_file
    from satsynth.formats import manifest
    from satsynth.formats.run_arrays import save_controller
    from support import reseal
    spec, d = runs[1]["robot-0.1"]
    mut = tmp_path / "mut"
    shutil.copytree(d, mut)
    s, r = example_run("robot")
    name, w, A, rank, cond = _mutants(r.abstraction, r.certificate)[1]
    x = int(np.flatnonzero((A != r.certificate.allowed_inputs(A.shape[1])).any(axis=1))[0])
    run = manifest.open_run(mut)
    cert, grid, inputs = run.certificate()
    ctl = run.controller()
    table = np.asarray(cert.table).copy()
    table[x] = 0
    cert_file.save(replace(cert, table=table.astype(np.int32)), grid, inputs,
                   mut / "certificate.npz")
    save_controller(replace(ctl, table=table.astype(ctl.table.dtype)), mut / "controller.npz")
    reseal(mut)
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(mut), "--storm", "--json"])
    rep = json.loads(out)
    assert rc == 1 and rep["verdict"] == "refuted", out
    gf = [p for p in rep["properties"] if p["failing"]]
    assert [p["property"] for p in gf] == ['Pmin>=1 [G F "target"]']
    assert x in gf[0]["failing_cells"] and len(gf[0]["first"]) == min(5, gf[0]["failing"])
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(mut), "--no-z3",
                                    "--json", "-q", "--checkpoint", str(tmp_path / "c.jsonl")])
    rep = json.loads(out)
    assert rc == 1 and rep["verdict"] == "refuted", out
    assert rep["first_failure"]["condition"] == "progress" and rep["first_failure"]["cell"] == x


def test_a_claimed_cell_without_an_input_is_refuted_by_every_command(runs, tmp_path, capsys):
    """A cell of W̲ whose certificate (and controller) gives no input, resealed: ``check``,
    ``check --storm`` and ``export --what closed-loop`` all exit 1 naming that cell — a refuted
    claim, not an internal error (there is no closed loop to build)."""
    import shutil
    from support import reseal
    spec, d = runs[1]["robot-0.1"]
    mut = tmp_path / "mut"
    shutil.copytree(d, mut)
    for name in ("certificate.npz", "controller.npz"):
        arrays = dict(np.load(mut / name))
        x = int(np.flatnonzero(arrays["table"] >= 0)[0])
        arrays["table"][x] = -1
        np.savez(mut / name, **arrays)
    reseal(mut)
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(mut), "--no-z3", "--json",
                                    "-q"])
    f = json.loads(out)["first_failure"]
    assert rc == 1 and (f["condition"], f["cell"]) == ("domain", x), out
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(mut), "--storm", "--json"])
    rep = json.loads(out)
    assert rc == 1 and rep["verdict"] == "refuted", (out, err)
    assert [(p["property"], p["failing"]) for p in rep["properties"]] == [("domain", 1)]
    assert rep["properties"][0]["first"][0]["cell"] == x
    rc, out, err = run_cli(capsys, ["export", str(spec), "--run", str(mut), "--what",
                                    "closed-loop", "-o", str(tmp_path / "x.drn")])
    assert rc == 1 and err.startswith("satsynth: refuted: --run: 1 claimed state") and \
        len(err.strip().splitlines()) == 1, err
    assert f"cell {x} " in err and not (tmp_path / "x.drn").exists()


THREE = """name = "three"
kind = "finite"
cells = ["q0", "q1", "q2"]
inputs = ["a"]
target = ["q2"]
[[transitions]]
cell = "q0"
f_over = ["q0", "q1", "q2"]
f_under = ["q0", "q2"]
p_lo = [0.2, 0, 0.3]
p_hi = [0.5, 0.3, 0.6]
[[transitions]]
cell = "q1"
f_over = ["q1"]
f_under = ["q1"]
p_lo = [1]
p_hi = [1]
[[transitions]]
cell = "q2"
f_over = ["q2"]
f_under = ["q2"]
p_lo = [1]
p_hi = [1]
"""


def test_finite_probability_run(tmp_path, capsys):
    """V(q0) = 0.3/0.6 = 1/2 (nature: q1 at 0.3, q2 at 0.3): both references are 1/2 up to
    δ, and satsynth's V, stopped at its tolerance, lies just below — within it."""
    spec = tmp_path / "three.toml"
    spec.write_text(THREE)
    rc, out, err = run_cli(capsys, ["run", str(spec), "--probability", "-q", "--out",
                                    str(tmp_path / "r")])
    assert rc == 0, err
    rc, out, err = run_cli(capsys, ["check", str(spec), "--run", str(tmp_path / "r"),
                                    "--storm", "--storm-exact", "--json"])
    rep = json.loads(out)
    assert rc == 0 and rep["name"] == "three" and len(rep["properties"]) == 9, out
    assert rep["properties"][7]["states"] == 1


def test_exported_references_are_checked_by_storm(runs, tmp_path, capsys):
    """The plain interval MDP loads but Storm refuses to check it; the δ-upper reference,
    written by export, is checked and bounds the run's V from above."""
    spec, d = runs[1]["spiral"]
    for ref in ("plain", "delta"):
        rc, out, err = run_cli(capsys, ["export", str(spec), "--run", str(d), "--what", "imdp",
                                        "--reference", ref, "-o", str(tmp_path / f"{ref}.drn")])
        assert rc == 0, err
    prop = stormpy.parse_properties('Pmax=? [F "goal"]')[0]
    mode = stormpy.UncertaintyResolutionMode.ROBUST
    plain = stormpy.build_model_from_drn[stormpy.Interval](str(tmp_path / "plain.drn"))
    with pytest.raises(Exception, match="graph-preservation"):
        stormpy.model_checking(plain, prop, only_initial_states=False,
                               uncertainty_resolution_mode=mode)
    m = stormpy.build_model_from_drn[stormpy.Interval](str(tmp_path / "delta.drn"))
    res = stormpy.model_checking(m, prop, only_initial_states=False,
                                 uncertainty_resolution_mode=mode)
    side = json.loads((tmp_path / "delta.json").read_text())
    from satsynth.formats.manifest import open_run
    v = open_run(d).probability().v_lower
    cells = [st["cell"] for st in side["states"] if st["name"] not in ("goal", "sink")]
    upper = np.array([res.get_value(s) for s in range(len(cells))])
    assert (v[cells] <= upper + 1e-6).all()


def _storm_explicit(tra, lab, tmp_path):
    """PRISM's explicit files in Storm's explicit dialect (``stormpy.build_model_from_explicit``
    reads the same ``s a t p`` rows, but wants the model type ``mdp`` where PRISM has the
    count line, no action names, and ``#DECLARATION … #END`` labels instead of PRISM's
    ``0="init" …``): a mechanical rewrite, so that Storm checks the rows PRISM would read."""
    import re
    rows = tra.read_text().splitlines()
    (tmp_path / "s.tra").write_text("\n".join(["mdp"] + [" ".join(r.split()[:4])
                                                        for r in rows[1:]]) + "\n")
    lines = lab.read_text().splitlines()
    names = {int(k): v for k, v in re.findall(r'(\d+)="([^"]*)"', lines[0])}
    out = ["#DECLARATION", " ".join(names[k] for k in sorted(names)), "#END"]
    for ln in lines[1:]:
        s, rest = ln.split(":")
        out.append(s + " " + " ".join(names[int(i)] for i in rest.split()))
    (tmp_path / "s.lab").write_text("\n".join(out) + "\n")
    return stormpy.build_model_from_explicit(str(tmp_path / "s.tra"), str(tmp_path / "s.lab"))


def test_prism_files_read_by_storm_agree_with_the_drn(tmp_path):
    """PRISM itself is not installable here (no package in any index this project uses), so
    Storm reads the exported .tra/.lab: on the correct closed loop and on the no-progress
    mutant, the three properties hold on exactly the same states as on the DRN."""
    from satsynth.formats import storm_files
    s, r = example_run("robot")
    a, c = r.abstraction, r.certificate
    mut = _mutants(a, c)[1]
    for good, w, A in ((True, c.w_under, c.allowed_inputs(a.n_inputs)),
                       (False, mut[1], mut[2])):
        m = closed_loop(a, w, A)
        storm_files.write(m, tmp_path / "cl.drn", "drn")
        storm_files.write(m, tmp_path / "cl", "prism")
        drn = stormpy.build_model_from_drn(str(tmp_path / "cl.drn"))
        exp = _storm_explicit(tmp_path / "cl.tra", tmp_path / "cl.lab", tmp_path)
        assert (exp.nr_states, exp.nr_choices, exp.nr_transitions) == \
            (m.n_states, m.n_choices, m.n_transitions)
        truth = []
        for text in storm.BUCHI_PROPERTIES:
            prop = stormpy.parse_properties(text)[0]
            got = [set(stormpy.model_checking(x, prop, only_initial_states=False)
                       .get_truth_values_vector()) for x in (drn, exp)]
            assert got[0] == got[1], text
            truth.append(len({t for t in got[0] if m.cells[t] >= 0}))
        n = int((m.cells >= 0).sum())
        assert (min(truth) == n) == good, truth
