"""What a new user found on a4ba6a0, one test per finding (each failed before its fix).

* ``satsynth run ... | head -1``: the reader of stdout leaving early lost the run (an internal
  error on the first write after, exit 1, no run directory). Now the work goes on, the rest of
  the output is dropped and the exit status is the run's own (:mod:`satsynth.cli.closed_stdout`).
* Ctrl-C during ``check`` with the default Dask LocalCluster: after ``satsynth: interrupted``
  every worker printed its own KeyboardInterrupt traceback, the scheduler and the atexit
  cluster close theirs. The workers now ignore SIGINT (forked from a fork server started with
  it ignored) and the cluster closes with distributed's loggers silenced.
* A refinement that stopped early by ``--refine-until`` or with nothing left to split said
  nothing (``refine.stopped`` null): both now say why, as the caps did.
* Messages on bad input that named the wrong reason: an obstacle overlapping the region's edge
  ("is outside"), an absolute automaton path ("outside the spec file's directory"), an HOA
  ``AP:`` with fewer names than it declares ("the header item ends too early"), ``check --run``
  on a ``scots-import`` directory ("rerun the command that writes certificate.npz").
* ``simulate --x0 5,5`` (outside the region) ran 0 steps and exited 0: a start outside the
  region or in an obstacle is refused, exit 2, naming ``--x0`` and the region's bounds.
* ``plot -o /tmp/d/plots/`` (a directory not there yet) wrote ``/tmp/d/plots.png``: a path
  ending in ``/`` is a directory, as an existing one is (``DIR/NAME.png``); an output *file*
  option given one is refused, as an existing directory is.
* ``satsynth -q crosscheck`` still printed ``crosscheck: running backend ...``; and its table
  did not list the product sets it compares (a product run's): now it does, in the JSON too.
* Quantiles of the lower bound V printed rounded to nearest: ``q90 0.5000`` next to ``volume
  with V >= 0.5: 0`` (V = 0.49999999999999156). A printed bound is rounded down now.
* A re-``check`` that reused its checkpoint printed the same ``boxes HOLDS N z3 queries`` as
  the first: it now says how many of them were read from the checkpoint (also in --json).
* ``simulate`` on a product run showed "visits to B 0" for every trajectory: a product run has
  no B (its acceptance is the automaton's priorities, already in the table): no such column.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from satsynth.abstraction.finite import load
from satsynth.model.literals import floor_text
from satsynth.synthesis.refine import refine_run

from support import EXAMPLES, ROOT, TWO_D, load_example, run_cli


def _satsynth(argv, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "satsynth", *map(str, argv)], env=env,
                          cwd=ROOT, timeout=120, **kw)


def test_closed_stdout_keeps_the_run(tmp_path):
    """stdout is a pipe whose reader has already gone: every write fails with EPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        r = _satsynth(["run", EXAMPLES / "robot.toml", "--refine", "1", "--out", tmp_path / "r"],
                      stdout=write_end, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write_end)
    assert (r.returncode, r.stderr) == (0, "")
    assert (tmp_path / "r" / "manifest.json").is_file()


