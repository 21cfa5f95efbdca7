"""What a hostile review of the merged issues 10–14 found (each case failed before its fix):
outputs that destroyed inputs, a --force that deleted foreign files, certificate values that
wrapped around int32, a run whose controller differs from its certificate, step-two files that
lie, imported runs that crashed readers, unguarded step-two simulations, folding that hid an
undefined subexpression."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from satsynth.cli import main

from support import EXAMPLES, one_error, reseal, run_cli

LINE = str(EXAMPLES / "line.toml")
SPIRAL = str(EXAMPLES / "spiral.toml")


@pytest.fixture(scope="module")
def line_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile") / "line1"
    assert main(["run", LINE, "--out", str(d), "-q"]) == 0
    return d


@pytest.fixture(scope="module")
def spiral_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile") / "spiral"
    assert main(["run", SPIRAL, "--eta", "0.1", "--probability", "--out", str(d), "-q"]) == 0
    return d


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def edit_npz(path: Path, **arrays) -> None:
    a = dict(np.load(path))
    a.update(arrays)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **a)


def test_checkpoint_never_destroys_an_input(line_run, tmp_path, capsys):
    spec = tmp_path / "l.toml"
    shutil.copy(LINE, spec)
    rc, _, err = run_cli(capsys, ["check", str(spec), "--run", str(line_run), "--no-dask", "--jobs",
                              "1", "--checkpoint", str(spec)])
    one_error(rc, err, "--checkpoint", "also an input")
    assert spec.read_text() == Path(LINE).read_text() and not (tmp_path / "l.toml.stale").exists()
    run = copy_run(line_run, tmp_path / "r")
    manifest = (run / "manifest.json").read_text()
    rc, _, err = run_cli(capsys, ["verify-reach", LINE, "--sample", "2", "--no-dask", "--jobs", "1",
                              "--checkpoint", str(run / "manifest.json")])
    one_error(rc, err, "--checkpoint", "inside the run directory")   # (issue 19 A2)
    assert (run / "manifest.json").read_text() == manifest
    other = tmp_path / "notes.json"
    other.write_text("{}")
    rc, _, err = run_cli(capsys, ["verify-reach", LINE, "--sample", "2", "--no-dask", "--jobs", "1",
                              "--checkpoint", str(other)])
    one_error(rc, err, "--checkpoint", "not a satsynth checkpoint")
    assert other.read_text() == "{}"
    rc, _, err = run_cli(capsys, ["verify-reach", LINE, "--sample", "2", "--no-dask", "--checkpoint",
                              str(tmp_path)])
    one_error(rc, err, "--checkpoint", "is a directory")


def test_force_never_deletes_a_file_that_is_not_the_runs(line_run, tmp_path, capsys):
    run = copy_run(line_run, tmp_path / "r")
    (run / "notes.txt").write_text("mine")
    rc, _, err = run_cli(capsys, ["run", LINE, "--out", str(run), "--force", "-q"])
    one_error(rc, err, "--out", "not part of the run", "notes.txt")
    assert (run / "notes.txt").read_text() == "mine"
    (run / "notes.txt").unlink()
    (run / "check-checkpoint.jsonl").write_text("")     # a run's own file: replaced with it
    assert run_cli(capsys, ["run", LINE, "--out", str(run), "--force", "-q"])[0] == 0


def test_certificate_values_outside_int32_are_refused(line_run, tmp_path, capsys):
    cert = tmp_path / "c.npz"
    shutil.copy(line_run / "certificate.npz", cert)
    t = np.load(cert)["table"].astype(np.int64)
    t[0] = 2 ** 32 + 2                     # wrapped to 2 by an int32 cast: "certified"
    edit_npz(cert, table=t)
    rc, _, err = run_cli(capsys, ["check", LINE, "--certificate", str(cert), "--no-z3"])
    one_error(rc, err, "table", str(2 ** 32 + 2))
    r = np.load(line_run / "certificate.npz")["rank"].copy()
    r[r >= 0] = -5
    edit_npz(cert, table=np.load(line_run / "certificate.npz")["table"], rank=r)
    rc, _, err = run_cli(capsys, ["check", LINE, "--certificate", str(cert), "--no-z3"])
    one_error(rc, err, "rank", "-5")


def test_check_run_refuses_a_controller_other_than_the_certificate(line_run, tmp_path, capsys):
    run = copy_run(line_run, tmp_path / "r")
    table = np.load(run / "controller.npz")["table"].copy()
    table[table >= 0] = 2                  # every W̲ cell moves right: not what was certified
    edit_npz(run / "controller.npz", table=table)
    reseal(run, ["controller.npz"])
    rc, _, err = run_cli(capsys, ["check", LINE, "--run", str(run), "--no-z3"])
    one_error(rc, err, "controller.npz", "differ from certificate.npz")


def test_probability_file_that_lies_is_refused(spiral_run, tmp_path, capsys):
    run = copy_run(spiral_run, tmp_path / "r")
    p = np.load(run / "probability.npz")
    c = p["controller"].copy()
    c[np.flatnonzero(c >= 0)[0]] = 99
    edit_npz(run / "probability.npz", controller=c)
    reseal(run, ["probability.npz"])
    rc, _, err = run_cli(capsys, ["simulate", SPIRAL, "--probability", "--run", str(run),
                              "--states", "3", "--runs", "2", "--horizon", "5"])
    one_error(rc, err, "probability.npz", "input 99")


def test_simulate_probability_guards(spiral_run, capsys):
    rc, _, err = run_cli(capsys, ["simulate", SPIRAL, "--probability", "--run", str(spiral_run),
                              "--states", "10", "--runs", "100000000000", "--horizon", "1"])
    one_error(rc, err, "--runs", "need about")
    rc, _, err = run_cli(capsys, ["simulate", SPIRAL, "--probability", "--run", str(spiral_run),
                              "--json"])
    one_error(rc, err, "--json")


def test_runs_imported_from_scots_can_be_simulated(tmp_path, capsys):
    out = tmp_path / "imp"
    assert run_cli(capsys, ["scots-import", str(EXAMPLES / "line-broken.scs"), "-o", str(out),
                        "--spec", LINE])[0] == 0
    rc, o, err = run_cli(capsys, ["simulate", LINE, "--run", str(out), "--steps", "3", "--samples",
                              "1"])
    assert rc == 0 and "W_over is unknown" in err, err
    import satsynth
    from satsynth.errors import SpecError
    with pytest.raises(SpecError, match="holds no summary.json"):
        satsynth.load_run(out)


def test_crosscheck_out_is_checked_before_the_work(capsys):
    rc, _, err = run_cli(capsys, ["crosscheck", LINE, "--backends", "explicit,sat", "--out", LINE])
    one_error(rc, err, "--out", "is a file")


def test_samples_too_many_names_samples(capsys):
    rc, _, err = run_cli(capsys, ["simulate", str(EXAMPLES / "robot.toml"), "--eta", "0.25",
                              "--samples", "1000000000000"])
    one_error(rc, err, "--samples", "need about")


def test_folding_does_not_hide_an_undefined_subexpression(tmp_path, capsys):
    text = Path(LINE).read_text()
    for body in ("x1 + u1 + 0*sqrt(x1 - 5)", "x1 + u1 + (1/(x1 - 0.5))*0",
                 "x1 + u1 + sqrt(x1 - 5) - sqrt(x1 - 5)"):
        spec = tmp_path / "z.toml"
        spec.write_text(text.replace('x1 = "x1 + u1"', f'x1 = "{body}"'))
        rc, _, err = run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "z"), "-q"])
        one_error(rc, err, "dynamics.x1", "not defined")
    spec.write_text(text.replace('x1 = "x1 + u1"', 'x1 = "x1 + u1 + 0*sin(x1)"'))   # total
    assert run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "ok"), "-q"])[0] == 0


def test_messages_say_what_differs_and_where(tmp_path, capsys):
    """A run of a spec that differs only in σ said "not of 'spiral-gauss'" of 'spiral-gauss'; a
    bad SCOTS grid vector named no file; a negative --memory-limit was an argparse error."""
    gauss = EXAMPLES / "spiral-gauss.toml"
    run = tmp_path / "g"
    assert main(["run", str(gauss), "--out", str(run), "-q"]) == 0
    other = tmp_path / "g2.toml"
    other.write_text(gauss.read_text().replace("sigma = [0.05, 0.05]", "sigma = [0.04, 0.05]"))
    assert "sigma = [0.04, 0.05]" in other.read_text()
    rc, _, err = run_cli(capsys, ["simulate", str(other), "--run", str(run)])
    one_error(rc, err, "--run", "another system", "its density differs")
    bad = tmp_path / "bad.scs"
    text = (EXAMPLES / "line-broken.scs").read_text()
    bad.write_text(text.replace("1.15\n", "1.17\n", 1))
    rc, _, err = run_cli(capsys, ["check", LINE, "--scots", str(bad), "--no-z3"])
    one_error(rc, err, str(bad), "UPPER_RIGHT")
    rc, _, err = run_cli(capsys, ["run", LINE, "--memory-limit", "-5G", "--out", str(tmp_path / "m")])
    one_error(rc, err, "--memory-limit", "not a size")


def test_controller_of_a_state_of_the_wrong_arity(line_run):
    import satsynth
    from satsynth.errors import SpecError
    c = satsynth.load_run(line_run).controller
    assert c([0.85]) is not None                     # the target cell [0.8, 0.9] is in W̲
    with pytest.raises(SpecError, match="2 coordinates for a 1-dimensional state"):
        c([0.3, 0.3])


def test_simulate_run_uses_the_step_two_controller_outside_w_under(spiral_run, capsys):
    """Issue 13 §5: with several inputs, outside W̲ the step-two controller when present. A run
    directory's probability.npz was not read by `simulate --run` (every such state: no-input)."""
    import satsynth
    r = satsynth.load_run(spiral_run)
    v, w = r.probability.v_lower, r.sets["w_under"]
    cell = int(np.flatnonzero((v > 0) & ~w)[0])
    lo, hi = r.abstraction.grid.cell_box(np.array([cell]))
    x0 = ",".join(f"{c:.6f}" for c in ((lo + hi) / 2)[0])
    rc, out, err = run_cli(capsys, ["simulate", SPIRAL, "--run", str(spiral_run), "--x0", x0,
                                "--steps", "5", "--json"])
    assert rc == 0, err
    traj = json.loads(out)["trajectories"][0]
    assert traj["steps"] > 0 and traj["status"] != "no-input", traj


def test_plot_estimates_memory_first_and_needs_a_file_name(tmp_path, capsys):
    robot = str(EXAMPLES / "robot.toml")
    rc, _, err = run_cli(capsys, ["plot", robot, "-o", str(tmp_path / "s.png"), "--eta", "1e-7"])
    one_error(rc, err, "--eta", "of memory", "or coarser")        # was a generic out-of-memory
    rc, _, err = run_cli(capsys, ["plot", robot, "-o", str(tmp_path / ".png"), "--eta", "0.25"])
    one_error(rc, err, "-o", "no name before the suffix")        # wrote .png.png
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux's /proc")
def test_an_output_where_nothing_can_be_created_is_refused_before_the_work(capsys):
    """As root `os.access` says /proc is writable: the run was computed, then the write failed."""
    rc, out, err = run_cli(capsys, ["run", LINE, "--out", "/proc/satsynth-out"])
    one_error(rc, err, "--out", "nothing can be created in /proc")
    assert "W_under" not in out                                   # refused before the work
    rc, _, err = run_cli(capsys, ["export", LINE, "--what", "w_over", "-o", "/proc/x.cnf"])
    assert rc == 2 and "-o" in err
