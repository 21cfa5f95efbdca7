"""examples/notebook.py runs from top to bottom as a script (issue 13 §4) and makes its figures."""
from __future__ import annotations

import runpy

from support import ROOT


def test_notebook_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    ns = runpy.run_path(str(ROOT / "examples" / "notebook.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "W_under 372 of 376 cells, ratio 98.9%" in out
    assert "same W_under: True" in out
    for f in ("robot.png", "dubins.png", "robot-run/summary.json", "robot-run/geometry.json"):
        assert (tmp_path / "notebook-figures" / f).stat().st_size > 0
    # the notebook's objects are what the API promises
    assert ns["g"]["w_under"].shape == (20, 20)
    assert "<table>" in ns["robot"]._repr_html_()
    assert ns["again"].summary()["w_under"] == 372