def test_a_closed_fd_1_is_not_wrapped():
    """Started with fd 1 closed (``>&-``), Python's stdout is None: the wrapper must leave it
    so (argparse then writes --help to stderr, a bad input is still its one line, exit 2)."""
    bad = _satsynth(["run", "/nonexistent.toml"], stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE, text=True, close_fds=True,
                    preexec_fn=lambda: os.close(1))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    helped = _satsynth(["--help"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                       preexec_fn=lambda: os.close(1))
    assert helped.returncode == 0 and "Traceback" not in helped.stderr


def _default_sigint() -> None:
    """In the child before exec: SIGINT at its default, as a terminal's foreground job has it
    (a disposition of SIG_IGN is inherited, and Python then installs no KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_a_dask_check_is_one_line(tmp_path):
    """SIGINT to the whole process group (as a terminal's Ctrl-C) once proofs are arriving
    (η = 0.025: the check takes ≈ 13 s). The child starts with SIGINT at its default: run in
    a background job (``pytest … &``) the test process ignores SIGINT, the child inherits
    that, Python installs no KeyboardInterrupt, and the check ran to its end (exit 0)."""
    run, ck = tmp_path / "sp", tmp_path / "sp" / "check-checkpoint.jsonl"
    assert _satsynth(["-q", "run", EXAMPLES / "spiral.toml", "--eta", "0.025", "--out",
                      run]).returncode == 0
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "satsynth", "check", str(EXAMPLES / "spiral.toml"),
                          "--run", str(run), "--jobs", "2"], env=env, cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 60
    while not (ck.is_file() and ck.stat().st_size) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert (p.returncode, err) == (130, "satsynth: interrupted\n")


def test_refine_until_says_why_it_stopped():
    rr = refine_run(load_example("robot", [0.2]), 6, until=0.5)
    gain = 100 * (rr.rounds[2].ratio - rr.rounds[1].ratio)
    assert len(rr.rounds) == 3 and gain < 0.5
    assert rr.stopped == (f"the ratio rose {gain:.2f} points this round, less than "
                          "--refine-until 0.5")
    assert rr.summary()["refine"]["stopped"] == rr.stopped


def test_refine_with_nothing_to_split_says_why(tmp_path):
    """Everything is the target and the dynamics keep every cell inside: W_under = W_over."""
    spec = tmp_path / "all.toml"
    spec.write_text(TWO_D.replace("hi = [1, 1]", "hi = [2, 2]")
                    .replace('x1 = "x1"', 'x1 = "0.5*x1 + 0.5"')
                    .replace('x2 = "x2"', 'x2 = "0.5*x2 + 0.5"'))
    rr = refine_run(load(spec), 3)
    assert (len(rr.rounds), rr.stopped) == (1, "no undecided cell is left to split")


def _error(capsys, argv) -> str:
    rc, out, err = run_cli(capsys, [str(a) for a in argv])
    assert rc == 2 and len(err.splitlines()) == 1, err
    return err.strip()


def test_an_obstacle_on_the_edge_reaches_outside(capsys, tmp_path):
    robot = (EXAMPLES / "robot.toml").read_text()
    for lo, hi, where in (("1.8", "2.5", "reaches outside"), ("2.2", "2.5", "is outside")):
        spec = tmp_path / "o.toml"
        spec.write_text(robot.replace("lo = [0.6, 0.6]\nhi = [1.2, 1.0]",
                                      f"lo = [{lo}, 0.6]\nhi = [{hi}, 1.0]"))
        assert _error(capsys, ["run", spec, "--out", tmp_path / "r"]) == (
            f"satsynth: error: obstacles[0]: the obstacle [{lo}, {hi}] in dimension 0 {where} "
            "the working region [0.0, 2.0] — keep the obstacle within [0.0, 2.0] in dimension "
            "0, or enlarge region")


def _persist(tmp_path, automaton: str, hoa: str | None = None):
    """robot-persist.toml in ``tmp_path``, its automaton named ``automaton``."""
    text = (EXAMPLES / "robot-persist.toml").read_text()
    spec = tmp_path / "p.toml"
    spec.write_text(text.replace('automaton = "robot-persist.hoa"', f'automaton = "{automaton}"'))
    (tmp_path / "robot-persist.hoa").write_text(
        hoa if hoa is not None else (EXAMPLES / "robot-persist.hoa").read_text())
    return spec


def test_an_absolute_automaton_path_is_said_to_be_absolute(capsys, tmp_path):
    path = tmp_path / "robot-persist.hoa"
    assert _error(capsys, ["automaton", _persist(tmp_path, str(path))]) == (
        f"satsynth: error: spec.automaton: {str(path)!r} is an absolute path, and a spec file "
        "names its automaton by a path relative to its own directory — put the HOA file next "
        "to the spec (or in a folder below it) and give its path relative to the spec")


def test_an_ap_line_with_too_few_names_says_so(capsys, tmp_path):
    hoa = (EXAMPLES / "robot-persist.hoa").read_text().replace('AP: 1 "h"', 'AP: 3 "h" "b"')
    spec = _persist(tmp_path, "robot-persist.hoa", hoa)
    assert _error(capsys, ["automaton", spec]) == (
        f"satsynth: error: {tmp_path / 'robot-persist.hoa'}, line 5: AP: declares 3 "
        "propositions but lists 2 names — give one quoted name for each, or the number of "
        "names given")


def test_check_run_on_an_imported_controller_names_controller(capsys, tmp_path):
    spec = EXAMPLES / "robot-scots.toml"
    assert run_cli(capsys, ["-q", "run", str(spec), "--out", str(tmp_path / "r")])[0] == 0
    assert run_cli(capsys, ["scots-export", str(tmp_path / "r"), "-o", str(tmp_path / "s")])[0] == 0
    assert run_cli(capsys, ["scots-import", str(tmp_path / "s" / "controller.scs"), "-o",
                            str(tmp_path / "i"), "--spec", str(spec)])[0] == 0
    imported = tmp_path / "i"
    assert _error(capsys, ["check", spec, "--run", imported]) == (
        f"satsynth: error: {imported}: the run has no certificate.npz, only a controller (as "
        f"scots-import writes) — give --controller {imported / 'controller.npz'} instead of "
        "--run")


def test_a_start_outside_the_region_is_refused(capsys):
    assert _error(capsys, ["simulate", EXAMPLES / "robot.toml", "--x0", "5,5"]) == (
        "satsynth: error: --x0: 5,5 is outside the working region [0, 2] × [0, 2] — give a "
        "start inside it")


def test_plot_into_a_new_directory(capsys, tmp_path):
    rc, out, err = run_cli(capsys, ["plot", str(EXAMPLES / "robot.toml"), "-o",
                                    f"{tmp_path}/plots/"])
    assert (rc, err) == (0, "") and (tmp_path / "plots" / "robot.png").is_file()
    assert not (tmp_path / "plots.png").exists()


def test_a_file_option_ending_in_a_slash_is_refused(capsys, tmp_path):
    assert _error(capsys, ["simulate", EXAMPLES / "robot.toml", "--out", f"{tmp_path}/t/"]) == (
        f"satsynth: error: --out: {tmp_path}/t/ ends in /, so it names a directory, expected "
        "a file — give a file name")


def test_quiet_crosscheck_lists_the_product_sets(capsys):
    rc, out, err = run_cli(capsys, ["-q", "crosscheck", str(EXAMPLES / "robot-persist.toml"),
                                    "--eta", "0.2", "--backends", "explicit,bdd"])
    assert (rc, err) == (0, "")
    rows = {line.split()[0]: line.split()[3:] for line in out.splitlines() if "(x, q)" in line}
    assert list(rows) == ["l_over_product", "w_over_product", "w_under_product",
                          "worst_case_product", "input_product"]
    for k, n in (("l_over_product", "188"), ("w_over_product", "188"), ("w_under_product", "0"),
                 ("worst_case_product", "0"), ("input_product", "0")):
        assert rows[k] == [n, n]
        assert f"{k:18s} agree (explicit, bdd)" in out.splitlines()


def test_a_lower_bound_prints_rounded_down():
    assert [floor_text(v) for v in (0.49999999999999156, 0.5, 1.0, 0.0, 0.25, -0.01234)] == \
        ["0.4999", "0.5000", "1.0000", "0.0000", "0.2500", "-0.0124"]


def test_quantiles_of_v_never_read_above_it(capsys, tmp_path):
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "robot-reach-avoid.toml"), "--eta",
                                    "0.1", "--probability", "--out", str(tmp_path / "r")])
    line = next(x for x in out.splitlines() if "V quantiles" in x)
    assert rc == 0 and "q90 0.4999;" in line and "volume with V >= 0.5: 0.0000," in line, line


def test_a_recheck_says_what_came_from_the_checkpoint(capsys, tmp_path):
    spec, run = str(EXAMPLES / "robot.toml"), str(tmp_path / "r")
    assert run_cli(capsys, ["-q", "run", spec, "--out", run])[0] == 0
    argv = ["-q", "check", spec, "--run", run, "--no-dask", "--jobs", "1"]
    boxes = []
    for _ in range(2):
        rc, out, err = run_cli(capsys, argv)
        assert rc == 0, err
        boxes.append(next(x.split("HOLDS")[1].split(":")[0].strip() for x in out.splitlines()
                          if x.strip().startswith("boxes")))
    n = boxes[0].split()[0]
    assert boxes == [f"{n} z3 queries", f"{n} z3 queries ({n} of them read from the checkpoint)"]


def test_simulate_on_a_product_run_has_no_visits_to_b(capsys, tmp_path):
    spec, run = str(EXAMPLES / "robot-reach-avoid.toml"), str(tmp_path / "r")
    assert run_cli(capsys, ["-q", "run", spec, "--eta", "0.1", "--out", run])[0] == 0
    rc, out, _ = run_cli(capsys, ["simulate", spec, "--run", run, "--samples", "2", "--steps", "5"])
    assert rc == 0 and out.splitlines()[0].split()[:6] == ["traj", "x0", "steps", "status",
                                                           "time", "in"]
    assert "visits to B" not in out and "max priority (last half)" in out
    rc, out, _ = run_cli(capsys, ["simulate", spec, "--run", run, "--samples", "2", "--steps", "5",
                                  "--json"])
    assert rc == 0 and all("visits_to_b" not in t for t in json.loads(out)["trajectories"])


def test_a_start_one_period_away_from_an_obstacle_is_in_it(capsys):
    """Dubins' heading wraps: θ = 2π + 0 is the obstacle's θ = 0 (obstacles[0] spans every
    heading over x ∈ [0.8, 1.2], y ∈ [1.0, 1.4]), so that start is refused like θ = 0 itself."""
    from satsynth.cli.main import main
    for theta in ("0", "6.283185307179586", "-6.283185307179586"):
        rc = main(["simulate", str(EXAMPLES / "dubins.toml"), "--eta", "0.4",
                   "--x0", f"1.0,1.2,{theta}"])
        assert (rc, "obstacles[0]" in capsys.readouterr().err) == (2, True), theta


def test_a_refined_runs_table_gives_shares_of_the_volume(capsys, tmp_path):
    """robot --refine 2: W̲ is 372 of 427 partition cells (87.1 % by count) but 3.72 of the
    valid 3.76 by volume, 98.9 %; the table says the volume's share, summary.json the volumes."""
    from satsynth.cli.main import main
    assert main(["run", str(EXAMPLES / "robot.toml"), "--refine", "2",
                 "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "of the volume" in out
    row = next(line for line in out.splitlines() if line.startswith("W_under (eq. 4)"))
    assert row.split()[3:5] == ["372", "98.9%"], row
    vol = json.loads((tmp_path / "r" / "summary.json").read_text())["volume"]
    assert abs(vol["valid"] - 3.76) < 1e-9 and abs(vol["w_under"] - 3.72) < 1e-9
    assert main(["run", str(EXAMPLES / "robot.toml"), "--out", str(tmp_path / "u")]) == 0
    assert "of all" in capsys.readouterr().out       # a uniform grid: cells are the volume
