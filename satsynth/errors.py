"""The three ways satsynth stops, each with its exit code (README, "Exit codes").

* :class:`SpecError` — bad input: a malformed or inconsistent spec, option or file. It names the
  offending field and the fix; the CLI prints it and exits 2 (no traceback).
* :class:`SolverError` — a solver answered ``unknown``, timed out or contradicted itself: a
  failure, never a pass (SPEC §8). Exit 1.
* :class:`InternalError` — an invariant of satsynth itself does not hold (a bug; please report
  it). Exit 1. Raised instead of ``assert`` wherever a user relies on the check, so that it also
  holds under ``python -O``.
"""
from __future__ import annotations


class SpecError(ValueError):
    """A malformed or inconsistent system description, option or input file.

    ``field`` is the dotted name of the offending field (``"grid.eta"``, ``"dynamics.x2"``) or
    the file, ``problem`` what is wrong with it, ``fix`` what to do about it.
    """

    def __init__(self, field: str, problem: str, fix: str = ""):
        self.field = field
        self.problem = problem
        self.fix = fix
        msg = f"{field}: {problem}"
        if fix:
            msg += f" — {fix}"
        super().__init__(msg)


class SolverError(RuntimeError):
    """A solver answered ``unknown``, timed out, or contradicted itself."""


class InternalError(RuntimeError):
    """An invariant of satsynth does not hold: a bug in satsynth, not in the input."""

