"""Issue 19's leftovers: ``--x0``, ``--timeout`` and ``--tolerance`` read exactly, as ``--eta``
is (``exact_decimal``): ±inf and NaN are exit 2 naming the option; a value that would round
to 0 as a double (``1e-400``) is refused for a timeout or a tolerance; and an ``--x0`` is
simulated from the nearest double in the cell of the point as written (on examples/line.toml,
η = 0.1 on [0, 1.2]: the grid line 0.3 is no double, and its nearest double 0.29999999999999998
lies in the cell below)."""
from __future__ import annotations

import json
import math

import pytest

from satsynth.cli import main

from support import EXAMPLES

LINE = str(EXAMPLES / "line.toml")


def _start(capsys, x0: str) -> tuple[float, str]:
    assert main(["simulate", LINE, f"--x0={x0}", "--steps", "1", "--json"]) == 0
    traj = json.loads(capsys.readouterr().out)["trajectories"][0]
    return traj["x0"][0], traj["status"]


@pytest.mark.parametrize("x0, start, status", [
    ("0.3", math.nextafter(0.3, 1), "ok"),                     # on the line: the cell above
    ("0.30000000000000000001", math.nextafter(0.3, 1), "ok"),  # above the line, below its double
    ("0.29999999999999999999", 0.3, "ok"),                     # below the line: 0.3 is below too
    ("1.2", 1.2, "ok"),                                        # hi: the last cell is closed
    ("1e-400", 0.0, "ok"),                                     # 0 is in the same cell
])
def test_x0_starts_in_the_cell_written(capsys, x0, start, status):
    assert _start(capsys, x0) == (start, status)


@pytest.mark.parametrize("x0", ["1.20000000000000000001", "-1e-400"])   # just outside [0, 1.2]
def test_x0_just_outside_is_refused(capsys, x0):
    """(These started and stopped at once as left-region; a start outside is bad input.)"""
    assert main(["simulate", LINE, f"--x0={x0}", "--steps", "1"]) == 2
    assert capsys.readouterr().err == (f"satsynth: error: --x0: {x0} is outside the working "
                                       "region [0, 1.2] — give a start inside it\n")


@pytest.mark.parametrize("option, value, argv", [
    ("--x0", "inf", ["simulate", LINE]), ("--x0", "nan", ["simulate", LINE]),
    ("--x0", "1e400", ["simulate", LINE]),
    ("--timeout", "nan", ["verify-reach", LINE]), ("--timeout", "inf", ["verify-reach", LINE]),
    ("--timeout", "1e-400", ["verify-reach", LINE]),
    ("--timeout", "1e-400", ["check", LINE, "--controller", "x.npz"]),
    ("--tolerance", "1e-400", ["run", LINE, "--probability"]),
    ("--tolerance", "-inf", ["run", LINE, "--probability"]),
    ("--tolerance", "nan", ["simulate", LINE, "--probability"]),
])
def test_unholdable_option_values_are_refused(capsys, option, value, argv):
    assert main(argv + [f"{option}={value}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"satsynth: error: {option}: "), err
    assert value in err, err
    if value == "1e-400":
        assert "below the smallest double" in err, err
