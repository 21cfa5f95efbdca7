"""satsynth — symbolic synthesis of almost-sure Büchi controllers for stochastic systems.

After Majumdar, Mallik and Soudjani, *Symbolic Controller Synthesis for Büchi Specifications on
Stochastic Systems*, HSCC 2020. The public API::

    from satsynth import make_system, load, run, sin, cos
    system = load("examples/vanderpol.toml")      # or make_system(region=..., dynamics=...)
    result = run(system)                          # RunResult: .sets, .controller, .times
    result.controller([-1.0, -2.5])               # the input at a state, None outside W̲
    result.plot(); result.grid_sets(); result.to_json()   # a figure, arrays, the summary
    again = load_run("runs/vanderpol")            # a run directory as the same RunResult
    result = run(system, probability=True)        # + step two: result.probability.v_lower

* :func:`make_system`, :func:`load` — describe a system (Python, TOML); :class:`System`;
* :func:`abstract` — its finite abstraction (SPEC §3); :class:`Abstraction`;
* :func:`synthesize` — every set of SPEC §4 and the controller on one backend;
  :func:`run` — both; :class:`RunResult`, :class:`Controller`; :func:`load_run` — a run
  directory read back as its RunResult;
* :func:`step_two` — the lower bound on ``P(◇W̲)`` outside W̲ (SPEC §9);
  :class:`ProbabilityResult`;
* :class:`SpecError` (bad input), :class:`SolverError`, :class:`InternalError`.

The package is built in floors, each importing only those below it (docs/architecture.md):
``model`` → ``abstraction`` → ``algebra`` → ``synthesis`` → ``verify`` | ``formats`` | ``plot``
→ ``cli``.
"""
import importlib as _importlib
import logging as _logging
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # the names below, for the type checker; at run time they load on first use
    from .abstraction import Abstraction, abstract, load
    from .errors import InternalError, SolverError, SpecError
    from .formats.run_dir import load_run
    from .model.expr import cos, exp, sin, sqrt
    from .model.system import System, make_system
    from .synthesis.controller import Controller
    from .synthesis.pipeline import RunResult, run, step_two, synthesize
    from .synthesis.value import ProbabilityResult

#: where each public name lives. ``import satsynth`` itself imports none of them (nor numpy,
#: z3 or matplotlib): the command line must be able to catch a Ctrl-C from its first line on
#: (``satsynth.cli.main``, exit 130), which it cannot while this facade is still importing.
_HOMES = {
    "Abstraction": ".abstraction", "abstract": ".abstraction", "load": ".abstraction",
    "InternalError": ".errors", "SolverError": ".errors", "SpecError": ".errors",
    "load_run": ".formats.run_dir", "cos": ".model.expr", "exp": ".model.expr",
    "sin": ".model.expr", "sqrt": ".model.expr", "System": ".model.system",
    "make_system": ".model.system", "Controller": ".synthesis.controller",
    "RunResult": ".synthesis.pipeline", "run": ".synthesis.pipeline",
    "step_two": ".synthesis.pipeline", "synthesize": ".synthesis.pipeline",
    "ProbabilityResult": ".synthesis.value"}


def __getattr__(name: str):
    """A public name, imported on first use (PEP 562); the plot floor with it, which installs
    ``RunResult.plot``'s drawing function."""
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    _importlib.import_module(".plot", __name__)
    value = getattr(_importlib.import_module(home, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the public ones not yet imported included (tab completion)."""
    return sorted(set(globals()) | set(_HOMES))


__all__ = ["make_system", "load", "load_run", "System", "abstract", "Abstraction", "synthesize",
           "run", "RunResult", "Controller", "step_two", "ProbabilityResult", "SpecError",
           "SolverError", "InternalError", "sin", "cos", "exp", "sqrt"]
__version__ = "0.2.0"

# one logger per package (satsynth.synthesis, ...), silent unless the application (the CLI's
# -v/-vv/--log-level) configures them
_logging.getLogger(__name__).addHandler(_logging.NullHandler())
