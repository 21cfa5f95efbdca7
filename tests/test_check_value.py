"""Step two's V checked by ``satsynth check`` itself (exact rationals, satsynth/verify/
check_value.py) and by ``check --storm`` (issue 22 item "a V raised by 10⁻³"; SPEC §9;
docs/checking.md, "Step two's bound V"): the run's V is accepted by both, and each mutant —
V + 10⁻³ on the cell where Storm's upper reference is tightest, V > 0 on a cell of L̄ (from which
no path reaches W̲), an input whose every successor is worth 0 — is refused by both, naming the
mutated cell."""
from __future__ import annotations

import importlib.util
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from satsynth.abstraction.core import abstract
from satsynth.formats import manifest
from satsynth.formats.probability import load_probability, save_probability
from satsynth.verify.check_value import ValueClaim, check_value, exact_ints

from support import EXAMPLES, load_example, reseal, run_cli, tightest_v_cell

SPIRAL = EXAMPLES / "spiral.toml"
#: the Storm half of each test runs where stormpy is installed (CI installs it: .ci/run)
STORM = importlib.util.find_spec("stormpy") is not None


@pytest.fixture(scope="module")
def spiral(tmp_path_factory):
    d = tmp_path_factory.mktemp("value") / "spiral"
    from satsynth.cli import main
    assert main(["run", str(SPIRAL), "--eta", "0.1", "--probability", "--out", str(d),
                 "-q"]) == 0
    s = load_example("spiral", [0.1])
    run = manifest.open_run(d)
    return d, s, abstract(s), run.probability(), run.sets()


def _mutant(d, tmp_path, name, p):
    """A copy of the run with ``p`` as its probability.npz, the manifest resealed."""
    m = tmp_path / name
    shutil.copytree(d, m)
    run = manifest.open_run(d)
    _, grid = load_probability(run.open("probability.npz"), "probability.npz")
    save_probability(p, grid, m / "probability.npz")
    reseal(m)
    return m


def _both(capsys, m):
    """(check's JSON, check --storm's JSON or None without stormpy), each command's exit code
    asserted to be 1."""
    rc, out, err = run_cli(capsys, ["check", str(SPIRAL), "--run", str(m), "--no-z3", "--json",
                                    "-q", "--checkpoint", str(m.parent / f"{m.name}.jsonl")])
    assert out.startswith("{"), err
    own = json.loads(out)
    assert rc == 1 and own["verdict"] == "refuted", out
    if not STORM:
        return own, None
    rc, out, err = run_cli(capsys, ["check", str(SPIRAL), "--run", str(m), "--storm", "--json"])
    st = json.loads(out)
    assert rc == 1 and st["verdict"] == "refuted", out
    return own, st


def _storm_failing(st) -> dict | None:
    """Storm's failing properties and their cells (None: no stormpy, nothing to compare)."""
    if st is None:
        return None
    return {p["property"]: p["failing_cells"] for p in st["properties"] if p["failing"]}


def test_the_true_v_is_accepted_by_both(spiral, capsys):
    d, s, a, p, sets = spiral
    rc, out, err = run_cli(capsys, ["check", str(SPIRAL), "--run", str(d), "--no-z3", "--json",
                                    "-q", "--checkpoint", str(d.parent / "c.jsonl")])
    rep = json.loads(out)
    assert rc == 0, out
    rows = {c["condition"]: c for c in rep["conditions"]}
    band = int(((p.v_lower > 0) & ~sets["w_under"]).sum())
    assert band > 100
    for cond in ("V domain", "V step", "V reach"):
        assert rows[cond]["status"] == "holds" and rows[cond]["failing"] == 0, rows[cond]
        assert rows[cond]["detail"].startswith(f"{band} state(s)")
    if STORM:
        rc, out, err = run_cli(capsys, ["check", str(SPIRAL), "--run", str(d), "--storm",
                                        "--json"])
        assert rc == 0 and json.loads(out)["verdict"] == "certified", out


def test_a_raised_v_is_refused_by_both(spiral, tmp_path, capsys):
    """V + 10⁻³ where V is within 10⁻⁴ of Storm's upper reference of the run's controller
    (which bounds the true value from above): the raised V exceeds the true value."""
    pytest.importorskip("stormpy")
    d, s, a, p, sets = spiral
    x, gap = tightest_v_cell(a, s.noise_model, sets, p)
    assert gap < 1e-4
    v = p.v_lower.copy()
    v[x] += 1e-3
    own, st = _both(capsys, _mutant(d, tmp_path, "raised", replace(p, v_lower=v)))
    bad = {c["condition"]: c for c in own["conditions"] if c["status"] == "fails"}
    assert set(bad) == {"V step"} and bad["V step"]["failure"]["cell"] == x, bad
    assert _storm_failing(st) == {"V ≤ δ-upper (p_lo = 0 raised to δ = 1e-09, the run's "
                                  "controller)": [x]}


