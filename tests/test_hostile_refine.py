"""What a hostile review of ``run --refine K`` and the readers of a refined (product) run found
(each case failed before its fix)."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from satsynth.abstraction.finite import load
from satsynth.cli import main
from satsynth.model.partition import Partition
from satsynth.synthesis.refine import PER_FINE_CELL
from satsynth.synthesis.resources import estimate_system

from support import EXAMPLES, one_error, run_cli


def test_a_huge_refine_band_stops_when_the_band_stops_growing(monkeypatch):
    """``--refine-band 1000000`` on robot looped a million dilations of an already full mask
    (minutes of CPU for 100 cells): the band is grown only while it grows."""
    s = load(EXAMPLES / "robot.toml").with_eta(["0.2"])
    p = Partition.uniform(s.grid)
    m = np.zeros(p.size, dtype=bool)
    m[s.grid.flat(np.array([4, 4]))] = True
    calls = [0]
    roll = np.roll

    def counted(*args, **kw):
        calls[0] += 1
        if calls[0] > 10_000:
            raise RuntimeError("the band kept growing a full mask")
        return roll(*args, **kw)

    monkeypatch.setattr(np, "roll", counted)
    grown = p.neighbours(m, 1_000_000)
    assert grown.all() and grown.sum() == 100     # 10 × 10 cells, all within 5 layers
    assert p.neighbours(m, 2).sum() == 25        # a band that still grows is unchanged


@pytest.mark.parametrize("name,backend", [("robot", "explicit"), ("robot", "bdd"),
                                          ("robot-reach-avoid", "explicit")])
def test_run_refine_profile_prints_the_profile(tmp_path, capsys, name, backend):
    """``run --refine K --profile`` printed no profile (the option was silently ignored): it
    prints the final solve's phases, the rounds' CPU, and the backend's operator records,
    whose calls are those in summary.json."""
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / f"{name}.toml"), "--eta", "0.2",
                                    "--refine", "1", "--backend", backend, "--profile",
                                    "--out", str(tmp_path / "r")])
    assert rc == 0, err
    assert "profile: phases" in out and "refine_rounds" in out
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    ops = s["backend_stats"]["operators"]
    assert f"profile: operators of backend {backend}" in out
    for op, r in ops.items():
        assert any(line.split()[:2] == [op, str(r["calls"])] for line in out.splitlines())


@pytest.mark.parametrize("rounds,words", [(100, ("at most 60",)),
                                          (30, ("round 0 (the base grid", "--memory-limit"))])
def test_grid_refine_out_of_range_names_the_spec_field(tmp_path, capsys, rounds, words):
    """``[grid] refine = 100`` was refused as ``--refine: …``, an option the user never gave:
    the error names ``grid.refine`` (a limit round 0 does not fit by its finest-grid arrays,
    though the base grid's run alone would)."""
    text = (EXAMPLES / "robot.toml").read_text().replace("eta = 0.1", f"eta = 0.2\nrefine = "
                                                         f"{rounds}", 1)
    spec = tmp_path / "robot.toml"
    spec.write_text(text)
    s = load(spec)
    limit = estimate_system(s) + PER_FINE_CELL * s.grid.size - 1
    rc, _, err = run_cli(capsys, ["run", str(spec), "--memory-limit", str(limit),
                                  "--out", str(tmp_path / "r")])
    one_error(rc, err, "grid.refine", *words)
    assert "--refine:" not in err and not (tmp_path / "r").exists()


@pytest.fixture(scope="module")
def refined_robot(tmp_path_factory):
    """robot at η = 0.2, one round of refinement: cells of levels 0 and 1."""
    d = tmp_path_factory.mktemp("hostile-refine") / "r"
    assert main(["run", str(EXAMPLES / "robot.toml"), "--eta", "0.2", "--refine", "1",
                 "--out", str(d), "-q"]) == 0
    return d


def test_crosscheck_run_with_a_manifest_of_another_grid_is_bad_input(refined_robot, tmp_path,
                                                                       capsys):
    """A refined run whose manifest names another grid (10 × 10 → 5 × 5, η 1/5 → 2/5) was an
    internal error (IndexError) in ``crosscheck --run``: the partition's base grid is checked
    against the manifest's, as check and simulate check every file's grid."""
    d = tmp_path / "r"
    shutil.copytree(refined_robot, d)
    m = json.loads((d / "manifest.json").read_text())
    m["grid"]["n"], m["eta"] = [5, 5], ["2/5", "2/5"]
    (d / "manifest.json").write_text(json.dumps(m))
    rc, _, err = run_cli(capsys, ["crosscheck", str(EXAMPLES / "robot.toml"), "--run", str(d),
                                  "--backends", "explicit"])
    one_error(rc, err, "sets.npz", "grid differs from the run's manifest")


def test_a_refusal_of_a_refined_run_names_the_readers_rightly(refined_robot, tmp_path,
                                                               capsys):
    """``simulate --probability --run REFINED`` was refused with "check, simulate and plot do"
    — simulate, the command refusing: the line says which forms read a refined run (check
    --storm and crosscheck --run too). simulate --probability now reads one too
    (cli/finest.py), so the refusing reader here is ``scots-export``."""
    rc, _, err = run_cli(capsys, ["scots-export", str(refined_robot), "-o",
                                  str(tmp_path / "s")])
    one_error(rc, err, "is a refined run", "check --storm", "simulate (--probability too)",
              "crosscheck --run")


def test_a_finest_grid_beyond_the_memory_available_is_refused_before_it_is_built(
        refined_robot, capsys, monkeypatch):
    """A refined run's readers build arrays over its finest grid (``Partition.owner``): a
    forged partition split down a chain to level 9 made ``simulate`` allocate 3.2 GB before it
    ran out. The fine grid's size is now weighed against the memory available first (here
    made 5 kB, below the 20 × 20 fine grid's 6.4 kB)."""
    from satsynth.formats import partition_npz
    monkeypatch.setattr(partition_npz, "available_memory", lambda: 5_000)
    rc, _, err = run_cli(capsys, ["simulate", str(EXAMPLES / "robot.toml"), "--run",
                                  str(refined_robot), "--samples", "1", "--steps", "2"])
    one_error(rc, err, "partition_level", "finest grid of 400 cells", "more than the")
    monkeypatch.setattr(partition_npz, "available_memory", lambda: 8_000)
    rc, _, err = run_cli(capsys, ["simulate", str(EXAMPLES / "robot.toml"), "--run",
                                  str(refined_robot), "--samples", "1", "--steps", "2"])
    assert rc == 0, err
