"""What a hostile review of step two and its readers on a refined *product* run found (issue 21
item 4 with SPEC §9 and §11: ``run SPEC --refine K --probability`` for a spec with ``[spec]``,
then ``check``, ``check --storm``, ``simulate``, ``plot``). Each case failed before its fix."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from satsynth.formats import manifest

from support import probability_mutant as _mutant
from support import EXAMPLES, one_error, run_cli

SPEC = EXAMPLES / "robot-reach-avoid.toml"
START = "V from the start ≤ δ-upper of every first state (x, δ(q_init, v))"


@pytest.fixture(scope="module")
def refined(tmp_path_factory):
    """robot-reach-avoid at η 0.2 refined once, with step two (361 partition cells)."""
    from satsynth.cli.main import main
    d = tmp_path_factory.mktemp("hostile-refined-product") / "rp"
    assert main(["run", str(SPEC), "--eta", "0.2", "--refine", "1", "--probability",
                 "--out", str(d), "-q"]) == 0
    return d


def _raised_at_one_cell(d, tmp_path):
    """A copy of run ``d`` whose V and bound from the start are 0.9 at the first cell with
    0.4 < V < 1 in every automaton state that has an input there (the cell, the mutant)."""
    p = manifest.open_run(d, refined=True).probability()
    x = int(np.flatnonzero((p.v_lower > 0.4) & (p.v_lower < 1))[0])
    vp, vl = p.v_product.copy(), p.v_lower.copy()
    vp[p.table_product[:, x] >= 0, x] = 0.9
    vl[x] = 0.9
    return x, _mutant(d, tmp_path, "raised", replace(p, v_product=vp, v_lower=vl))


def test_storm_names_the_cell_of_a_refuted_bound_from_the_start(refined, tmp_path, capsys):
    """``check --storm``'s text printed ``state None = : V 0.9, upper 0.5`` under the refuted
    "V from the start" row (its failures are cells, not model states): it names the cell."""
    pytest.importorskip("stormpy")
    x, m = _raised_at_one_cell(refined, tmp_path)
    rc, out, err = run_cli(capsys, ["check", str(SPEC), "--run", str(m),
                                    "--storm", "--no-z3"])
    assert rc == 1, err
    lines = out.splitlines()
    row = next(i for i, line in enumerate(lines) if line.strip().startswith(START))
    assert "FAILS  1/" in lines[row], lines[row]
    assert lines[row + 1].strip().startswith(f"cell {x}: V 0.9, upper "), lines[row + 1]
    assert "None" not in out


def _advice(err, option):
    """The number N of "give at most about OPTION N" in a one-line refusal."""
    return int(err.split(f"give at most about {option} ")[1].split(",")[0]
               .split(" ")[0].replace("\u202f", ""))


def test_simulate_probability_memory_advice_can_be_followed(refined, capsys):
    """``simulate --probability --states 50 --runs 200 --memory-limit 1M`` advised ``--runs
    2,157`` (the number of trajectories that fit, not of runs per start state: following it
    was refused again), and ``--states 3000 --runs 1`` named ``--steps``, an option step two's
    simulation does not have. The advice is per start state, and it can be followed."""
    base = ["simulate", str(SPEC), "--run", str(refined), "--probability",
            "--memory-limit", "1M", "--states", "50"]
    rc, _, err = run_cli(capsys, base + ["--runs", "200"])
    one_error(rc, err, "--runs:", "give at most about --runs ")
    n = _advice(err, "--runs")
    assert 1 <= n < 200
    rc, out, err = run_cli(capsys, base + ["--runs", str(n)])
    assert rc == 0 and f"50 start states x {n} runs" in out, err
    rc, _, err = run_cli(capsys, base + ["--runs", str(n + 1)])
    one_error(rc, err, "--runs:")
    rc, _, err = run_cli(capsys, base[:-1] + ["3000", "--runs", "1"])
    one_error(rc, err, "--states:", "give at most about --states ")
    assert "--steps" not in err
    k = _advice(err, "--states")
    rc, out, err = run_cli(capsys, base[:-1] + [str(k), "--runs", "1"])
    assert rc == 0 and f"{k} start states x 1 runs" in out, err


def test_check_of_a_refined_run_resumes_from_its_checkpoint(tmp_path, capsys, monkeypatch):
    """``check --run`` proves a refined run's boxes per level, each on its level's grid, into
    one ``DIR/check-checkpoint.jsonl``: every level set the previous level's file aside as
    another system's, so a second check (an interrupted one resumed) proved everything again
    and left ``check-checkpoint.jsonl.stale`` in the run directory, which then made ``run
    --force`` refuse it (a file that is not the run's). Each level now keeps its own section."""
    from satsynth.verify import runners
    d = tmp_path / "rp2"
    rc, _, err = run_cli(capsys, ["run", str(SPEC), "--eta", "0.2", "--refine", "2",
                                  "--probability", "--out", str(d), "-q"])
    assert rc == 0, err
    proved: list[int] = []
    run = runners.PoolRunner.run

    def counted(self, system, tasks, todo, deliver):
        proved.append(len(todo))
        return run(self, system, tasks, todo, deliver)

    monkeypatch.setattr(runners.PoolRunner, "run", counted)
    argv = ["check", str(SPEC), "--run", str(d), "--jobs", "1", "--no-dask"]
    rc, out, err = run_cli(capsys, argv)
    assert rc == 0 and "CERTIFIED" in out, err
    assert len(proved) >= 2 and min(proved) > 0        # boxes on two levels at least
    proved.clear()
    rc, out, err = run_cli(capsys, argv)
    assert rc == 0 and "CERTIFIED" in out, err
    assert proved == []                                  # every box resumed
    assert sorted(p.name for p in d.iterdir() if p.name.startswith("check-")) == [
        "check-checkpoint.jsonl"]


def test_storm_does_not_call_an_empty_claim_refuted(tmp_path, capsys):
    """robot-reach-avoid at η 0.2 refined once along x1 only wins nothing (W_under_product
    empty, V 0 everywhere): ``check`` says ``NOT CERTIFIED: claim``, but ``check --storm``
    said ``REFUTED by Storm`` (JSON verdict "refuted") with every property holding and 0
    failing states. An empty claim certifies nothing; nothing in it is refuted."""
    import json
    pytest.importorskip("stormpy")
    d = tmp_path / "x1"
    rc, _, err = run_cli(capsys, ["run", str(SPEC), "--eta", "0.2", "--refine", "1",
                                  "--refine-dims", "x1", "--probability", "--out", str(d),
                                  "-q"])
    assert rc == 0, err
    assert not manifest.open_run(d, refined=True).product_sets()["w_under_product"].any()
    argv = ["check", str(SPEC), "--run", str(d), "--storm", "--no-z3"]
    rc, out, err = run_cli(capsys, argv)
    assert rc == 1, err
    assert out.splitlines()[-1].startswith("NOT CERTIFIED by Storm") and "REFUTED" not in out
    rc, out, err = run_cli(capsys, argv + ["--json"])
    assert rc == 1 and json.loads(out)["verdict"] == "not certified", err
    rc, out, err = run_cli(capsys, argv + ["--allow-empty"])
    assert rc == 0 and out.splitlines()[-1] == "CERTIFIED by Storm", err
