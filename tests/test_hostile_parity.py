"""What a hostile review of the ω-regular specifications ([labels]/[spec], HOA, LTL, product
runs) found (each case failed before its fix): a TOML integer over Python's digit limit was an
internal error; ``check --storm`` certified an empty claim and checked a resealed
automaton.hoa instead of the spec's automaton (``export --what closed-loop`` exported it)."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from satsynth.cli import main

from support import EXAMPLES, one_error, reseal, run_cli

PATROL = EXAMPLES / "robot-patrol.toml"


def patrol_copy(tmp_path: Path, text_edit=lambda t: t) -> Path:
    shutil.copy(EXAMPLES / "robot-patrol.hoa", tmp_path / "robot-patrol.hoa")
    spec = tmp_path / "robot-patrol.toml"
    spec.write_text(text_edit(PATROL.read_text()))
    return spec


@pytest.mark.parametrize("where", ["region", "label"])
def test_an_integer_over_the_digit_limit_is_bad_input(tmp_path, capsys, where):
    big = "9" * 5000
    if where == "region":
        edit = lambda t: t.replace("hi = [2, 2]\n\n[grid]", f"hi = [2, {big}]\n\n[grid]", 1)
    else:
        edit = lambda t: t.replace("hi = [0.4, 2] }", f"hi = [0.4, {big}] }}", 1)
    spec = patrol_copy(tmp_path, edit)
    assert big in spec.read_text()
    rc, _, err = run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "r"), "-q"])
    one_error(rc, err, "robot-patrol.toml", "digits")
    assert not (tmp_path / "r").exists()


@pytest.fixture(scope="module")
def empty_patrol(tmp_path_factory):
    """robot-patrol at η = 0.5: W̲_product is empty."""
    d = tmp_path_factory.mktemp("hostile-parity") / "r"
    assert main(["run", str(PATROL), "--eta", "0.5", "--out", str(d), "-q"]) == 0
    return d


@pytest.fixture(scope="module")
def patrol(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile-parity") / "full"
    assert main(["run", str(PATROL), "--out", str(d), "-q"]) == 0
    return d


def test_storm_does_not_certify_an_empty_claim(empty_patrol, capsys):
    pytest.importorskip("stormpy")
    rc, out, _ = run_cli(capsys, ["check", str(PATROL), "--run", str(empty_patrol), "--storm"])
    assert rc == 1 and "W_under_product is empty" in out and "--allow-empty" in out, out
    rc, out, _ = run_cli(capsys, ["check", str(PATROL), "--run", str(empty_patrol), "--storm",
                                  "--allow-empty"])
    assert rc == 0, out


@pytest.mark.parametrize("cmd", ["storm", "export"])
def test_a_resealed_automaton_is_not_the_specs(patrol, tmp_path, capsys, cmd):
    pytest.importorskip("stormpy")
    d = tmp_path / "forged"
    shutil.copytree(patrol, d)
    hoa = d / "automaton.hoa"
    hoa.write_text(re.sub(r"\{[12]\}", "{2}", hoa.read_text()))    # every state accepting
    reseal(d)
    argv = (["check", str(PATROL), "--run", str(d), "--storm"] if cmd == "storm" else
            ["export", str(PATROL), "--run", str(d), "--what", "closed-loop", "--format", "drn",
             "-o", str(tmp_path / "cl.drn")])
    rc, _, err = run_cli(capsys, argv)
    one_error(rc, err, "automaton.hoa", "is not the spec's automaton", "priority")
    assert not (tmp_path / "cl.drn").exists()


@pytest.mark.parametrize("how", ["closed-loop", "formula"])
def test_an_export_does_not_overwrite_the_specs_automaton(patrol, tmp_path, capsys, how):
    spec = patrol_copy(tmp_path)
    hoa = tmp_path / "robot-patrol.hoa"
    before = hoa.read_bytes()
    if how == "closed-loop":
        pytest.importorskip("stormpy")
        argv = ["export", str(spec), "--run", str(patrol), "--what", "closed-loop", "--format",
                "drn", "-o", str(hoa)]
    else:
        argv = ["export", str(spec), "--eta", "0.5", "--what", "controller", "--format",
                "dimacs", "-o", str(hoa)]
    rc, _, err = run_cli(capsys, argv)
    one_error(rc, err, "-o", "is also an input of this command")
    assert hoa.read_bytes() == before
