"""Issue 10 §2: a run directory is one consistent thing — written atomically with a manifest,
verified by every reader (simulate, plot, scots-export, the open_run API the check command
uses), refused when it is of another spec; corrupt files are exit 2 naming the file, for every
reader; no reader or writer leaves partial output after refusing."""
from __future__ import annotations

import gzip
import hashlib
import json
import shutil

import numpy as np
import pytest

from satsynth.cli import main
from satsynth.errors import SpecError
from satsynth.formats import runs
from satsynth.synthesis import pipeline

from support import EXAMPLES, load_example, one_error, reseal, run_cli

ROBOT = str(EXAMPLES / "robot.toml")


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    """A run of robot at η = 0.1 (20×20), and one at η = 0.05 (40×40)."""
    base = tmp_path_factory.mktemp("rundir")
    assert main(["run", ROBOT, "--out", str(base / "r20"), "-q", "--save-abstraction"]) == 0
    assert main(["run", ROBOT, "--eta", "0.05", "--out", str(base / "r40"), "-q"]) == 0
    return base


def copy_run(robot, tmp_path, which="r20"):
    d = tmp_path / which
    shutil.copytree(robot / which, d)
    return d


# -- the manifest ---------------------------------------------------------------------------------
def test_manifest_contents(robot):
    m = json.loads((robot / "r20" / "manifest.json").read_text())
    assert m["format"] == "satsynth-run" and m["version"] == 1
    assert m["spec"]["kind"] == "system" and m["spec"]["name"] == "robot"
    assert m["spec"]["digest"].startswith("sha256:") and len(m["spec"]["digest"]) == 71
    assert m["eta"] == ["1/10", "1/10"] and m["grid"]["n"] == [20, 20]
    assert set(m["files"]) == {"summary.json", "sets.npz", "controller.npz", "abstraction.npz",
                               "certificate.npz", "geometry.json"}
    for name, e in m["files"].items():
        data = (robot / "r20" / name).read_bytes()
        assert e == {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    assert not [p for p in robot.iterdir() if p.name.startswith(".")]     # no temp dirs left


def test_digest_is_of_the_parsed_system(tmp_path):
    """The same system written otherwise has the same digest; the name is a label; every
    field that defines the system changes it."""
    from satsynth.model.canonical import EXCLUDED, digest
    from satsynth.model.system import System
    import dataclasses
    base = load_example("robot")
    text = (EXAMPLES / "robot.toml").read_text()
    other = tmp_path / "other.toml"
    other.write_text("# a comment\n" + text.replace('name = "robot"', 'name = "label"'))
    from satsynth.abstraction import load
    assert digest(load(other)) == digest(base)
    assert digest(base.with_eta([0.05])) == digest(base)          # η is recorded apart
    assert EXCLUDED == {"name", "eta", "source"}
    assert {f.name for f in dataclasses.fields(System)} - EXCLUDED == {
        "region", "periodic", "obstacles", "inputs", "noise", "noise_under", "target", "dynamics",
        "density", "omega"}
    # the density is part of the system (SPEC §9); no [noise] density is the uniform one
    assert "density" not in text
    uni = tmp_path / "uniform.toml"
    uni.write_text(text.replace("[noise]\n", '[noise]\ndensity = "uniform"\n'))
    assert digest(load(uni)) == digest(base)
    tn = tmp_path / "normal.toml"
    tn.write_text(text.replace("[noise]\n", '[noise]\ndensity = "truncated-normal"\n'
                               'sigma = [0.05, 0.05]\n'))
    assert digest(load(tn)) != digest(base)
    for change in ("x2 + u2", "x2 + 1.0001*u2"):
        t = tmp_path / "c.toml"
        t.write_text(text.replace('x2 = "x2 + u2"', f'x2 = "{change}"'))
        assert (digest(load(t)) == digest(base)) == (change == "x2 + u2"), change


def test_python_api_save_run_and_open_run(tmp_path):
    from satsynth.formats.manifest import open_run
    s = load_example("robot", [0.25])
    r = pipeline.run(s, extras=False)
    runs.save_run(r, tmp_path / "r")
    run = open_run(tmp_path / "r", spec=load_example("robot"))
    assert run.system.grid == s.grid and run.eta == s.eta
    assert np.array_equal(run.controller().table, r.controller.table)
    assert set(run.sets()) == set(r.sets) and run.summary()["cells"] == r.summary()["cells"]
    with pytest.raises(SpecError, match="already holds a run"):
        runs.save_run(r, tmp_path / "r")
    runs.save_run(r, tmp_path / "r", force=True)


# -- atomic writes, existing targets ----------------------------------------------------------------
def test_crash_mid_write_leaves_the_old_run(robot, tmp_path, monkeypatch):
    """A crash between two files left a directory mixing two runs (new summary and sets next to
    the old controller); now the old run is untouched and no temporary directory remains."""
    d = copy_run(robot, tmp_path)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    s = load_example("robot", [0.05])
    r = pipeline.run(s, extras=False)

    def boom(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(runs, "save_controller", boom)
    with pytest.raises(OSError):
        runs.save_run(r, d, force=True)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["r20"]


def test_failed_rename_puts_the_previous_run_back(robot, tmp_path, monkeypatch):
    import satsynth.formats.run_writer as M
    d = copy_run(robot, tmp_path)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    r = pipeline.run(load_example("robot", [0.25]), extras=False)

    def boom(*a, **k):
        raise OSError("rename failed")
    monkeypatch.setattr(M.os, "replace", boom)
    with pytest.raises(OSError):
        runs.save_run(r, d, force=True)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["r20"]


def test_existing_run_needs_force(robot, tmp_path, capsys):
    """An existing directory was overwritten without a word, and a stale abstraction.npz from
    an earlier run survived the rerun."""
    d = copy_run(robot, tmp_path)
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--eta", "0.25", "--out", str(d), "-q"])
    one_error(rc, err, "--out", "already holds a run", "--force")
    assert json.loads((d / "summary.json").read_text())["grid_n"] == [20, 20]
    assert main(["run", ROBOT, "--eta", "0.25", "--out", str(d), "-q", "--force"]) == 0
    assert json.loads((d / "summary.json").read_text())["grid_n"] == [8, 8]
    assert not (d / "abstraction.npz").exists()                 # no stale file of the old run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r20"]


def test_empty_dir_is_filled_other_dir_never_replaced(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["run", ROBOT, "--eta", "0.25", "--out", str(tmp_path / "empty"), "-q"]) == 0
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("precious")
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--eta", "0.25", "--out", str(other), "-q",
                                    "--force"])
    one_error(rc, err, "--out", "not a satsynth run")
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