def test_v_on_a_cell_without_a_path_is_refused_by_both(spiral, tmp_path, capsys):
    """V = 0.3 on a cell of L̄ (SPEC §9: V = 0 there, no path reaches W̲), with an input."""
    d, s, a, p, sets = spiral
    y = int(np.flatnonzero(sets["l_over"] & a.valid & ~sets["w_under"])[0])
    v, t = p.v_lower.copy(), p.table.copy()
    v[y], t[y] = 0.3, 0
    own, st = _both(capsys, _mutant(d, tmp_path, "nopath", replace(p, v_lower=v, table=t)))
    bad = {c["condition"]: c["failure"]["cell"] for c in own["conditions"]
           if c["status"] == "fails"}
    assert bad == {"V step": y, "V reach": y}, bad
    fails = _storm_failing(st)
    assert fails is None or (list(fails.values()) == [[y]]
                             and "V ≤ δ-upper" in next(iter(fails))), fails


def test_a_wrong_input_is_refused_by_both(spiral, tmp_path, capsys):
    """The input of a cell with V > 0 replaced by one whose every successor (and φ) is worth 0
    — outside W̲ with V = 0, hence no input: the controller stops there — so its value is 0."""
    d, s, a, p, sets = spiral
    U, w = a.n_inputs, sets["w_under"]
    found = None
    for x in np.flatnonzero((p.v_lower > 0) & ~w).tolist():
        for u in range(U):
            succ = a.f_over.members(x * U + u)
            if u != p.table[x] and not w[succ].any() and (p.v_lower[succ] == 0).all():
                found = (x, u)
                break
        if found:
            break
    assert found is not None
    x, u = found
    t = p.table.copy()
    t[x] = u
    own, st = _both(capsys, _mutant(d, tmp_path, "input", replace(p, table=t)))
    bad = {c["condition"]: c["failure"] for c in own["conditions"] if c["status"] == "fails"}
    assert bad["V step"]["cell"] == x and bad["V step"]["input"] == u, bad
    assert bad["V reach"]["cell"] == x, bad
    fails = _storm_failing(st)
    assert fails is None or (len(fails) == 1 and x in next(iter(fails.values()))), fails


def test_exact_integers_and_a_hand_made_imdp():
    """2^1074·x exactly for doubles; on the three-state IMDP of test_storm (q0 → q0 [0.2, 0.5],
    the trap q1 [0, 0.3], the goal q2 [0.3, 0.6], each bound a double rounded outward) nature
    fills q1 to its upper bound and leaves q2 at its lower one, so V ≤ T V iff
    V·(hi₁ + lo₂) ≤ lo₂: ``V step`` holds exactly up to V* = lo₂/(hi₁ + lo₂) (just under 1/2)
    and fails at the next double."""
    from fractions import Fraction
    assert exact_ints(np.array([0.5, 1.0, 2.0 ** -1074, 0.0])) == [
        1 << 1073, 1 << 1074, 1, 0]
    from satsynth.abstraction.finite import load
    from test_storm import THREE
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as td:
        f = Path(td) / "three.toml"
        f.write_text(THREE)
        a = load(f)
    b = a.probabilities
    lo2, hi1 = Fraction(float(b.p_lo[2])), Fraction(float(b.p_hi[1]))
    star = lo2 / (hi1 + lo2)
    below = float(star)
    if Fraction(below) > star:
        below = float(np.nextafter(below, 0.0))
    goal = np.array([[False, False, True]])

    def verdicts(v0):
        v = np.array([[v0, 0.0, 1.0]])
        t = np.array([[0, -1, -1]])
        return {x.condition: x.holds for x in check_value(
            a, None, ValueClaim(v, t, goal), lambda *args: {"args": args})}
    assert abs(below - 0.5) < 1e-15
    assert verdicts(below) == {"V domain": True, "V step": True, "V reach": True}
    assert verdicts(float(np.nextafter(below, 1.0)))["V step"] is False
    assert verdicts(0.0) == {"V domain": True, "V step": True, "V reach": True}


def test_a_step_two_input_outside_the_inputs_is_refused(spiral):
    """The controlled reference refuses an input index it would read as another cell's pair."""
    from satsynth.errors import SpecError
    from satsynth.synthesis.explicit_models import interval_mdp
    d, s, a, p, sets = spiral
    t = p.table.copy()
    t[int(np.flatnonzero(t >= 0)[0])] = a.n_inputs
    with pytest.raises(SpecError, match="step-two input outside"):
        interval_mdp(a, sets["w_under"], sets["l_over"], s.noise_model, "delta", controller=t)
