"""The one exception type for bad input, and the one for solver failures.

Every user-facing check raises :class:`SpecError` naming the offending field and the fix; the
CLI prints its message and exits 2 (no traceback).  :class:`SolverFailure` is raised when a
solver answers ``unknown`` or times out: that is a failure, never a pass (SPEC §8).
"""
from __future__ import annotations


class SpecError(ValueError):
    """A malformed or inconsistent system description or option.

    ``field`` is the dotted name of the offending field (``"grid.eta"``, ``"dynamics.x2"``),
    ``fix`` says what to do about it.
    """

    def __init__(self, field: str, problem: str, fix: str = ""):
        self.field = field
        self.problem = problem
        self.fix = fix
        msg = f"{field}: {problem}"
        if fix:
            msg += f" — {fix}"
        super().__init__(msg)


class SolverFailure(RuntimeError):
    """A solver answered ``unknown``, timed out, or contradicted itself."""