def test_run_dir_mode_follows_umask(tmp_path):
    import os
    assert main(["run", ROBOT, "--eta", "0.25", "--out", str(tmp_path / "r"), "-q"]) == 0
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "r").stat().st_mode & 0o777 == 0o777 & ~mask
    assert (tmp_path / "r" / "sets.npz").stat().st_mode & 0o777 == 0o666 & ~mask


# -- mixed runs and runs of another spec --------------------------------------------------------------
@pytest.mark.parametrize("reader", ["simulate", "plot", "scots-export"])
def test_mixed_run_refused(robot, tmp_path, capsys, reader):
    """A 40×40 run with the 20×20 controller copied in: accepted with exit 0 before."""
    d = copy_run(robot, tmp_path, "r40")
    shutil.copy(robot / "r20" / "controller.npz", d / "controller.npz")
    argv = {"simulate": ["simulate", ROBOT, "--run", str(d), "--steps", "5"],
            "plot": ["plot", ROBOT, "--run", str(d), "-o", str(tmp_path / "p.png")],
            "scots-export": ["scots-export", str(d), "-o", str(tmp_path / "s")]}[reader]
    rc, out, err = run_cli(capsys, argv)
    one_error(rc, err, "controller.npz", "not this run's file")
    reseal(d)         # even with the hashes forged: the grid disagrees with the manifest
    rc, out, err = run_cli(capsys, argv)
    one_error(rc, err, "controller.npz", "grid")
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "s").exists()


