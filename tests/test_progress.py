"""Progress on stderr (tqdm), logging, and the command line's global options (issue 13 §2)."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from satsynth import cli
from satsynth.cli.common import Progress
from satsynth.cli.main import join_negative_values

from support import EXAMPLES

ROBOT = str(EXAMPLES / "robot.toml")


def test_progress_call_shapes_draw_on_stderr(capsys):
    """The call shapes of the hand-written class it replaces: bar(label) → update(done, total),
    fixpoint(name, outer, inner, size), done()."""
    p = Progress(enabled=True, interval=0)
    update = p.bar("abstraction")
    for k in range(0, 11):
        update(k, 10)
    p.fixpoint("w_over", 1, 3, 120)
    p.fixpoint("w_over", 2, 7, 118)
    p.done()
    err = capsys.readouterr().err
    assert "abstraction" in err and "10/10" in err
    assert "w_over" in err and "outer 2, inner 7, |Z| = 118" in err


def test_progress_is_silent_off_a_terminal_and_when_disabled(capsys):
    for p in (Progress(), Progress(enabled=False)):     # capsys' stderr is no terminal
        p.bar("abstraction")(5, 10)
        p.fixpoint("w_over", 1, 3, 120)
        p.done()
    assert capsys.readouterr().err == ""


@pytest.fixture
def tty(monkeypatch):
    """Make the captured stderr claim to be a terminal, and redraw on every report (the
    examples here take well under the refresh interval)."""
    from satsynth.cli import common
    from satsynth.synthesis import fixpoints
    monkeypatch.setattr(common, "stderr_is_terminal", lambda: True)
    monkeypatch.setattr(common, "REFRESH_SECONDS", 0.0)
    monkeypatch.setattr(fixpoints, "PROGRESS_INTERVAL", 0.0)


def test_run_shows_every_phase_on_a_terminal(tty, tmp_path, capsys):
    assert cli.main(["run", ROBOT, "--out", str(tmp_path), "--backend", "sat"]) == 0
    err = capsys.readouterr().err
    for phase in ("abstraction", "w_over", "w_under", "worst_case_buchi", "outer", "inner",
                  "|Z| ="):
        assert phase in err, phase


def test_quiet_draws_nothing_even_on_a_terminal(tty, tmp_path, capsys):
    assert cli.main(["run", ROBOT, "--out", str(tmp_path), "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out == ""


def test_z3_proofs_and_simulate_show_progress(tty, capsys):
    assert cli.main(["verify-reach", ROBOT, "--sample", "3", "--jobs", "1"]) == 0
    assert "z3 proofs" in capsys.readouterr().err
    assert cli.main(["simulate", ROBOT, "--samples", "2", "--steps", "20"]) == 0
    assert "simulate" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["-v", "run", ROBOT], ["run", ROBOT, "-v"],
                                  ["run", ROBOT, "--log-level", "info"],
                                  ["--log-level", "INFO", "run", ROBOT]])
def test_verbosity_before_or_after_the_command(argv, tmp_path, capsys):
    """`satsynth run … -v` was rejected; now -v and --log-level work on either side, logging
    through the package's logger (satsynth.synthesis)."""
    assert cli.main(argv + ["--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "satsynth.synthesis: w_over: start" in err


def test_default_is_quiet_logging_and_vv_is_debug(tmp_path, capsys):
    assert cli.main(["run", ROBOT, "--out", str(tmp_path)]) == 0
    assert "satsynth.synthesis" not in capsys.readouterr().err
    assert cli.main(["run", ROBOT, "-vv", "--out", str(tmp_path), "--force"]) == 0
    import logging
    assert logging.getLogger("satsynth").level == logging.DEBUG
    assert cli.main(["run", ROBOT, "--log-level", "nope"]) == 2


def test_negative_start_points(tmp_path, capsys):
    """`--x0 -1,-2.5` was read as an option; several --x0, negative or not, are accepted."""
    assert join_negative_values(["simulate", "s", "--x0", "-1,-2.5", "--x0", "0.5,1"]) == \
        ["simulate", "s", "--x0=-1,-2.5", "--x0", "0.5,1"]
    traj = tmp_path / "t.npz"
    assert cli.main(["simulate", str(EXAMPLES / "vanderpol.toml"), "--eta", "0.25",
                     "--x0", "-1,-2.5", "--x0", "-0.5,0.5", "--steps", "5",
                     "--out", str(traj)]) == 0
    out = capsys.readouterr().out
    d = np.load(traj)
    assert np.allclose(d["states"][0], [[-1, -2.5], [-0.5, 0.5]])
    # an autonomous system simulates everywhere and says where the state was
    assert "autonomous system (one input): simulated everywhere" in out
    assert list(d["status"]) == ["ok", "ok"]
    assert "trajectory 0: ran all 5 steps, ending outside W_over" in out or \
        "trajectory 0: ran all 5 steps, ending in W_over \\ W_under" in out
