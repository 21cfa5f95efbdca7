"""Step two through the command line and its file (SPEC §9): ``run --probability``,
``probability.npz`` (written from save_run, checked on read), ``simulate --probability``
against the bound, the summary's "not informative" line, and every bad input → exit 2."""
from __future__ import annotations

import io
import json

import numpy as np
import pytest

from satsynth.cli.common import print_probability
from satsynth.cli.main import main
from satsynth.errors import SpecError
from satsynth.formats.probability import load_probability, save_probability
from satsynth.formats.runs import load_sets
from satsynth.synthesis import pipeline
from satsynth.synthesis.controller import Controller
from satsynth.synthesis.reach_check import reach_frequency, start_states

from support import EXAMPLES, example_run, run_cli


@pytest.fixture(scope="module")
def spiral_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("spiral")
    rc = main(["run", str(EXAMPLES / "spiral.toml"), "--eta", "0.1", "--probability",
               "--out", str(out), "-q"])
    assert rc == 0
    return out


def test_run_writes_probability_npz(spiral_run):
    pr, grid = load_probability(spiral_run / "probability.npz")
    sets, sgrid = load_sets(spiral_run / "sets.npz")
    assert grid == sgrid and pr.v_lower.shape == (grid.size,) and pr.v_lower.dtype == np.float64
    assert (pr.v_lower[sets["w_under"]] == 1).all() and (pr.v_lower[sets["l_over"]] == 0).all()
    assert pr.table.dtype == np.int32 and ((pr.table >= 0) == ((pr.v_lower > 0) & ~sets["w_under"])).all()
    s = json.loads((spiral_run / "summary.json").read_text())["probability"]
    assert s["density"]["density"] == "uniform" and s["iterations"] == pr.iterations
    assert s["converged"] and s["residual"] < s["tolerance"] == 1e-6
    assert s["band_cells"] > 0 and 0 < s["quantiles_band"]["q50"] < 1 and s["informative"]
    assert s["noise_width_in_cells"] == [2.0, 2.0]


def test_summary_printed():
    s, r = example_run("spiral", [0.1])
    pipeline.step_two(r, s.noise_model)
    buf = io.StringIO()
    print_probability(r.summary()["probability"], buf)
    text = buf.getvalue()
    assert "iterations" in text and "residual" in text and "V >= 0.9" in text
    assert "NOT informative" not in text


def test_not_informative_is_said_plainly():
    p = {"density": {"density": "uniform"}, "iterations": 3, "max_iterations": 10,
         "residual": 1e-7, "converged": True, "tolerance": 1e-6, "band_cells": 10,
         "cells_v_positive": 2, "volume_v_ge_0.5": 0.0, "volume_v_ge_0.9": 0.0,
         "quantiles_band": {"q10": 0.0, "q25": 0.0, "q50": 0.004, "q75": 0.01, "q90": 0.05},
         "informative": False, "noise_width_in_cells": [2.0, 2.0]}
    buf = io.StringIO()
    print_probability(p, buf)
    assert "NOT informative" in buf.getvalue() and "eta is too coarse for the noise" in buf.getvalue()


def test_probability_file_is_checked(tmp_path, spiral_run):
    pr, grid = load_probability(spiral_run / "probability.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an npz at all")
    with pytest.raises(SpecError):
        load_probability(bad)
    pr.v_lower = pr.v_lower.copy()
    pr.v_lower[0] = 1.5
    save_probability(pr, grid, tmp_path / "p.npz")
    with pytest.raises(SpecError, match="not a probability"):
        load_probability(tmp_path / "p.npz")
    np.savez(tmp_path / "other.npz", meta=json.dumps({"format": "satsynth-sets"}),
             v_lower=pr.v_lower, controller=pr.table)
    with pytest.raises(SpecError):
        load_probability(tmp_path / "other.npz")


def test_simulate_probability_cli(capsys, spiral_run):
    rc, out, err = run_cli(capsys, ["simulate", str(EXAMPLES / "spiral.toml"), "--eta", "0.1",
                                    "--probability", "--run", str(spiral_run), "--states", "40",
                                    "--runs", "100"])
    assert rc == 0, err
    assert "below V - 3 sigma: 0.00%" in out and "frequency" in out