def test_run_of_another_spec_refused_on_the_same_grid(robot, tmp_path, capsys):
    """Same grid, other dynamics and inputs: the run's controller was silently applied."""
    text = (EXAMPLES / "robot.toml").read_text()
    other = tmp_path / "robot2.toml"
    other.write_text(text.replace('x1 = "x1 + u1"', 'x1 = "x1 + 0.5*u1"'))
    for argv in (["simulate", str(other), "--run", str(robot / "r20"), "--steps", "5"],
                 ["plot", str(other), "--run", str(robot / "r20"), "-o", str(tmp_path / "p.png")]):
        rc, out, err = run_cli(capsys, argv)
        one_error(rc, err, "--run", "a run of another system", "'robot'")
    assert not (tmp_path / "p.png").exists()


def test_reader_takes_eta_from_the_run(robot, capsys):
    """The run at η = 0.05 is read without --eta (it was refused: "pass the same --eta")."""
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--run", str(robot / "r40"), "--steps",
                                    "5", "--samples", "2"])
    assert rc == 0, err
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--run", str(robot / "r40"), "--eta",
                                    "0.05", "--steps", "5"])
    assert rc == 0, err


def test_legacy_run_without_manifest(robot, tmp_path, capsys):
    d = copy_run(robot, tmp_path)
    (d / "manifest.json").unlink()
    rc, out, err = run_cli(capsys, ["scots-export", str(d), "-o", str(tmp_path / "s")])
    one_error(rc, err, "no manifest.json")


# -- corrupt files, every reader ----------------------------------------------------------------------
def _truncate(p):
    p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])


def _garbage(p):
    p.write_bytes(b"\x00garbage\xff" * 10)


def _npz(p, **arrays):
    with open(p, "wb") as fh:
        np.savez(fh, **arrays)


def _meta_of(p):
    with np.load(p) as z:
        return json.loads(str(z["meta"])), {k: z[k] for k in z.files if k != "meta"}


def _table_float(p):
    meta, a = _meta_of(p)
    _npz(p, meta=json.dumps(meta), table=a["table"].astype(float))


def _table_short(p):
    meta, a = _meta_of(p)
    _npz(p, meta=json.dumps(meta), table=a["table"][:-7])


def _table_index(p):
    meta, a = _meta_of(p)
    t = a["table"].copy()
    t[3] = 99
    _npz(p, meta=json.dumps(meta), table=t)


def _sets_negative_grid(p):
    meta, a = _meta_of(p)
    meta["grid"]["n"] = [-20, 20]
    _npz(p, meta=json.dumps(meta), **a)


def _sets_short(p):
    meta, a = _meta_of(p)
    _npz(p, meta=json.dumps(meta), **{k: v[:100] for k, v in a.items()})


def _sets_dtype(p):
    meta, a = _meta_of(p)
    _npz(p, meta=json.dumps(meta), **{k: v.astype(np.int8) for k, v in a.items()})


def _meta_not_json(p):
    _, a = _meta_of(p)
    _npz(p, meta="{not json", **a)


def _summary_list(p):
    p.write_text("[1, 2, 3]")


def _directory(p):
    p.unlink()
    p.mkdir()


CORRUPTIONS = [
    ("controller.npz", _truncate, "controller.npz"), ("controller.npz", _garbage, "controller.npz"),
    ("controller.npz", _table_float, "dtype float64"),
    ("controller.npz", _table_short, "too short"), ("controller.npz", _table_index, "99"),
    ("sets.npz", _truncate, "sets.npz"), ("sets.npz", _sets_negative_grid, "positive integers"),
    ("sets.npz", _sets_short, "shape (100,)"), ("sets.npz", _sets_dtype, "dtype int8"),
    ("sets.npz", _meta_not_json, "not JSON"), ("sets.npz", _directory, "sets.npz"),
]


@pytest.mark.parametrize("reader", ["simulate", "plot", "scots-export"])
@pytest.mark.parametrize("name,damage,words", CORRUPTIONS,
                         ids=[f"{c[0]}-{c[1].__name__}" for c in CORRUPTIONS])
