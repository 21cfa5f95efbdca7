"""Trust, round two (issue 19), classes B and C: SCOTS files of the wrong type for their role,
empty claims made loud, full-circle Fu boxes on wide periodic noise, exact numbers, the run's
grid in plot --slice, zero-volume targets."""
from __future__ import annotations

import json

import numpy as np
import pytest

from satsynth.abstraction import load
from satsynth.verify.check import check

from support import EXAMPLES, one_error, run_cli

LINE = (EXAMPLES / "line.toml").read_text()

GRID_1D = """#TYPE:UNIFORMGRID
#MEMBER:DIM
1
#VECTOR:ETA
#BEGIN:1
0.1
#END
#VECTOR:LOWER_LEFT
#BEGIN:1
0.05
#END
#VECTOR:UPPER_RIGHT
#BEGIN:1
1.15
#END
"""
INPUTS_1D = GRID_1D.replace("0.05", "-0.1").replace("1.15", "0.1")
CTRL_HEAD = ("#SCOTS:v0.2\n#TYPE:STATICCONTROLLER\n#SCOTS:STATE_SPACE\n" + GRID_1D
             + "#SCOTS:INPUT_SPACE\n" + INPUTS_1D + "#TYPE:WINNINGDOMAIN\n#MATRIX:DATA\n"
             "#BEGIN:12 3\n")
GOOD = ["0 2", "1 2", "2 2", "3 2", "4 2", "5 2", "6 2", "7 2", "8 0 1 2", "9 0 1 2",
        "10 0", "11 0"]
# state 11 also allows +0.1, which leaves the region: refuted (closure)
BAD = GOOD[:11] + ["11 0 2"]


@pytest.fixture()
def line(tmp_path):
    (tmp_path / "line.toml").write_text(LINE)
    return tmp_path


def _ctrl(d, name, rows):
    p = d / name
    p.write_text(CTRL_HEAD + "\n".join(rows) + ("\n" if rows else "") + "#END\n")
    return str(p)


def _set(d, name, ids, kind="SET_OF_GRIDPOINTS"):
    p = d / name
    p.write_text("#SCOTS:v0.2\n" + GRID_1D + f"#TYPE:{kind}\n#VECTOR:GRIDPOINTS\n"
                 f"#BEGIN:{len(ids)}\n" + "".join(f"{i}\n" for i in ids) + "#END\n")
    return str(p)


# -- B2: SCOTS files checked against their role; empty claims ---------------------------------
def test_b2_grid_file_as_domain_is_refused(line, capsys):
    spec = str(line / "line.toml")
    bad = _ctrl(line, "bad.scs", BAD)
    rc, out, err = run_cli(capsys, ["check", spec, "--scots", bad, "--no-z3"])
    assert rc == 1, out                                     # refuted without the option
    grid = line / "grid.scs"
    grid.write_text("#SCOTS:v0.2\n" + GRID_1D)              # what scots-export writes
    rc, out, err = run_cli(capsys, ["check", spec, "--scots", bad, "--scots-domain", str(grid),
                                    "--no-z3"])
    one_error(rc, err, "grid.scs", "UNIFORMGRID", "--scots-domain")


@pytest.mark.parametrize("role,kind", [("--scots-domain", "STATICCONTROLLER"),
                                       ("--scots", "SET_OF_GRIDPOINTS"),
                                       ("--scots", "UNIFORMGRID")])
def test_b2_every_role_checks_the_type(line, capsys, role, kind):
    spec = str(line / "line.toml")
    files = {"STATICCONTROLLER": _ctrl(line, "c.scs", GOOD),
             "SET_OF_GRIDPOINTS": _set(line, "w.scs", range(12))}
    (line / "g.scs").write_text("#SCOTS:v0.2\n" + GRID_1D)
    files["UNIFORMGRID"] = str(line / "g.scs")
    argv = ["check", spec, "--no-z3", "--scots", files["STATICCONTROLLER"]]
    if role == "--scots-domain":
        argv += ["--scots-domain", files[kind]]
    else:
        argv[-1] = files[kind]
    rc, out, err = run_cli(capsys, argv)
    one_error(rc, err, kind, role)