def test_frequency_is_not_below_the_bound():
    """The closed loop from 150 states of the band (noise from the declared density): the
    fraction of states whose frequency falls below V − 3σ is ≈ 0, for both densities."""
    for name in ("spiral", "spiral-gauss"):
        s, r = example_run(name, [0.1])
        pr = pipeline.step_two(r, s.noise_model)
        x0 = start_states(s, pr.v_lower, 150, np.random.default_rng(3))
        chk = reach_frequency(s, r.controller, r.sets["w_under"], pr.v_lower, x0, runs=200,
                              horizon=500, seed=5)
        assert chk.below.sum() <= 1, chk.summary()
        assert chk.unfinished == 0 and chk.frequency.mean() >= chk.v.mean()
        assert ((chk.v > 0.05) & (chk.v < 0.95)).sum() > 20    # the comparison bites


def test_reach_table_makes_the_controller_defined_on_v_positive():
    s, r = example_run("spiral", [0.1])
    ctrl = Controller(r.controller.grid, r.controller.inputs, r.controller.table)
    pr = pipeline.step_two(r, s.noise_model)
    ids = np.flatnonzero(pr.table >= 0)[:20]
    pts = s.grid.cell_center(ids)
    assert (ctrl.input_index(pts) == -1).all()      # without step two: no input there
    assert (r.controller.input_index(pts) == pr.table[ids]).all()
    assert np.array_equal(r.controller.reach_domain, r.sets["w_under"] | (pr.v_lower > 0))


BAD = [
    ('[noise]\nlo = [-0.1, -0.1]\nhi = [0.1, 0.1]\ndensity = "gaussian"', [], "noise.density"),
    ('[noise]\nlo = [-0.1, -0.1]\nhi = [0.1, 0.1]\nsigma = [0.05, 0.05]', [], "noise.sigma"),
    ('[noise]\nlo = [-0.1, -0.1]\nhi = [0.1, 0.1]\ndensity = "truncated-normal"\n'
     'sigma = [0.05, 0]', [], "noise.sigma[1]"),
    ('[noise]\nlo = [-0.1, -0.1]\nhi = [0.1, 0.1]\ndensity = "truncated-normal"', [],
     "noise.sigma"),
    (None, ["--tolerance", "0"], "--tolerance"),
    (None, ["--tolerance", "1"], "--tolerance"),
    (None, ["--tolerance=-1e-3"], "--tolerance"),
    (None, ["--max-iterations", "0"], "--max-iterations"),
]


@pytest.mark.parametrize("noise,extra,field", BAD)
def test_bad_input_exit_2(tmp_path, capsys, noise, extra, field):
    text = (EXAMPLES / "spiral.toml").read_text()
    if noise is not None:
        start = text.index("[noise]")
        end = text.index("[target]")
        text = text[:start] + noise + "\n\n" + text[end:]
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    rc, out, err = run_cli(capsys, ["run", str(spec), "--eta", "0.25", "--probability",
                                    "--out", str(tmp_path / "o"), "-q", *extra])
    assert rc == 2, err
    line = err.strip().splitlines()
    assert len(line) == 1 and line[0].startswith(f"satsynth: error: {field}:"), err


def test_finite_without_probabilities_exit_2(capsys, tmp_path):
    rc, _, err = run_cli(capsys, ["run", str(EXAMPLES / "two-cell.toml"), "--probability",
                                  "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2 and err.startswith("satsynth: error: --probability:"), err


def test_finite_with_bad_probabilities_exit_2(capsys, tmp_path):
    spec = tmp_path / "f.toml"
    spec.write_text('kind = "finite"\ncells = ["q0", "q1"]\ntarget = ["q1"]\n'
                    '[[transitions]]\ncell = "q0"\nf_over = ["q0", "q1"]\nf_under = ["q0", "q1"]\n'
                    'p_lo = [0, 0.5]\np_hi = [0.4, 0.9]\n')
    rc, _, err = run_cli(capsys, ["run", str(spec), "--probability", "-q",
                                  "--out", str(tmp_path / "o")])
    assert rc == 2 and "p_lo[0]" in err and "f_under" in err, err
