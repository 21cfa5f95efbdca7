"""satsynth — symbolic synthesis of almost-sure Büchi controllers for stochastic systems.

The public entry points: :func:`make_system` (Python API) and :func:`load` (TOML) describe a
system; :func:`satsynth.pipeline.run` synthesises; :mod:`satsynth.fixpoints` holds the
fixed points of SPEC §4 over any backend of :mod:`satsynth.algebra`.
"""
from .errors import SolverFailure, SpecError
from .expr import cos, exp, sin, sqrt
from .spec import load
from .system import System, make_system

__all__ = ["SpecError", "SolverFailure", "make_system", "System", "load",
           "sin", "cos", "exp", "sqrt"]
__version__ = "0.1.0"
