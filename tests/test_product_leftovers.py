"""The functional leftovers of the ω-regular specifications (issue 18; each case failed before
its fix): every reader of a product run refuses a resealed ``automaton.hoa`` that is not the
spec's automaton; ``[spec] automaton`` stays inside the spec's directory and a directory or a
FIFO given as the automaton is said to be one."""
from __future__ import annotations

import os
import re
import shutil

import pytest

from satsynth.cli import main

from support import EXAMPLES, one_error, reseal, run_cli

PATROL = EXAMPLES / "robot-patrol.toml"


def patrol_spec(d, automaton: str):
    """robot-patrol.toml in ``d`` with ``[spec] automaton = automaton``."""
    d.mkdir(parents=True, exist_ok=True)
    text = PATROL.read_text().replace('automaton = "robot-patrol.hoa"',
                                      f'automaton = "{automaton}"')
    (d / "p.toml").write_text(text)
    return d / "p.toml"


@pytest.fixture(scope="module")
def patrol(tmp_path_factory):
    """robot-patrol (GF a ∧ GF b) at η = 0.2: a small product run."""
    d = tmp_path_factory.mktemp("leftovers") / "r"
    assert main(["run", str(PATROL), "--eta", "0.2", "--out", str(d), "-q"]) == 0
    return d


@pytest.mark.parametrize("cmd", ["simulate", "plot"])
def test_every_reader_refuses_a_resealed_automaton(patrol, tmp_path, capsys, cmd):
    d = tmp_path / "forged"
    shutil.copytree(patrol, d)
    hoa = d / "automaton.hoa"
    hoa.write_text(re.sub(r"\{[12]\}", "{2}", hoa.read_text()))    # every state accepting
    reseal(d)
    out = tmp_path / "fig.png"
    argv = ([cmd, str(PATROL), "--run", str(d), "--x0", "0.3,0.3", "--steps", "5"]
            + (["-o", str(out)] if cmd == "plot" else []))
    rc, _, err = run_cli(capsys, argv)
    one_error(rc, err, str(hoa), "is not the spec's automaton", "priority")
    assert not out.exists()
    rc, _, err = run_cli(capsys, [cmd, str(PATROL), "--run", str(patrol), "--x0", "0.3,0.3",
                                  "--steps", "5"] + (["-o", str(out)] if cmd == "plot" else []))
    assert rc == 0, err                  # the run itself is read


@pytest.mark.parametrize("where", ["parent", "absolute", "dot-dot inside"])
def test_the_automaton_path_stays_in_the_spec_directory(tmp_path, capsys, where):
    shutil.copy(EXAMPLES / "robot-patrol.hoa", tmp_path / "outside.hoa")
    given = {"parent": "../outside.hoa", "absolute": str(tmp_path / "outside.hoa"),
             "dot-dot inside": "sub/../../outside.hoa"}[where]
    spec = patrol_spec(tmp_path / "specs", given)
    rc, _, err = run_cli(capsys, ["automaton", str(spec)])
    one_error(rc, err, "spec.automaton", "outside the spec file's directory", "relative to the spec")


def test_the_automaton_path_may_go_down_and_back(tmp_path, capsys):
    (tmp_path / "specs" / "aut").mkdir(parents=True)
    shutil.copy(EXAMPLES / "robot-patrol.hoa", tmp_path / "specs" / "aut" / "p.hoa")
    spec = patrol_spec(tmp_path / "specs", "aut/../aut/p.hoa")
    rc, out, err = run_cli(capsys, ["automaton", str(spec)])
    assert rc == 0 and out.startswith("HOA: v1"), err


@pytest.mark.parametrize("kind", ["directory", "fifo", "missing"])
def test_an_automaton_that_is_no_file_says_what_it_is(tmp_path, capsys, kind):
    spec = patrol_spec(tmp_path, "x.hoa")
    if kind == "directory":
        (tmp_path / "x.hoa").mkdir()
    elif kind == "fifo":
        os.mkfifo(tmp_path / "x.hoa")
    words = {"directory": "is a directory", "fifo": "is not a regular file",
             "missing": "no such file"}[kind]
    rc, _, err = run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "o"), "-q"])
    one_error(rc, err, "spec.automaton", words)
    assert not (tmp_path / "o").exists()