def test_b2_domain_on_another_grid_is_refused(line, capsys):
    spec = str(line / "line.toml")
    p = line / "w.scs"
    p.write_text(_set_text_shifted := open(_set(line, "w0.scs", range(12))).read()
                 .replace("0.05\n#END", "0.15\n#END").replace("1.15\n#END", "1.25\n#END"))
    rc, out, err = run_cli(capsys, ["check", spec, "--scots", _ctrl(line, "c.scs", GOOD),
                                    "--scots-domain", str(p), "--no-z3"])
    one_error(rc, err, "w.scs", "grid")


def test_b2_unknown_type_is_refused_on_import(line, capsys):
    p = _set(line, "banana.scs", [1, 2], kind="BANANA")
    rc, out, err = run_cli(capsys, ["scots-import", p, "-o", str(line / "out")])
    one_error(rc, err, "banana.scs", "BANANA")
    assert not (line / "out").exists()


def test_b2_empty_domain_is_loud(line, capsys):
    spec = str(line / "line.toml")
    bad = _ctrl(line, "bad.scs", BAD)
    empty = _set(line, "empty.scs", [])
    for argv in (["--scots", bad, "--scots-domain", empty], ["--scots", _ctrl(line, "e.scs", [])]):
        rc, out, err = run_cli(capsys, ["check", spec, "--no-z3", *argv])
        assert rc == 1 and "NOT CERTIFIED" in out and "--allow-empty" in out, out
        rc, out, err = run_cli(capsys, ["check", spec, "--no-z3", "--json", *argv])
        rep = json.loads(out)
        assert rc == 1 and rep["verdict"] == "not certified", out
        assert "empty" in rep["first_failure"]["reason"]
        rc, out, err = run_cli(capsys, ["check", spec, "--no-z3", "--allow-empty", *argv])
        assert rc == 0 and "trivially certified" in out, out


def test_b2_empty_certificate_in_the_api(line):
    s = load(line / "line.toml")
    N, U = s.grid.size, len(s.inputs)
    w, A = np.zeros(N, bool), np.zeros((N, U), bool)
    assert not check(s, w, A, z3=False).certified
    assert check(s, w, A, z3=False, allow_empty=True).certified


# -- B1: Fu boxes spanning a periodic dimension whole -------------------------------------------
CIRCLE = """name = "circle"
[region]
lo = [0]
hi = [2]
periodic = [0]
[grid]
eta = {eta}
[inputs]
values = [[0]]
[noise]
lo = [-{h}]
hi = [{h}]
[target]
lo = [0.5]
hi = [1.0]
[dynamics]
x1 = "{f}"
"""


def _circle(d, h, eta=0.25, f="x1 + u1"):
    p = d / f"circle-{h}-{eta}.toml"
    p.write_text(CIRCLE.format(h=h, eta=eta, f=f))
    return p


def test_b1_wide_periodic_noise_is_certified(tmp_path, capsys):
    spec = _circle(tmp_path, 1.5)
    out = tmp_path / "run"
    rc, o, e = run_cli(capsys, ["run", str(spec), "--out", str(out), "-q"])
    assert rc == 0, e
    rc, o, e = run_cli(capsys, ["check", str(spec), "--run", str(out), "--no-dask", "--jobs", "1",
                                "-q"])
    assert rc == 0 and "CERTIFIED" in o, o


@pytest.mark.parametrize("eta", [0.25, 0.4, 0.5])
def test_b1_sweep_noise_against_the_period(tmp_path, eta):
    """Noise widths around half the period and the period (2): every run is certified."""
    from satsynth.synthesis import pipeline
    for h in (0.45, 0.5, 0.55, 0.8, 0.9, 0.95, 1.0, 1.05, 1.5):
        for f in ("x1 + u1", "x1 + 0.3"):
            s = load(_circle(tmp_path, h, eta, f))
            r = pipeline.run(s, extras=False)
            c = r.certificate
            rep = check(s, c.w_under, c.allowed_inputs(1), c.rank, allow_empty=True)
            assert rep.certified, (h, eta, f, rep.format())


