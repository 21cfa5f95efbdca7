"""The command line floor: ``satsynth COMMAND ...`` (README, "Commands").

:mod:`.main` builds the parser from one module per command family — :mod:`.run`,
:mod:`.simulate` (simulate, plot), :mod:`.export`, :mod:`.verify`, :mod:`.crosscheck`,
:mod:`.interop` (SCOTS, abstraction JSON) — and maps errors to exit codes; :mod:`.common` holds
what they share. Only this package imports :mod:`argparse`.
"""
from .main import main

__all__ = ["main"]
