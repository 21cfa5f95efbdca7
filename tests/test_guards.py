"""Issue 10 §3–4: paths come from the user and are checked before any work; memory is estimated
and refused up front (and a MemoryError is still exit 2 with the same advice); Ctrl-C is exit
130; degenerate specs are refused with the real reason; every option is honoured."""
from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from satsynth.cli import main
from satsynth.synthesis import pipeline

from support import EXAMPLES, load_example, one_error, run_cli

ROBOT = str(EXAMPLES / "robot.toml")
VDP = str(EXAMPLES / "vanderpol.toml")


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if a command computes anything (a check must come first)."""
    def boom(*a, **k):
        raise AssertionError("the command did work before checking its options")
    monkeypatch.setattr(pipeline, "run", boom)
    monkeypatch.setattr(pipeline, "build_abstraction", boom)
    import satsynth.cli.export as ex
    monkeypatch.setattr(ex, "abstract", boom)


def robot_named(tmp_path, name):
    text = (EXAMPLES / "robot.toml").read_text().replace('name = "robot"', f"name = {json.dumps(name)}")
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return str(p)


# -- §3 paths --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../escaped", "ABSOLUTE", "a/b", ".hidden", "Van der Pol",
                                  "..", "x" * 101])
def test_unsafe_name_needs_out(tmp_path, capsys, monkeypatch, name):
    """The spec's name was a path component of runs/NAME: ../../escaped and an absolute name
    wrote outside runs/."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    if name == "ABSOLUTE":
        name = str(tmp_path / "absolute")
    spec = robot_named(tmp_path, name)
    rc, out, err = run_cli(capsys, ["run", spec, "--eta", "0.25", "-q"])
    one_error(rc, err, "name", "--out")
    assert list(work.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml", "work"]
    assert main(["run", spec, "--eta", "0.25", "-q", "--out", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["name"] == name


def test_safe_name_default_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", robot_named(tmp_path, "robot-1.b_c"), "--eta", "0.25", "-q"]) == 0
    assert (tmp_path / "runs" / "robot-1.b_c" / "manifest.json").exists()


def _file(t):
    (t / "f").write_text("x")
    return t / "f"


@pytest.mark.parametrize("make,option,words", [
    (lambda t: ["run", ROBOT, "--out", str(_file(t))], "--out", "is a file"),
    (lambda t: ["run", ROBOT, "--out", str(_file(t) / "sub")], "--out", "is a file, so"),
    (lambda t: (t / "d").mkdir() or ["export", ROBOT, "--what", "w_over", "-o", str(t / "d")],
     "-o", "is a directory"),
    (lambda t: ["export", ROBOT, "--what", "w_over", "-o", ROBOT], "-o", "also an input"),
    (lambda t: (t / "d").mkdir() or ["simulate", ROBOT, "--out", str(t / "d")], "--out",
     "is a directory"),
    (lambda t: ["abstraction-export", ROBOT, "-o", str(_file(t) / "a.json")], "-o", "is a file"),
    (lambda t: ["scots-import", str(EXAMPLES / "robot.toml"), "-o", str(_file(t))], "-o",
     "is a file"),
    (lambda t: ["plot", ROBOT, "-o", str(t / "fig.xyz")], "-o", "unknown file type"),
])
def test_bad_output_path_before_any_work(tmp_path, capsys, no_work, make, option, words):
    """A bad --out was discovered after the whole synthesis, as an internal error."""
    argv = make(tmp_path)
    rc, out, err = run_cli(capsys, argv)
    one_error(rc, err, option, words)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_output(tmp_path, capsys, no_work):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, out, err = run_cli(capsys, ["run", ROBOT, "--out", str(ro / "r")])
        one_error(rc, err, "--out", "not writable")
    finally:
        ro.chmod(0o700)


def test_plot_prints_the_file_it_wrote(tmp_path, capsys):
    """`plot -o DIR` printed "wrote DIR"; a name without suffix got .png added silently."""
    d = tmp_path / "figs"
    d.mkdir()
    rc, out, err = run_cli(capsys, ["plot", ROBOT, "--eta", "0.25", "-o", str(d),
                                    "--trajectories", "0"])
    assert rc == 0, err
    assert out.strip().endswith(f"wrote {d / 'robot.png'}")
    assert (d / "robot.png").read_bytes()[:4] == b"\x89PNG"
    rc, out, err = run_cli(capsys, ["plot", ROBOT, "--eta", "0.25", "-o", str(tmp_path / "fig"),
                                    "--trajectories", "0"])
    assert rc == 0 and out.strip().endswith(f"wrote {tmp_path / 'fig.png'}")
    assert (tmp_path / "fig.png").exists() and not (tmp_path / "fig").exists()


def test_simulate_out_without_suffix_is_written_as_named(tmp_path, capsys):
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--eta", "0.25", "--x0", "0.3,0.3",
                                    "--steps", "3", "--out", str(tmp_path / "traj")])
    assert rc == 0 and f"wrote {tmp_path / 'traj'}" in out
    assert np.load(tmp_path / "traj")["states"].shape == (4, 1, 2)


# -- §4 memory ---------------------------------------------------------------------------------------
def test_memory_refused_up_front(capsys):
    """--eta 1e-6 on VdP died with MemoryError: 3.64 TiB as an internal error."""
    t = time.process_time()
    rc, out, err = run_cli(capsys, ["run", VDP, "--eta", "1e-6", "--out", "/nonexistent/x"])
    one_error(rc, err, "--eta", "needs about", "EiB", "give --eta")
    assert time.process_time() - t < 5


def test_memory_limit_and_advice(tmp_path, capsys):
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--eta", "0.0125", "--memory-limit", "120M",
                                    "--out", str(tmp_path / "r")])
    one_error(rc, err, "--eta", "more than the 120.0 MiB allowed", "give --eta")
    from satsynth.synthesis import resources
    eta = float(err.split("give --eta ")[1].split()[0])
    s = load_example("robot", [eta])
    assert resources.estimate_system(s) <= 120 << 20
    finer = load_example("robot", [eta * 0.9])
    assert resources.estimate_system(finer) > 120 << 20       # the advice is the finest, ±10 %
    assert main(["run", ROBOT, "--eta", str(eta), "--memory-limit", "120M", "-q", "--out",
                 str(tmp_path / "r")]) == 0