@pytest.mark.parametrize("h", ["0.875", "0.8", "0.5"])
def test_b1_full_fu_box_on_narrower_noise_is_refuted(tmp_path, h):
    """A mutant: the Fu box of a pair made the whole circle while the noise arc (2h) is at most
    the period less one cell (2 − 0.25): z3 must still refute it, the exact boundary too."""
    from dataclasses import replace

    from satsynth.abstraction.core import abstract
    from satsynth.abstraction.relation import BoxRelation
    from satsynth.synthesis import pipeline
    s = load(_circle(tmp_path, h))
    a = abstract(s)
    W = np.ones(a.n_cells, bool)
    A = np.ones((a.n_cells, 1), bool)
    r = a.relation("fu")
    lo, hi = r.lo.copy(), r.hi.copy()
    lo[:, 0], hi[:, 0] = 0, a.n_cells - 1
    bad = replace(a, f_under=BoxRelation(r.grid, r.n_inputs, lo, hi, r.sink.copy()))
    rank = pipeline.run(s, extras=False).certificate.rank
    rep = check(s, W, A, np.where(rank >= 0, rank, 0), abstraction=bad)
    f = rep.first_failure
    assert f is not None and f.condition == "boxes" and rep.refuted, rep.format()
    assert "box claim" in f.failure["reason"]


# -- C2: numbers are exact ------------------------------------------------------------------
def _line(d, **repl):
    text = LINE
    for a, b in repl.items():
        text = text.replace(a.replace("_", " "), b)
    p = d / "exact.toml"
    p.write_text(text)
    return p


def test_c2_toml_floats_are_exact(tmp_path):
    from fractions import Fraction
    s = load(_line(tmp_path, **{"lo = [0.8]": "lo = [0.8000000000000000000000001]"}))
    assert s.target[0][0] == Fraction(8000000000000000000000001, 10 ** 25)
    lo_mask, _ = s.target_masks()
    assert not lo_mask[8] and lo_mask[9]          # cell 8 = [0.8, 0.9] is no longer inside B
    s = load(_line(tmp_path, **{"lo = [-0.06]": "lo = [-1e-400]", "hi = [0.06]": "hi = [1e-400]"}))
    assert s.noise == ((Fraction(-1, 10 ** 400),), (Fraction(1, 10 ** 400),))
    s = load(_line(tmp_path))                    # ordinary literals: unchanged
    assert s.noise == ((Fraction(-6, 100),), (Fraction(6, 100),)) and s.eta == (Fraction(1, 10),)


def test_c2_expression_literals_are_exact(tmp_path):
    from fractions import Fraction

    from satsynth.model import expr as E
    s = load(_line(tmp_path, **{'"x1 + u1"': '"x1 + u1 + 1e-400"'}))
    consts = {n.value for n in E.postorder(s.dynamics[1][0]) if n.op == "const"}
    assert Fraction(1, 10 ** 400) in consts, consts
    s = load(_line(tmp_path, **{"lo = [0.8]": 'lo = ["0.8000000000000000000000001"]'}))
    assert s.target[0][0] == Fraction(8000000000000000000000001, 10 ** 25)
    s = load(_line(tmp_path, **{'"x1 + u1"': '"x1 + 0.1*u1"'}))
    consts = {n.value for n in E.postorder(s.dynamics[2][0]) if n.op == "const"}
    assert Fraction(1, 100) in consts, consts    # 0.1 * 0.1: still 1/100 exactly


def test_c2_eta_option_is_exact(tmp_path, capsys):
    from fractions import Fraction
    s = load(_line(tmp_path))
    assert s.with_eta(["0.1"]).eta == (Fraction(1, 10),)
    assert s.with_eta(["0.0600000000000000000001"]).eta[0] != s.with_eta([0.06]).eta[0]
    rc, out, err = run_cli(capsys, ["run", str(_line(tmp_path)), "--eta", "1e-400", "-q"])
    one_error(rc, err, "--eta", "1e-400")
    assert "is not positive" not in err


