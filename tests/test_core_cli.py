"""`satsynth run / simulate / plot` end to end, and the file formats reading back identically."""
from __future__ import annotations

import json

import numpy as np
import pytest

from satsynth.formats import runs
from satsynth.synthesis import pipeline
from satsynth.cli import main

from support import EXAMPLES, example_run, load_example

KEYS = {"cells", "b_under", "b_over", "w_under", "w_over", "ratio", "worst_case", "l_over",
        "backend", "times", "peak_memory_mb"}


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robot")
    rc = main(["run", str(EXAMPLES / "robot.toml"), "--out", str(out), "-q"])
    assert rc == 0
    return out


def test_summary_json(robot_run):
    s = json.loads((robot_run / "summary.json").read_text())
    assert KEYS <= set(s)
    assert {"abstraction", "w_over", "w_under"} <= set(s["times"])
    assert all(isinstance(v, (int, float)) and v >= 0 for v in s["times"].values())
    assert s["backend"] == "explicit"
    assert s["peak_memory_mb"] > 0
    # robot at η = 0.1 (see test_core_examples.test_robot_geometry)
    assert (s["cells"], s["b_under"], s["b_over"], s["worst_case"]) == (376, 16, 25, 0)
    assert s["ratio"] == pytest.approx(s["w_under"] / s["w_over"])
    assert s["eta"] == [0.1, 0.1] and s["grid_n"] == [20, 20]


def test_sets_and_controller_read_back_identically(robot_run):
    _, r = example_run("robot")
    sets, grid = runs.load_sets(robot_run / "sets.npz")
    assert grid == r.abstraction.grid
    for k in ("b_under", "b_over", "w_under", "w_over", "l_over", "worst_case"):
        assert sets[k].dtype == bool
        assert np.array_equal(sets[k], r.sets[k]), k
    c = runs.load_controller(robot_run / "controller.npz")
    assert np.array_equal(c.table, r.controller.table)
    assert c.grid == r.controller.grid
    assert c.inputs == r.controller.inputs
    assert c([1.05, 0.35]) == r.controller([1.05, 0.35])


def test_save_load_roundtrip_all_formats(tmp_path):
    """save_run / save_abstraction then load: equal arrays, equal grids, same solution."""
    s = load_example("dubins", [0.25])
    r = pipeline.run(s, extras=False)
    runs.save_run(r, tmp_path, save_abstraction_file=True)
    a = runs.load_abstraction(tmp_path / "abstraction.npz")
    b = r.abstraction
    assert a.grid == b.grid and a.n_inputs == b.n_inputs
    for x, y in ((a.f_over, b.f_over), (a.f_under, b.f_under)):
        assert np.array_equal(x.lo, y.lo) and np.array_equal(x.hi, y.hi)
        assert np.array_equal(x.sink, y.sink)
    assert np.array_equal(a.phi_lo, b.phi_lo, equal_nan=True)
    r2 = pipeline.synthesize(a, extras=False)
    for k in r.sets:
        assert np.array_equal(r2.sets[k], r.sets[k]), k
    # exact rational grid bounds survive (−π as the double's exact rational)
    assert a.grid.lo[2] == b.grid.lo[2]


def test_finite_roundtrip(tmp_path):
    from satsynth.abstraction import load
    a = load(EXAMPLES / "two-cell.toml")
    runs.save_abstraction(a, tmp_path / "a.npz")
    b = runs.load_abstraction(tmp_path / "a.npz")
    assert b.cell_names == ["q0", "q1"] and b.grid is None
    assert np.array_equal(pipeline.synthesize(b).sets["w_under"], [True, True])