@pytest.mark.parametrize("limit", ["abc", "0", "-5G", "1e999"])
def test_bad_memory_limit(capsys, limit):
    rc, out, err = run_cli(capsys, ["run", ROBOT, f"--memory-limit={limit}"])
    one_error(rc, err, "--memory-limit")


def test_memory_error_is_exit_2_with_advice(tmp_path, capsys, monkeypatch):
    """An estimate that was too low: the MemoryError is bad input with the same advice."""
    def oom(*a, **k):
        raise MemoryError("Unable to allocate 3.64 TiB")
    monkeypatch.setattr(pipeline, "run", oom)
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--eta", "0.05", "--out", str(tmp_path / "r")])
    one_error(rc, err, "--eta", "out of memory", "give --eta")
    assert not (tmp_path / "r").exists()


def test_a_product_run_counts_its_automaton_states(capsys):
    """A product set is one base set per automaton state (SPEC §11): the estimate of a run
    with ``[spec]`` is its Büchi counterpart's on the same grid (robot, the same system) plus
    (|Q| − 1) times the per-cell terms, to the byte; a ``--memory-limit`` between the two
    refuses the product run up front (exit 2, one line naming |Q|) and lets the Büchi one
    through — uniform runs, round 0 of a refinement, and the loop's next round alike."""
    from satsynth.errors import SpecError
    from satsynth.model.partition import Partition
    from satsynth.synthesis import resources as r
    from satsynth.synthesis.refine import PER_FINE_CELL, check_refine_options, split_stop
    prod, buchi = load_example("robot-reach-avoid", [0.01]), load_example("robot", [0.01])
    q = prod.omega.automaton.n_states
    assert q == 3 and prod.grid.n == buchi.grid.n == (200, 200)
    per_cell = 40_000 * (r.PER_CELL + r.PER_CELL_DIAMETER * 200)
    assert r.estimate_system(prod) - r.estimate_system(buchi) == (q - 1) * per_cell
    limit = r.estimate_system(buchi) + per_cell
    r.check_memory(buchi, limit=limit)
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "robot-reach-avoid.toml"), "--eta",
                                    "0.01", "--memory-limit", str(limit)])
    one_error(rc, err, "--eta", "× 3 automaton states", "allowed", "give --eta")
    fine = PER_FINE_CELL * 40_000
    check_refine_options(buchi, 3, 0, None, None, limit + fine)
    with pytest.raises(SpecError, match="round 0"):
        check_refine_options(prod, 3, 0, None, None, limit + fine)
    p = Partition.uniform(buchi.grid)
    none = np.zeros(p.size, dtype=bool)
    assert split_stop(p, none, 5, ("explicit",), None, limit + fine) is None
    assert "--memory-limit" in split_stop(p, none, 5, ("explicit",), None, limit + fine, q)


