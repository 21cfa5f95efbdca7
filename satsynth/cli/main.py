"""The ``satsynth`` command line: the parser, the commands, and the exit codes.

Exit codes: 0 success, 2 bad input (one message naming the field and the fix; running out of
memory included, with the same advice as the up-front estimate), 1 internal or solver failure,
130 interrupted (Ctrl-C: ``satsynth: interrupted``, no traceback). Each command family is one
module of this package with ``register(sub)``, which adds its sub-parsers and sets
``func(args) -> int`` (:data:`COMMANDS`).
"""
from __future__ import annotations

import argparse
import logging
import sys

from ..errors import SolverError, SpecError
from . import crosscheck, export, interop, run, simulate, verify
from .common import memory_error_message

#: the exit code of an interrupted command (128 + SIGINT, as a shell reports it)
EXIT_INTERRUPTED = 130

#: the command families, in the order ``satsynth --help`` lists them
COMMANDS = (run, simulate, export, verify, crosscheck, interop)


def build_parser() -> argparse.ArgumentParser:
    """The ``satsynth`` argument parser: global options, then one sub-parser per command."""
    p = argparse.ArgumentParser(prog="satsynth", description=(
        "Synthesise controllers that make a stochastic system visit a target infinitely often "
        "with probability 1 (Majumdar, Mallik, Soudjani, HSCC 2020)."))
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    p.add_argument("-v", "--verbose", action="store_true", help="log fixpoint entry and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return p


def main(argv=None) -> int:
    """The command line: run one command and return its exit code (0 success, 2 bad input,
    1 internal or solver failure, 130 interrupted)."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except SpecError as exc:
        print(f"satsynth: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:   # argparse: --help (0) or a usage error (2); main returns codes
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except KeyboardInterrupt:
        print("satsynth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    logging.basicConfig(level=logging.DEBUG if args.debug else
                        logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    for k in ("steps", "samples", "trajectories", "jobs", "seed"):
        v = getattr(args, k, None)
        if v is not None and v < 0:
            print(f"satsynth: error: --{k}: must not be negative — give a number >= 0",
                  file=sys.stderr)
            return 2
    try:
        return int(args.func(args) or 0)
    except SpecError as exc:
        print(f"satsynth: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"satsynth: solver failure: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("satsynth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print(f"satsynth: error: {memory_error_message(args)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if args.debug:
            raise
        print(f"satsynth: internal error: {type(exc).__name__}: {exc} (rerun with --debug for "
              "the traceback, and please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
