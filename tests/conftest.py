"""Fixtures shared by the test suite; plain helpers live in ``support.py`` (imported by name:
pytest puts this folder on ``sys.path``)."""
from __future__ import annotations

import pytest

from support import load_example
from satsynth.synthesis import pipeline


@pytest.fixture(scope="session")
def dubins_fine():
    """dubins at η = 0.1: the coarsest grid with a non-empty W̲ (S2 is 0.12 − η wide in x3)."""
    s = load_example("dubins", [0.1])
    return s, pipeline.run(s, extras=False)