def test_corrupt_run_file(robot, tmp_path, capsys, reader, name, damage, words):
    """Every reader: exit 2 naming the file — both when the manifest catches the change, and
    when the hashes were recomputed (the loaders check content themselves)."""
    d = copy_run(robot, tmp_path)
    damage(d / name)
    argv = {"simulate": ["simulate", ROBOT, "--run", str(d), "--steps", "5"],
            "plot": ["plot", ROBOT, "--run", str(d), "-o", str(tmp_path / "p.png")],
            "scots-export": ["scots-export", str(d), "-o", str(tmp_path / "s")]}[reader]
    rc, out, err = run_cli(capsys, argv)
    one_error(rc, err, name)
    if (d / name).is_file():
        reseal(d)
        rc, out, err = run_cli(capsys, argv)
        one_error(rc, err, name, words)
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "s").exists()


@pytest.mark.parametrize("damage,words", [
    (_summary_list, "summary.json"), (lambda p: p.unlink(), "summary.json"),
])
def test_corrupt_summary_open_run(robot, tmp_path, damage, words):
    from satsynth.formats.manifest import open_run
    d = copy_run(robot, tmp_path)
    damage(d / "summary.json")
    with pytest.raises(SpecError, match=words):
        open_run(d).summary()


@pytest.mark.parametrize("text,words", [
    ("[]", "not an object"), ("{", "not JSON"), ('{"format": "satsynth-run", "version": 9}',
                                                  "newer"),
    ('{"format": "satsynth-run", "version": 1, "files": {"../x": {}}}', "plain file name"),
    ('{"format": "other"}', "expected 'satsynth-run'"),
])
def test_corrupt_manifest(robot, tmp_path, capsys, text, words):
    d = copy_run(robot, tmp_path)
    (d / "manifest.json").write_text(text)
    rc, out, err = run_cli(capsys, ["scots-export", str(d), "-o", str(tmp_path / "s")])
    one_error(rc, err, "manifest.json", words)
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--run", str(d), "--steps", "3"])
    one_error(rc, err, "manifest.json", words)


