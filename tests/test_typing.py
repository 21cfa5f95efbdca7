"""The package type-checks: mypy with the configuration of pyproject.toml (``[tool.mypy]``).

This is how CI runs mypy: the test suite is the one command CI runs (README, "Run the tests").
"""
from __future__ import annotations

from pathlib import Path

from mypy import api

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_passes_on_the_package():
    out, err, status = api.run(["--config-file", str(ROOT / "pyproject.toml"),
                                "--no-incremental", str(ROOT / "satsynth")])
    errors = [line for line in out.splitlines() if ": error:" in line]
    assert status == 0 and not errors, out + err