@pytest.mark.parametrize("field,old,new,words", [
    ("target.hi[0]", "hi = [1.0]", "hi = [1e400]", ["target.hi[0]", "1e400", "largest double"]),
    ("dynamics.x1", '"x1 + u1"', '"x1 + u1 + 1e400"', ["dynamics.x1", "1e400", "largest double"]),
    ("noise.lo[0]", "lo = [-0.06]", "lo = [-1e-5000]", ["noise.lo[0]", "1e-5000", "digits"]),
    ("grid.eta", "eta = 0.1", "eta = inf", ["grid.eta", "inf", "finite"]),
])
def test_c2_literals_that_cannot_be_held_are_refused(tmp_path, capsys, field, old, new, words):
    rc, out, err = run_cli(capsys, ["run", str(_line(tmp_path, **{old.replace(" ", "_"): new})),
                                    "-q"])
    one_error(rc, err, *words)


# -- C1: plot --run --slice on the run's grid -----------------------------------------------
CUBE = """name = "cube"
[region]
lo = [0, 0, 0]
hi = [1, 1, 1]
[grid]
eta = 0.25
[inputs]
values = [[0]]
[noise]
lo = [-0.01, -0.01, -0.01]
hi = [0.01, 0.01, 0.01]
[target]
lo = [0, 0, 0]
hi = [1, 1, 1]
[dynamics]
x1 = "x1 + u1"
x2 = "x2"
x3 = "x3"
"""


@pytest.fixture()
def cube_run(tmp_path, capsys):
    spec = tmp_path / "cube.toml"
    spec.write_text(CUBE)
    out = tmp_path / "run"
    rc, o, e = run_cli(capsys, ["run", str(spec), "--eta", "0.5", "--out", str(out), "-q"])
    assert rc == 0, e
    return spec, out


@pytest.mark.parametrize("value,layer", [("0.3", 0), ("0.8", 1), ("0.5", 1), ("1", 1),
                                         ("0.49999999999999999999", 0)])
def test_c1_plot_slice_uses_the_runs_grid(cube_run, tmp_path, capsys, monkeypatch, value, layer):
    import satsynth.cli.simulate as sim
    spec, out = cube_run
    seen = {}
    real = sim.write_figure

    def spy(path, kind, geo, view, **kw):
        seen["fixed"], seen["title"] = dict(view.fixed), view.describe(geo)
        return real(path, kind, geo, view, **kw)
    monkeypatch.setattr(sim, "write_figure", spy)
    rc, o, e = run_cli(capsys, ["plot", str(spec), "--run", str(out), "--slice", f"x3={value}",
                                "-o", str(tmp_path / "f.png"), "--trajectories", "0"])
    assert rc == 0, e
    assert seen["fixed"] == {2: layer}, (seen, value)
    lo = 0.5 * layer
    assert f"[{lo:.4g}, {lo + 0.5:.4g}]" in seen["title"], seen["title"]


# -- C3: a zero-volume target ----------------------------------------------------------------
@pytest.mark.parametrize("lo,hi,d", [("[0.8]", "[0.8]", 0)])
def test_c3_zero_volume_target_is_refused(tmp_path, capsys, lo, hi, d):
    p = _line(tmp_path, **{"lo = [0.8]": f"lo = {lo}", "hi = [1.0]": f"hi = {hi}"})
    rc, out, err = run_cli(capsys, ["run", str(p), "-q"])
    one_error(rc, err, f"target.lo[{d}]", f"target.hi[{d}]", "positive width")
    assert "finer" not in err


def test_c3_zero_volume_target_2d(tmp_path):
    from satsynth.errors import SpecError
    from satsynth.model.system import make_system
    with pytest.raises(SpecError) as exc:
        make_system(region=([0, 0], [1, 1]), eta=0.25, inputs=[[]], noise=([-0.1, -0.1],
                    [0.1, 0.1]), target=([0.2, 0.5], [0.6, 0.5]), dynamics=["x1", "x2"])
    assert exc.value.field == "target.lo[1]/target.hi[1]"