def test_estimate_is_an_upper_bound_of_measured_runs():
    """The measured peaks the constants come from (benchmarks/bench_memory.py, CPU-side RSS):
    the model never under-estimates them."""
    from satsynth.synthesis import resources
    measured = [("vanderpol", 0.0125, 429, "explicit"), ("vanderpol", 0.01, 755, "explicit"),
                ("robot", 0.003125, 512, "explicit"), ("dubins", 0.05, 824, "explicit"),
                ("dubins", 0.1, 202, "explicit"),
                # the whole CLI run (bench_memory since a911722): below the old model
                ("dubins", 0.07, 519, "explicit"), ("dubins", 0.1, 224, "bdd"),
                ("vanderpol", 0.05, 130, "bdd"), ("robot", 0.005, 414, "explicit"),
                ("robot-patrol", 0.025, 126, "explicit"), ("robot-patrol", 0.01, 174, "bdd")]
    for name, eta, mb, backend in measured:
        s = load_example(name, [eta])
        assert resources.estimate_system(s, [backend]) >= mb << 20, (name, eta, backend)


def test_reverse_adjacencies_stay_within_the_ledger_the_estimate_counts(monkeypatch):
    """The explicit algebra's reverse adjacencies are what the model had no term for (dubins
    η = 0.07 built one of 28M successor cells): their sum is booked against a ledger of
    REVERSE_PER_PAIR per pair, a build that would pass it is not made (and the fixed points
    answer the same without it), and the estimate counts the ledger's bytes."""
    from satsynth.algebra import explicit_counts as ec
    import satsynth.algebra.explicit as ex
    from satsynth.synthesis import pipeline, resources
    led = ec.ReverseLedger(10)
    assert led.take(6) and not led.take(5) and led.held == 6 and led.take(4) and led.held == 10
    assert ec.ledger_for(3).total == ec.REVERSE_FLOOR
    assert ec.ledger_for(10 ** 6).total == 64 * 10 ** 6 == ec.REVERSE_PER_PAIR * 10 ** 6
    assert resources.reverse_bytes(10 ** 3, 10 ** 6) == (4 * 64 * 10 ** 6 + 48 * 10 ** 3
                                                         + 48 * (1 << 20))
    s = load_example("robot", [0.05])        # 1,600 cells × 5 inputs: Fo 165,316 edges
    a, _ = pipeline.build_abstraction(s)
    want = pipeline.synthesize(a, "explicit").sets
    for total in (10 ** 9, 1000):
        ledgers: list = []

        def booked(n, t=total):
            ledgers.append(ec.ReverseLedger(t))
            return ledgers[-1]
        monkeypatch.setattr(ex, "ledger_for", booked)
        got = pipeline.synthesize(a, "explicit", backend_options={"lfp_mode": "push"})
        assert ledgers and all(led.held <= led.total for led in ledgers)
        assert max(led.held for led in ledgers) >= (1 if total > 1000 else 0)
        assert set(got.sets) == set(want) and len(want) >= 3
        for k in want:
            assert np.array_equal(got.sets[k], want[k]), (total, k)


