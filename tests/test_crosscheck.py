"""``satsynth crosscheck``: agreement passes, an injected disagreement fails and is named."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from satsynth import algebra
from satsynth import cli
from satsynth.synthesis import crosscheck
from satsynth.synthesis import pipeline
from satsynth.abstraction import load
from satsynth.algebra.explicit import ExplicitAlgebra

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


class _Buggy(ExplicitAlgebra):
    """The explicit backend with wrong answers: Cpre_Fo and Apre never contain ``victim``."""

    name = "buggy"
    victim = None

    def _drop(self, out):
        if _Buggy.victim is not None:
            out = out.copy()
            out[_Buggy.victim] = False
        return out

    def cpre(self, rel, t, u=None, within=None):
        out = super().cpre(rel, t, u=u, within=within)
        return self._drop(out) if rel == "fo" else out

    def apre(self, t, s, u=None, within=None):
        return self._drop(super().apre(t, s, u=u, within=within))


@pytest.fixture
def buggy():
    # worklist=False: the μ-loops go through the (wrong) operators, not the one-pass lfp
    algebra.register("buggy-test")(lambda a, **kw: _Buggy(a, worklist=False, **kw))
    yield _Buggy
    algebra.unregister("buggy-test")
    _Buggy.victim = None


def test_agree_exit_0(capfd):
    rc = cli.main(["crosscheck", str(EXAMPLES / "robot.toml"), "--backends", "explicit,bdd"])
    out = capfd.readouterr().out
    assert rc == 0
    assert "crosscheck: AGREE" in out
    assert "w_under" in out and "controller" in out and "phase (s)" in out
    assert "372" in out          # |W̲| of robot η = 0.1 in the size table


def test_eta_option(capfd):
    rc = cli.main(["crosscheck", str(EXAMPLES / "dubins.toml"), "--eta", "0.2",
                   "--backends", "explicit,bdd", "--no-extras"])
    out = capfd.readouterr().out
    assert rc == 0 and "grid [10, 15, 32]" in out


def test_injected_disagreement_exit_1(buggy, capfd):
    s = load(EXAMPLES / "robot.toml")
    a, _ = pipeline.build_abstraction(s)
    ref = pipeline.synthesize(a)
    victim = int(np.flatnonzero(ref.sets["w_under"] & ~a.b_under)[0])
    buggy.victim = victim
    rc = cli.main(["crosscheck", str(EXAMPLES / "robot.toml"), "--backends", "explicit,buggy-test"])
    out = capfd.readouterr().out
    assert rc == 1
    assert "crosscheck: DISAGREE" in out
    assert f"id {victim} " in out           # the first differing cell is named
    assert "DISAGREE: explicit vs buggy-test" in out


def test_compare_names_controller_cells():
    a, _ = pipeline.build_abstraction(load(EXAMPLES / "robot.toml"))
    r0 = pipeline.synthesize(a)
    r1 = pipeline.synthesize(a, backend="bdd")
    assert crosscheck.compare(a, {"explicit": r0, "bdd": r1}) == []
    cell = int(np.flatnonzero(r1.controller.domain)[3])
    r1.controller.table = r1.controller.table.copy()
    r1.controller.table[cell] = (r1.controller.table[cell] + 1) % a.n_inputs
    d = crosscheck.compare(a, {"explicit": r0, "bdd": r1})
    assert [x.what for x in d] == ["controller"]
    assert d[0].cells.tolist() == [cell] and d[0].n_cells == 1


def test_misspelt_backend_is_exit_2_naming_it(capfd):
    """Issue 13: `--backends explicit,bddd,sat` was skipped with exit 0; now exit 2 before any
    work, naming the misspelt backend and the closest registered one."""
    rc = cli.main(["crosscheck", str(EXAMPLES / "two-cell.toml"),
                   "--backends", "explicit,bddd,sat"])
    cap = capfd.readouterr()
    assert rc == 2 and cap.out == ""
    assert "--backends: unknown backend 'bddd'" in cap.err and "did you mean 'bdd'?" in cap.err


def test_library_crosscheck_still_skips_unregistered_names(capfd):
    """The Python API keeps reporting an unregistered name as skipped (the CLI refuses it)."""
    from satsynth.abstraction import load
    log = []
    rep = crosscheck.crosscheck(load(EXAMPLES / "two-cell.toml"),
                                ["explicit", "no-such-backend", "bdd"], log=log.append)
    assert rep.ok and list(rep.results) == ["explicit", "bdd"]
    assert rep.skipped["no-such-backend"].startswith("not registered")
    assert any("skipping backend 'no-such-backend'" in m for m in log)


def test_fewer_than_two_backends_exit_2(capfd):
    rc = cli.main(["crosscheck", str(EXAMPLES / "two-cell.toml"), "--backends", "explicit"])
    assert rc == 2
    assert "fewer than two" in capfd.readouterr().err


def test_failing_backend_exit_1(capfd):
    def broken(a, **kw):
        class B(ExplicitAlgebra):
            def upre(self, *args, **kwargs):
                raise RuntimeError("boom")
        return B(a, worklist=False)      # W̄'s μ-loop calls upre
    algebra.register("broken-test")(broken)
    try:
        rc = cli.main(["crosscheck", str(EXAMPLES / "two-cell.toml"),
                       "--backends", "explicit,broken-test"])
    finally:
        algebra.unregister("broken-test")
    out = capfd.readouterr().out
    assert rc == 1 and "FAILED broken-test: RuntimeError: boom" in out