def test_load_wrong_file_is_spec_error(tmp_path, robot_run):
    from satsynth.errors import SpecError
    with pytest.raises(SpecError):
        runs.load_controller(robot_run / "sets.npz")
    with pytest.raises(SpecError):
        runs.load_sets(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(SpecError):
        runs.load_sets(tmp_path / "junk.npz")


def test_run_prints_summary(tmp_path, capsys):
    rc = main(["run", str(EXAMPLES / "dubins-paper.toml"), "--eta", "0.2", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "W_under is EMPTY" in out           # SPEC §6.3: the tool must say it plainly
    assert "worst-case Büchi winning region is empty" in out
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["w_under"] == 0 and s["ratio"] == 0.0


def test_run_effective_eta_reported(tmp_path):
    """--eta 0.3 on [0,2]: n = ceil(6.67) = 7 cells of 2/7 (never larger than asked)."""
    assert main(["run", str(EXAMPLES / "robot.toml"), "--eta", "0.3", "--out", str(tmp_path),
                 "-q"]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["grid_n"] == [7, 7] and s["eta"] == [2 / 7, 2 / 7]


def test_cold_equals_warm(tmp_path):
    assert main(["run", str(EXAMPLES / "robot.toml"), "--out", str(tmp_path / "w"), "-q"]) == 0
    assert main(["run", str(EXAMPLES / "robot.toml"), "--cold", "--out", str(tmp_path / "c"),
                 "-q"]) == 0
    w, _ = runs.load_sets(tmp_path / "w" / "sets.npz")
    c, _ = runs.load_sets(tmp_path / "c" / "sets.npz")
    assert all(np.array_equal(w[k], c[k]) for k in w)


def test_simulate_from_run(robot_run, tmp_path, capsys):
    traj = tmp_path / "t.npz"
    rc = main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run), "--samples", "3",
               "--steps", "60", "--seed", "5", "--out", str(traj)])
    out = capsys.readouterr().out
    assert rc == 0 and "visits to B" in out
    d = np.load(traj)
    assert d["states"].shape == (61, 3, 2)
    assert list(d["status"]) == ["ok"] * 3
    sets, grid = runs.load_sets(robot_run / "sets.npz")
    cells = grid.cell_of(d["states"].reshape(-1, 2))
    assert sets["w_under"][cells].all()
    # seeded: the same command gives the same trajectories
    main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run), "--samples", "3",
          "--steps", "60", "--seed", "5", "--out", str(tmp_path / "t2.npz")])
    assert np.array_equal(np.load(tmp_path / "t2.npz")["states"], d["states"])


def test_simulate_given_x0_and_errors(robot_run, capsys):
    rc = main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run),
               "--x0", "0.3,0.3", "--x0", "1.95,0.05", "--steps", "10"])
    out = capsys.readouterr().out
    assert rc == 0 and "no-input" in out        # (1.95, 0.05) is not in W̲
    rc = main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run),
               "--x0", "0.9,0.8"])                # in the obstacle: no trajectory starts there
    assert (rc, capsys.readouterr().err) == (2, "satsynth: error: --x0: 0.9,0.8 is in "
                                             "obstacles[0] — give a start outside every obstacle\n")
    rc = main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run), "--x0", "1,2,3"])
    assert rc == 2 and "--x0" in capsys.readouterr().err
    rc = main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run), "--eta", "0.2"])
    err = capsys.readouterr().err     # η comes from the run: another --eta is refused
    assert rc == 2 and "--eta" in err and "the run's η [0.1, 0.1]" in err


def test_plot_writes_png(robot_run, tmp_path):
    png = tmp_path / "robot.png"
    assert main(["plot", str(EXAMPLES / "robot.toml"), "--run", str(robot_run), "-o", str(png),
                 "--trajectories", "2", "--steps", "40"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_plot_projection_and_empty_w_under(tmp_path, capsys):
    """dubins at η = 0.25 (3-D, projected; W̲ = ∅): the plot is still drawn."""
    png = tmp_path / "d.png"
    assert main(["plot", str(EXAMPLES / "dubins.toml"), "--eta", "0.25", "--dims", "0,2",
                 "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(EXAMPLES / "dubins.toml"), "--eta", "0.25", "--dims", "0,0",
                 "-o", str(png)]) == 2
    assert "--dims" in capsys.readouterr().err


def test_help_everywhere(capsys):
    for cmd in (["--help"], ["run", "--help"], ["simulate", "--help"], ["plot", "--help"]):
        assert main(cmd) == 0
    assert "usage" in capsys.readouterr().out


def test_simulate_zero_samples(robot_run, capsys):
    """--samples 0 is allowed (>= 0): an empty table, exit 0 (was an internal error: max() of
    an empty column)."""
    rc = main(["simulate", str(EXAMPLES / "robot.toml"), "--run", str(robot_run), "--samples", "0",
               "--steps", "5"])
    assert rc == 0 and "traj" in capsys.readouterr().out


def test_periodic_given_by_name(tmp_path):
    from satsynth.abstraction import load
    text = (EXAMPLES / "dubins.toml").read_text().replace("periodic = [2]", 'periodic = ["x3"]')
    p = tmp_path / "d.toml"
    p.write_text(text)
    assert load(p).periodic == (False, False, True)