def test_simulate_steps_memory(capsys):
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--eta", "0.25", "--steps", "100000000",
                                    "--memory-limit", "100M"])
    one_error(rc, err, "--steps", "more than the 100.0 MiB allowed", "--steps")


# -- §4 interrupts and progress ------------------------------------------------------------------------
def test_ctrl_c_is_exit_130(tmp_path, capsys, monkeypatch):
    """Ctrl-C printed "internal error … please report it" (exit 1)."""
    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(pipeline, "run", interrupted)
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--out", str(tmp_path / "r")])
    assert rc == 130 and err == "satsynth: interrupted\n"
    assert list(tmp_path.iterdir()) == []


#: a child whose import of z3 is interrupted, as a Ctrl-C in the first second of a command is
#: (the console script's `from satsynth.cli import main`, then `python -m satsynth`)
_INTERRUPTED_IMPORT = """
import runpy, sys
class Interrupt:
    def find_spec(self, name, path=None, target=None):
        if name == "z3":
            raise KeyboardInterrupt
sys.meta_path.insert(0, Interrupt())
if sys.argv[1] == "script":
    from satsynth.cli import main
    sys.exit(main(["check", sys.argv[2]]))
sys.argv[1:] = ["check", sys.argv[2]]
runpy.run_module("satsynth", run_name="__main__")
"""


@pytest.mark.parametrize("entry", ["script", "module"])
def test_ctrl_c_while_importing_is_exit_130(entry, tmp_path):
    """Ctrl-C while z3 imported (the first ~1 s of any command) printed a traceback: `import
    satsynth` imported everything before the command line's handler existed."""
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-c", _INTERRUPTED_IMPORT, entry, str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert (r.returncode, r.stderr) == (130, "satsynth: interrupted\n")


def test_ctrl_c_inside_a_sat_solver_is_exit_130(tmp_path, capsys, monkeypatch):
    """pysat's solvers turn SIGINT into ``pysolvers.error("Caught keyboard interrupt")``: it was
    reported as an internal error (found by a newcomer interrupting `check`)."""
    import pysolvers

    def interrupted(*a, **k):
        raise pysolvers.error("Caught keyboard interrupt")
    monkeypatch.setattr(pipeline, "run", interrupted)
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--out", str(tmp_path / "r")])
    assert rc == 130 and err == "satsynth: interrupted\n"
    assert list(tmp_path.iterdir()) == []
    def other(*a, **k):   # any other solver error stays an internal error
        raise pysolvers.error("something else")
    monkeypatch.setattr(pipeline, "run", other)
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--out", str(tmp_path / "r")])
    assert rc == 1 and "internal error" in err


def test_samples_with_x0_is_refused(capsys):
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--eta", "0.25", "--x0", "0.3,0.3",
                                    "--samples", "3"])
    one_error(rc, err, "--samples", "has no effect with --x0", "drop --samples")


def test_ctrl_c_while_writing_a_run_leaves_nothing(tmp_path, monkeypatch):
    from satsynth.formats import runs
    r = pipeline.run(load_example("robot", [0.25]), extras=False)

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(runs, "save_controller", interrupted)
    with pytest.raises(KeyboardInterrupt):
        runs.save_run(r, tmp_path / "r")
    assert list(tmp_path.iterdir()) == []


