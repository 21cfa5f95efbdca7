"""Paths come from the user, never from the spec; and they are checked before any work
(issue 10, README "Resource guards and paths").

* :func:`default_run_dir` — ``runs/NAME`` only for a *safe* spec name (letters, digits and
  ``-_.``, no separator, no leading dot, at most :data:`MAX_NAME` characters); any other name is
  a label that names no directory: the run needs ``--out``.
* :func:`check_output_file` / :func:`check_output_dir` — an output path given on the command
  line: its nearest existing ancestor is a writable directory (the rest is created), it is not
  a directory where a file is meant or a file where a directory is meant, it is writable, and
  it is none of the command's input files, and it is not inside a run directory
  (:func:`run_directory_of`: the run being read, or any directory holding the ``manifest.json``
  of a satsynth run — a file written there would change a run every reader verifies). A FIFO
  or a character device (``/dev/null``) is written directly, so its directory need not be
  writable; a socket or a block device is refused (:func:`~satsynth.formats.atomic.output_kind`).
  A bad one is a SpecError naming the option (exit 2) — raised before the command computes
  anything.
* run directories are checked by :func:`check_run_target`: :func:`satsynth.formats.manifest.
  check_target` (``--force``), and never inside another run.
"""
from __future__ import annotations

import io
import json
import os
import re
import stat
import sys
from pathlib import Path
from typing import Iterable

from ..errors import SpecError
from ..formats import manifest
from ..formats.atomic import output_kind, probe_writable

#: the characters of a spec name that may name the default run directory
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
MAX_NAME = 100


def default_run_dir(name: str) -> Path:
    """``runs/NAME`` for a safe name; otherwise a SpecError on ``name`` asking for ``--out``."""
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name) or len(name) > MAX_NAME:
        raise SpecError("name", f"{str(name)[:60]!r} cannot name the default directory runs/NAME "
                        "(a name is a label; only letters, digits and -_. without a leading dot, "
                        f"at most {MAX_NAME} characters, make a directory name)",
                        "give --out DIR, or such a name")
    return Path("runs") / name


