"""The functional leftovers of the ω-regular specifications (issue 18; each case failed before
its fix): every reader of a product run refuses a resealed ``automaton.hoa`` that is not the
spec's automaton."""
from __future__ import annotations

import re
import shutil

import pytest

from satsynth.cli import main

from support import EXAMPLES, one_error, reseal, run_cli

PATROL = EXAMPLES / "robot-patrol.toml"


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
