"""The ``satsynth`` command line: the parser, the commands, and the exit codes.

Exit codes: 0 success, 2 bad input (one message naming the field and the fix; running out of
memory included, with the same advice as the up-front estimate), 1 a refuted claim (the
command's own verdict), an internal or a solver failure, 130 interrupted (Ctrl-C:
``satsynth: interrupted``, no traceback). Each command family is one
module of this package with ``register(sub)``, which adds its sub-parsers and sets
``func(args) -> int`` (:data:`COMMANDS`).
"""
from __future__ import annotations

import argparse
import errno
import math
import re
import sys
from contextlib import redirect_stdout
from types import ModuleType
from typing import Mapping

from ..errors import SolverError, SpecError
from .closed_stdout import ClosedPipeStdout

#: the exit code of an interrupted command (128 + SIGINT, as a shell reports it)
EXIT_INTERRUPTED = 130


def commands() -> tuple[ModuleType, ...]:
    """The command families, in the order ``satsynth --help`` lists them. Imported here, not
    at the top: they bring numpy, z3 and matplotlib (about a second), and a Ctrl-C meanwhile
    must still be exit 130 (:func:`main`), so this module imports nothing heavy itself."""
    from . import automaton, check, crosscheck, export, interop, run, simulate, verify
    return (run, simulate, export, verify, check, crosscheck, interop, automaton)