def _ancestor_ok(p: Path, option: str) -> None:
    parent = p.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise SpecError(option, f"{parent} is a file, so {p} cannot be created",
                        "give a path under a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SpecError(option, f"{parent} is not writable", "give a directory you can write to")
    probe_writable(parent, option)


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def _holds_run(d: Path) -> bool:
    """Whether the directory ``d`` is (or was) a satsynth run, into which nothing is written: it
    has a ``manifest.json`` entry that is not a readable manifest of another format (a damaged
    run — truncated, garbage, a directory — is still a run), or, with no manifest at all, two
    or more of a run's own files (a run whose manifest was lost)."""
    mp = d / manifest.MANIFEST
    try:
        if os.path.lexists(mp):
            if not mp.is_file() or mp.stat().st_size > 1 << 24:
                return True
            doc = json.loads(mp.read_bytes())
            return not isinstance(doc, dict) or doc.get("format") in (manifest.FORMAT, None)
        own = manifest.RUN_FILES - {manifest.MANIFEST}
        return sum(1 for e in d.iterdir() if e.name in own) >= 2
    except (OSError, ValueError):
        return True     # (unreadable: do not write into it)


def run_directory_of(p: Path, itself: bool = False) -> Path | None:
    """The run directory ``p`` lies in (any existing ancestor of its resolved path that holds a
    run; ``itself``: ``p`` counts too), or None."""
    try:
        q = p.resolve()
    except (OSError, RuntimeError):
        q = p.absolute()
    for d in ([q] if itself else []) + list(q.parents):
        if d.is_dir() and _holds_run(d):
            return d
    return None


def _not_in_run(p: Path, option: str, what: str, itself: bool = False) -> None:
    run = run_directory_of(p, itself)
    if run is not None:
        where = "is the run directory" if run == p.resolve() else "is inside the run directory"
        raise SpecError(option, f"{p} {where} {run}: writing there would change a run that "
                        "every reader verifies against its manifest",
                        f"give an output {what} outside the run")


def _not_an_input(p: Path, option: str, inputs: Iterable[str | None], what: str,
                  stream: bool = False) -> None:
    """The output ``p`` is none of the command's inputs, lies in no run directory, and its
    parent can be written (a ``stream``, written directly, needs no parent)."""
    for other in inputs:
        if other and _same(p, Path(other)):
            raise SpecError(option, f"{p} is also an input of this command",
                            f"give another output {what}")
    _not_in_run(p, option, what, itself=what == "directory")
    if not stream:
        _ancestor_ok(p, option)


def spec_inputs(spec: str | None) -> list[str | None]:
    """The files a spec makes a command read: the spec and the HOA file its ``[spec]`` table
    names (``automaton = "FILE.hoa"``, relative to the spec), so that no output replaces it.
    An unreadable spec is the spec loader's to report: then just the spec."""
    if not spec:
        return [spec]
    import tomllib
    try:
        if not Path(spec).is_file():   # a stream (a pipe as /dev/stdin) is read once: by
            return [spec]              # the loader (which refuses one that never ends)
        table = tomllib.loads(Path(spec).read_text()).get("spec")
    except (OSError, ValueError):
        return [spec]
    hoa = table.get("automaton") if isinstance(table, dict) else None
    out: list[str | None] = [spec]
    if isinstance(hoa, str) and hoa:
        out.append(str(Path(spec).parent / hoa))
    return out


def check_output_file(path: str | None, option: str, inputs: Iterable[str | None] = ()) -> Path:
    """An output *file* from the command line, checked (the module docstring)."""
    if path is None or str(path).strip() == "":
        raise SpecError(option, "no file given", f"add {option} FILE")
    p = Path(path)
    if p.is_dir():
        raise SpecError(option, f"{p} is a directory, expected a file", "give a file name")
    if str(path).endswith(("/", os.sep)):   # (Path drops the slash: it would name a file)
        raise SpecError(option, f"{path} ends in {os.sep}, so it names a directory, expected "
                        "a file", "give a file name")
    kind = output_kind(p, option)    # a socket, a block device: refused
    if p.exists() and not os.access(p, os.W_OK):
        raise SpecError(option, f"{p} is not writable", "give a file you can write")
    _not_an_input(p, option, inputs, "file", stream=kind == "stream")
    return p


def check_output_dir(path: str | None, option: str, inputs: Iterable[str | None] = ()) -> Path:
    """An output *directory* (files are written into it) from the command line, checked."""
    if path is None or str(path).strip() == "":
        raise SpecError(option, "no directory given", f"add {option} DIR")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise SpecError(option, f"{p} is a file, expected a directory", "give a directory")
    if p.is_dir() and not os.access(p, os.W_OK | os.X_OK):
        raise SpecError(option, f"{p} is not writable", "give a directory you can write to")
    _not_an_input(p, option, inputs, "directory")
    return p


def check_run_target(path: Path | str, force: bool, option: str) -> None:
    """A run directory to write (``run --out``, ``scots-import -o``, ``abstraction-run
    --out``): :func:`satsynth.formats.manifest.check_target`, and not inside another run."""
    _not_in_run(Path(path), option, "directory")
    manifest.check_target(path, force, option)


def distinct(option_paths: Iterable[tuple[str, Path | None]]) -> None:
    """Refuse two options naming the same output file (``-o X --varmap X``)."""
    seen: list[tuple[str, Path]] = []
    for option, p in option_paths:
        if p is None:
            continue
        for o2, q in seen:
            if _same(p, q):
                raise SpecError(option, f"{p} is also given as {o2}", "give two different files")
        seen.append((option, p))


#: the options that name a command's output files
OUTPUT_OPTIONS = ("output", "out", "varmap", "checkpoint")


def output_is_stdout(args) -> bool:
    """Whether one of the command's outputs is the file or pipe the standard output goes to
    (``plot -o /dev/stdout > fig.png``, ``plot -o /dev/stdout | display``, ``-o fig.png >
    fig.png``): then the command's messages go to stderr, so that they do not corrupt what it
    writes (``main``). A character device (a terminal, /dev/null) keeps nothing: not counted."""
    try:
        out = os.fstat(sys.stdout.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return False   # (no descriptor: a captured stdout in a test or a notebook)
    if stat.S_ISCHR(out.st_mode):
        return False
    for key in OUTPUT_OPTIONS:
        v = getattr(args, key, None)
        try:
            st = os.stat(v) if isinstance(v, str) else None
        except OSError:
            continue
        if st is not None and (st.st_dev, st.st_ino) == (out.st_dev, out.st_ino):
            return True
    return False
