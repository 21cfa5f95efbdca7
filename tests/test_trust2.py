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