class OneLineParser(argparse.ArgumentParser):
    """A parser whose usage errors are one line, as every bad input is (README, "Exit codes":
    the field and the fix): ``PROG: error: MESSAGE (see PROG --help)`` and exit 2, instead of
    argparse's usage block before the message. Sub-parsers are of the same class (argparse's
    default ``parser_class``), so every command's errors are; an unrecognized argument, which
    argparse reports from the top parser, is reported by the command's (``commands``)."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.commands: Mapping[str, argparse.ArgumentParser] = {}

    def error(self, message: str):
        one = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        ns, extra = self.parse_known_args(args, namespace)
        if extra:
            self.commands.get(getattr(ns, "command", None), self).error(
                f"unrecognized arguments: {' '.join(extra)}")
        return ns


def build_parser() -> argparse.ArgumentParser:
    """The ``satsynth`` argument parser: global options, then one sub-parser per command."""
    p = OneLineParser(prog="satsynth", description=(
        "Synthesise controllers that make a stochastic system visit a target infinitely often "
        "with probability 1 (Majumdar, Mallik, Soudjani, HSCC 2020)."))
    add_global_options(p, top=True)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in commands():
        module.register(sub)
    p.commands = sub.choices
    for sp in sub.choices.values():      # the same options after the command name
        add_global_options(sp, top=False)
    return p


def add_global_options(p, top: bool) -> None:
    """``-v``/``-vv``, ``--log-level``, ``-q`` and ``--debug``, accepted before the command
    (``top``) and after it (there without defaults, so they never undo what came before). A
    command that defines one of them itself keeps its own."""
    from .common import LOG_LEVELS

    def d(value):
        return value if top else argparse.SUPPRESS
    options = (
        (("-v", "--verbose"), dict(action="count", default=d(0),
                                   help="log more: -v fixed points entering and leaving, "
                                   "-vv everything")),
        (("--log-level",), dict(type=str.upper, choices=LOG_LEVELS, default=d(None),
                                help="the logging level (overrides -v)")),
        (("-q", "--quiet"), dict(action="store_true", default=d(False),
                                 help="no progress display (and, for run, no summary)")),
        (("--debug",), dict(action="store_true", default=d(False),
                            help="show tracebacks and debug logs")))
    for flags, kw in options:
        try:
            p.add_argument(*flags, **kw)
        except argparse.ArgumentError:   # the command has its own option of that name
            pass


#: options whose value may start with "-" (a negative coordinate)
_NEGATIVE_OK = ("--x0", "--memory-limit")   # (a negative limit then gets its own message)
_NUMBERS = re.compile(r"-[0-9.]")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--x0 -1,-2.5`` as ``--x0=-1,-2.5``: argparse would read ``-1,-2.5`` as an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in _NEGATIVE_OK and i + 1 < len(argv) and _NUMBERS.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def non_finite_option(args) -> str | None:
    """The message for the first numeric option given as ±inf or NaN (``--eta inf``,
    ``--timeout nan``; argparse's ``float`` takes them): every option is a finite number, or
    refused naming it (issue 19 D6). None when all are finite."""
    for dest, value in sorted(vars(args).items()):
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                return (f"--{dest.replace('_', '-')}: {v} is not a finite number — give a "
                        "finite one")
    return None


def is_interrupt(exc: BaseException) -> bool:
    """Ctrl-C seen inside a solver's C code: pysat's solvers turn SIGINT into their own
    ``pysolvers.error("Caught keyboard interrupt")`` instead of a :class:`KeyboardInterrupt`."""
    return type(exc).__module__ == "pysolvers" and "keyboard interrupt" in str(exc).lower()


def main(argv=None) -> int:
    """The command line: run one command and return its exit code (0 success, 2 bad input,
    1 a refuted claim or an internal or solver failure, 130 interrupted — from the first
    import on, so that a Ctrl-C while z3 and numpy load is one line too, not a traceback). A reader of stdout that
    leaves early (``| head``) costs only the output it misses (:mod:`.closed_stdout`)."""
    real_stdout = sys.stdout
    if real_stdout is not None:     # (None: started with fd 1 closed; argparse and print
        sys.stdout = ClosedPipeStdout(real_stdout)   # fall back or drop on their own)
    try:
        return _command_line(argv)
    except KeyboardInterrupt:
        print("satsynth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if real_stdout is not None:
            sys.stdout.flush()  # (what is buffered, while a broken pipe is still dropped)
            sys.stdout = real_stdout


def _command_line(argv) -> int:
    """:func:`main` once it may import: parse, then run the command, mapping its errors to
    exit codes."""
    from .common import OptionError, configure_logging, memory_error_message
    from .paths import output_is_stdout
    try:
        parser = build_parser()
        args = parser.parse_args(join_negative_values(list(sys.argv[1:] if argv is None
                                                            else argv)))
    except SpecError as exc:
        print(f"satsynth: error: {exc}", file=sys.stderr)
        return 2
    except OptionError as exc:   # a numeric option that is no exact number (common.exact_number)
        print(f"satsynth: error: {exc.error}", file=sys.stderr)
        return 2
    except SystemExit as exc:   # argparse: --help (0) or a usage error (2); main returns codes
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    configure_logging(args)
    bad = non_finite_option(args)
    if bad:
        print(f"satsynth: error: {bad}", file=sys.stderr)
        return 2
    for k in ("steps", "samples", "trajectories", "jobs", "seed", "batch"):
        v = getattr(args, k, None)
        if v is not None and v < 0:
            print(f"satsynth: error: --{k}: must not be negative — give a number >= 0",
                  file=sys.stderr)
            return 2
    try:
        if output_is_stdout(args):   # (plot -o /dev/stdout > fig.png: messages to stderr)
            with redirect_stdout(sys.stderr):
                return int(args.func(args) or 0)
        return int(args.func(args) or 0)
    except SpecError as exc:
        print(f"satsynth: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"satsynth: solver failure: {exc}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"satsynth: error: {memory_error_message(args)}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno not in _PLACE_ERRNOS:
            return _internal(args, exc)
        # (the atomic writer reports its own targets; this is any other write, a run's too)
        print(f"satsynth: error: cannot write {exc.filename or 'the output'}: {exc.strerror} — "
              "free some space, or write elsewhere", file=sys.stderr)
        return 2
    except Exception as exc:
        return _internal(args, exc)


def _internal(args, exc: Exception) -> int:
    """An exception satsynth did not expect: interrupted (130), or an internal error (1; with
    ``--debug`` the traceback)."""
    if is_interrupt(exc):
        print("satsynth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if args.debug:
        raise exc
    print(f"satsynth: internal error: {type(exc).__name__}: {exc} (rerun with --debug for "
          "the traceback, and please report it)", file=sys.stderr)
    return 1


#: write errors that are the file system's, not satsynth's (disk full, quota, file too large,
#: read-only): exit 2 wherever they happen (issue 19 D5)
_PLACE_ERRNOS = frozenset(getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS")
                          if hasattr(errno, n))


if __name__ == "__main__":
    sys.exit(main())