def test_run_dir_is_a_file(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("x")
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--run", str(f)])
    one_error(rc, err, "--run", "is a file")
    rc, out, err = run_cli(capsys, ["scots-export", str(f), "-o", str(tmp_path / "s")])
    one_error(rc, err, "RUNDIR", "is a file")


def test_load_abstraction_checks_content(robot, tmp_path):
    p = tmp_path / "a.npz"
    shutil.copy(robot / "r20" / "abstraction.npz", p)
    meta, a = _meta_of(p)
    a["fo_lo"] = a["fo_lo"].copy()
    a["fo_lo"][5, 0] = -3
    _npz(p, meta=json.dumps(meta), **a)
    with pytest.raises(SpecError, match="outside the grid"):
        runs.load_abstraction(p)
    meta["n_cells"] = "many"
    _npz(p, meta=json.dumps(meta), **a)
    with pytest.raises(SpecError, match="n_cells"):
        runs.load_abstraction(p)


# -- abstraction-run and scots-import: their inputs ---------------------------------------------------
def _json_gz(tmp_path, truncate=False):
    p = tmp_path / "a.json.gz"
    assert main(["abstraction-export", ROBOT, "--eta", "0.25", "-o", str(p)]) == 0
    if truncate:
        p.write_bytes(p.read_bytes()[:200])
    return p


@pytest.mark.parametrize("make,words", [
    (lambda t: _json_gz(t, truncate=True), "gzip"),
    (lambda t: (t / "a.json").write_text("[1, 2]") and t / "a.json", "not an object"),
    (lambda t: (t / "a.json").write_text('{"format": "satsynth-abstraction-json", "version": 1,'
                                         ' "n_cells": "x"}') and t / "a.json", "n_cells"),
    (lambda t: (t / "a.json").write_bytes(b"\xff\xfe\x00") and t / "a.json", "not JSON"),
    (lambda t: (t / "a.json").mkdir() or t / "a.json", "is a directory"),
    (lambda t: (t / "a.json").write_text(json.dumps(
        {"format": "satsynth-abstraction-json", "version": 1, "n_cells": 2, "n_inputs": 1,
         "grid": None, "b_under": [[1]], "f_over": {}, "f_under": {}})) and t / "a.json",
     "b_under"),
])
def test_abstraction_run_corrupt_input(tmp_path, capsys, make, words):
    p = make(tmp_path)
    rc, out, err = run_cli(capsys, ["abstraction-run", str(p), "--out", str(tmp_path / "r")])
    one_error(rc, err, str(p), words)
    assert not (tmp_path / "r").exists()


def test_abstraction_run_writes_a_verified_run(tmp_path):
    from satsynth.formats.manifest import open_run
    p = _json_gz(tmp_path)
    assert main(["abstraction-run", str(p), "--out", str(tmp_path / "r")]) == 0
    run = open_run(tmp_path / "r")
    assert run.manifest["spec"]["kind"] == "abstraction" and run.grid.n == (8, 8)


@pytest.mark.parametrize("content,words", [
    (b"\x89PNG\r\n\x1a\n\x00\x00binary", "binary"), (b"\xff\xfe#SCOTS", "not a text file"),
    (b"#SCOTS:v0.2\n#TYPE:UNIFORMGRID\n#MEMBER:DIM\ntwo\n", "DIM"),
    (b"#SCOTS:v0.2\n#TYPE:UNIFORMGRID\n#MEMBER:DIM\n1\n#VECTOR:ETA\n#BEGIN:x\n", "#BEGIN"),
    (b"#SCOTS:v0.2\n#TYPE:WINNINGDOMAIN\n#MATRIX:DATA\n#BEGIN:3 1\n0 9\n", "#END"),
])
def test_scots_import_corrupt(tmp_path, capsys, content, words):
    p = tmp_path / "c.scs"
    p.write_bytes(content)
    rc, out, err = run_cli(capsys, ["scots-import", str(p), "-o", str(tmp_path / "i")])
    one_error(rc, err, str(p), words)
    assert not (tmp_path / "i").exists()
    p.unlink()
    p.mkdir()
    rc, out, err = run_cli(capsys, ["scots-import", str(p), "-o", str(tmp_path / "i")])
    one_error(rc, err, "is a directory")


def test_scots_import_input_id_out_of_range(tmp_path, capsys):
    from support import DATA
    text = (DATA / "scots_controller_vector.scs").read_text()
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("#BEGIN:") and " 1" in ln
             and lines[i - 1] == "#MATRIX:DATA")
    lines[k + 1] = lines[k + 1].split()[0] + " 77"
    p = tmp_path / "c.scs"
    p.write_text("\n".join(lines) + "\n")
    rc, out, err = run_cli(capsys, ["scots-import", str(p), "-o", str(tmp_path / "i")])
    one_error(rc, err, "input id 77")


# -- no partial output after refusing ---------------------------------------------------------------
def test_scots_export_unknown_set_writes_nothing(robot, tmp_path, capsys):
    """`scots-export --sets banana` wrote grid.scs before refusing."""
    rc, out, err = run_cli(capsys, ["scots-export", str(robot / "r20"), "-o", str(tmp_path / "s"),
                                    "--sets", "w_under,banana"])
    one_error(rc, err, "--sets", "banana")
    assert not (tmp_path / "s").exists()


def test_export_bad_varmap_writes_nothing(tmp_path, capsys):
    """`export --varmap BADPATH` left the formula file behind (and was an internal error)."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, out, err = run_cli(capsys, ["export", ROBOT, "--eta", "0.25", "--what", "w_over", "-o",
                                    str(tmp_path / "f.cnf"), "--varmap", str(blocker / "vm.json")])
    one_error(rc, err, "--varmap", "is a file")
    assert not (tmp_path / "f.cnf").exists()
    rc, out, err = run_cli(capsys, ["export", ROBOT, "--eta", "0.25", "--what", "w_over", "-o",
                                    str(tmp_path / "f.cnf"), "--varmap", str(tmp_path / "f.cnf")])
    one_error(rc, err, "--varmap", "also given as -o")
    assert main(["export", ROBOT, "--eta", "0.25", "--what", "w_over", "-o",
                 str(tmp_path / "f.cnf"), "--varmap", str(tmp_path / "vm.json")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.cnf", "file", "vm.json"]


def test_abstraction_json_gz_roundtrip_atomic(tmp_path):
    p = _json_gz(tmp_path)
    with gzip.open(p, "rt") as fh:
        assert json.load(fh)["n_cells"] == 64
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.json.gz"]
