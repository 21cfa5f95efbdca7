"""Step two's V of a refined run checked by ``satsynth check`` (issue 21; SPEC §9 per partition
cell; docs/checking.md, "Refined runs"): the rows ``V domain``, ``V step``, ``V reach`` on the
rebuilt partition's interval MDP. The run's own V is accepted; V + 10⁻³ on a cell of the band
is refused by ``V step`` at that cell; V > 0 on a cell of L̄ (no path reaches W̲) by ``V reach``
(and ``V step``) at that cell."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from satsynth.formats import manifest

from support import probability_mutant as _mutant
from support import EXAMPLES, run_cli, tightest_v_cell

SPIRAL = str(EXAMPLES / "spiral.toml")


@pytest.fixture(scope="module")
def refined(tmp_path_factory):
    """A spiral run at η 0.2 refined once (33 cells of level 0, 768 of level 1; L̄ holds 92),
    with step two."""
    from satsynth.cli.main import main
    d = tmp_path_factory.mktemp("refined_value") / "mixed"
    assert main(["run", SPIRAL, "--eta", "0.2", "--refine", "1", "--probability", "--out",
                 str(d), "-q"]) == 0
    run = manifest.open_run(d, refined=True)
    return d, run.probability(), run.sets()


def _check(capsys, d, rc_expected):
    rc, out, err = run_cli(capsys, ["check", SPIRAL, "--run", str(d), "--no-z3", "--json"])
    assert out.startswith("{"), err
    rep = json.loads(out)
    assert rc == rc_expected, out
    return {c["condition"]: c for c in rep["conditions"]}




def test_the_true_v_of_a_refined_run_is_accepted(refined, capsys):
    d, p, sets = refined
    rows = _check(capsys, d, 0)
    band = int(((p.v_lower > 0) & ~sets["w_under"]).sum())
    assert band > 100 and set(manifest.open_run(d, refined=True).partition().counts()) == {0, 1}
    for cond in ("V domain", "V step", "V reach"):
        assert rows[cond]["status"] == "holds" and rows[cond]["failing"] == 0, rows[cond]
        assert rows[cond]["detail"].startswith(f"{band} state(s)")
    assert "V" not in rows          # no longer "skipped"


def test_a_raised_v_on_a_refined_run_is_refused_at_its_cell(refined, tmp_path, capsys):
    """V is the value iteration's last iterate (tolerance 10⁻⁶ ≪ 10⁻³), so ``T V ≈ V``: V + 10⁻³
    at one band cell breaks ``V step`` there — its own successors' worst mean rises by less
    (the cell's weight on itself is below 1) — and nowhere else (raising a successor's value
    only raises the predecessors' mean)."""
    d, p, sets = refined
    band = np.flatnonzero((p.v_lower > 0) & (p.v_lower < 0.9) & ~sets["w_under"])
    x = int(band[len(band) // 2])
    v = p.v_lower.copy()
    v[x] += 1e-3
    rows = _check(capsys, _mutant(d, tmp_path, "raised", replace(p, v_lower=v)), 1)
    bad = {k: r for k, r in rows.items() if r["status"] == "fails"}
    assert set(bad) == {"V step"} and bad["V step"]["failure"]["cell"] == x, bad
    assert bad["V step"]["failing"] == 1


def test_v_on_a_losing_cell_of_a_refined_run_is_refused(refined, tmp_path, capsys):
    """V = 0.3 (with an input) on a cell of L̄, from which no path reaches W̲."""
    d, p, sets = refined
    y = int(np.flatnonzero(sets["l_over"] & ~sets["w_under"] & (p.v_lower == 0))[0])
    v, t = p.v_lower.copy(), p.table.copy()
    v[y], t[y] = 0.3, 0
    rows = _check(capsys, _mutant(d, tmp_path, "nopath", replace(p, v_lower=v, table=t)), 1)
    bad = {k: r["failure"]["cell"] for k, r in rows.items() if r["status"] == "fails"}
    assert bad == {"V step": y, "V reach": y}, bad


def _storm(capsys, d, rc_expected):
    rc, out, err = run_cli(capsys, ["check", SPIRAL, "--run", str(d), "--storm", "--json"])
    assert out.startswith("{"), err
    st = json.loads(out)
    assert rc == rc_expected, out
    return {p["property"]: p["failing_cells"] for p in st["properties"] if p["failing"]}


def test_check_storm_takes_a_refined_run(refined, tmp_path, capsys):
    """``check --storm`` on the partition's interval MDP (abstraction/partition_probability.
    partition_imdp): the run's V holds; V + 10⁻³ where V is within 10⁻⁴ of Storm's upper
    reference of the run's controller (which bounds the true value from above) is refused by
    Storm's δ-upper property at that cell alone, and by check's own ``V step`` there."""
    pytest.importorskip("stormpy")
    from satsynth.abstraction.finite import load
    from satsynth.abstraction.partition_probability import partition_imdp
    from satsynth.abstraction.refine import LevelCache
    d, p, sets = refined
    assert _storm(capsys, d, 0) == {}
    s = load(SPIRAL).with_eta(["0.2"])
    a = partition_imdp(s, manifest.open_run(d, refined=True).partition(), LevelCache(s))
    x, gap = tightest_v_cell(a, None, sets, p)
    assert gap < 1e-4
    v = p.v_lower.copy()
    v[x] += 1e-3
    m = _mutant(d, tmp_path, "raised_storm", replace(p, v_lower=v))
    assert _storm(capsys, m, 1) == {"V ≤ δ-upper (p_lo = 0 raised to δ = 1e-09, the run's "
                                    "controller)": [x]}
    bad = {k: r for k, r in _check(capsys, m, 1).items() if r["status"] == "fails"}
    assert set(bad) == {"V step"} and bad["V step"]["failure"]["cell"] == x, bad