def test_simulate_reports_progress():
    from satsynth.synthesis.controller import simulate
    s = load_example("robot", [0.25])
    r = pipeline.run(s, extras=False)
    seen = []
    simulate(s, r.controller, np.array([[0.3, 0.3]]), 50, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (50, 50) and all(t == 50 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_long_simulate_shows_a_bar(capsys, monkeypatch):
    import satsynth.cli.common as common
    monkeypatch.setattr(common.sys.stderr, "isatty", lambda: True, raising=False)
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--eta", "0.25", "--x0", "0.3,0.3",
                                    "--steps", "2000"])
    assert rc == 0 and "simulate:" in err and "/2000" in err   # (tqdm, on a TTY only)


# -- §4 degenerate specs and options ----------------------------------------------------------------
def _variant(tmp_path, old, new):
    p = tmp_path / "v.toml"
    p.write_text((EXAMPLES / "robot.toml").read_text().replace(old, new))
    return str(p)


@pytest.mark.parametrize("old,new,field,words", [
    ("[[obstacles]]\nlo = [0.6, 0.6]\nhi = [1.2, 1.0]",
     "[[obstacles]]\nlo = [-1, -1]\nhi = [3, 3]", "obstacles[0]", "covers the whole working region"),
    ("[[obstacles]]\nlo = [0.6, 0.6]\nhi = [1.2, 1.0]",
     "[[obstacles]]\nlo = [0, 0]\nhi = [2, 1.7]\n[[obstacles]]\nlo = [0, 1.7]\nhi = [2, 2]",
     "obstacles", "remove every cell"),
    ("[[obstacles]]\nlo = [0.6, 0.6]\nhi = [1.2, 1.0]",
     "[[obstacles]]\nlo = [1.5, 1.5]\nhi = [2, 2]", "target", "inside obstacles[0]"),
    ("eta = 0.1", "eta = 5", "grid.eta[0]", "larger than the working region"),
    ("[parameters]", "[parameters]\nk = \"1/0\"", "parameters.k", "division by the constant 0"),
])
def test_degenerate_specs(tmp_path, capsys, old, new, field, words):
    text = (EXAMPLES / "robot.toml").read_text()
    assert old in text or old == "[parameters]"
    if old == "[parameters]" and old not in text:
        spec = tmp_path / "v.toml"
        spec.write_text('[parameters]\nk = "1/0"\n' + text)
        spec = str(spec)
    else:
        spec = _variant(tmp_path, old, new)
    rc, out, err = run_cli(capsys, ["run", spec, "--out", str(tmp_path / "o")])
    one_error(rc, err, field + ":", words)
    assert "finer --eta" not in err


def test_eta_larger_than_region_option(capsys):
    rc, out, err = run_cli(capsys, ["run", ROBOT, "--eta", "3"])
    one_error(rc, err, "--eta", "larger than the working region")


@pytest.mark.parametrize("argv,option", [
    (["run", str(EXAMPLES / "two-cell.toml"), "--tighten"], "--tighten"),
    (["run", ROBOT, "--tighten-where", "all"], "--tighten-where"),
    (["simulate", ROBOT, "--seed", "-1"], "--seed"),
    (["plot", ROBOT, "--seed", "-1"], "--seed"),
    (["simulate", ROBOT, "--x0", "nan,0.3"], "--x0"),
    (["simulate", ROBOT, "--x0", "0.3,inf"], "--x0"),
    (["plot", ROBOT, "--x0", "nan,nan"], "--x0"),
    (["scots-import", str(EXAMPLES / "robot.toml"), "-o", "x", "--eta", "0.1"], "--eta"),
])
def test_options_honoured_or_refused(tmp_path, capsys, monkeypatch, argv, option):
    """--tighten on a finite spec was silently ignored; --seed -1 and a NaN --x0 were internal
    errors (or accepted)."""
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli(capsys, argv)
    one_error(rc, err, option)
    assert list(tmp_path.iterdir()) == []
