"""Writing a run directory (docs/file-formats.md, "The run directory"; issue 10): the files a
run may hold, the guard on the target (:func:`check_target`) and the atomic writer
(:class:`RunWriter`); :mod:`.manifest` reads what this writes (its docstring gives the rules).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ..errors import SpecError
from .atomic import default_mode, probe_writable
from .automaton_file import NAME as AUTOMATON

MANIFEST = "manifest.json"
FORMAT = "satsynth-run"
VERSION = 1
#: every file a run directory may hold (others' files: probability.npz #12, certificate.npz #14)
RUN_FILES = frozenset({MANIFEST, "summary.json", "sets.npz", "controller.npz", "abstraction.npz",
                       "geometry.json", AUTOMATON,
                       "probability.npz", "certificate.npz",
                       "check-checkpoint.jsonl"})   # (check --run's proof checkpoint)

# -- the target directory ------------------------------------------------------------------------
def _is_run(path: Path) -> bool:
    names = {p.name for p in path.iterdir()}
    return MANIFEST in names or (bool(names) and names <= RUN_FILES)


def check_target(path: Path | str, force: bool = False, field_: str | None = None) -> None:
    """Whether a run may be written to ``path`` (the module docstring): raise a SpecError
    naming ``field_`` (default: the path) if not. Nothing is created."""
    p = Path(path)
    name = field_ or str(path)
    if p.is_symlink():
        raise SpecError(name, f"{p} is a symbolic link", "give the directory itself")
    if p.exists():
        if not p.is_dir():
            raise SpecError(name, f"{p} is a file, not a directory", "give a directory for the run")
        try:
            entries = list(p.iterdir())
        except OSError as exc:
            raise SpecError(name, f"{p} cannot be read ({exc.strerror})", "check the permissions") from None
        if entries and not _is_run(p):
            raise SpecError(name, f"{p} is a directory holding other files, not a satsynth run",
                            "give a new or empty directory")
        extra = sorted(e.name for e in entries if e.name not in RUN_FILES)
        if entries and force and extra:   # --force replaces a run, never anything else
            raise SpecError(name, f"{p} holds files that are not part of the run ("
                            + ", ".join(extra[:5]) + (", …" if len(extra) > 5 else "") + ")",
                            "move them out first, or give another directory")
        if entries and not force:
            raise SpecError(name, f"{p} already holds a run",
                            "give --force (force=True from Python) to replace it, or "
                            "another directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise SpecError(name, f"{p} is not writable", "check the permissions")
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise SpecError(name, f"{parent} is a file, so {p} cannot be created", "give another path")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SpecError(name, f"{parent} is not writable", "give a directory you can write to")
    probe_writable(parent, name)


def _fsync(path: Path, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    except OSError:       # a file system without fsync on directories: nothing more to do
        pass
    finally:
        os.close(fd)


def sha256(data: bytes) -> str:
    """The hex sha256 a manifest records of a file's bytes."""
    return hashlib.sha256(data).hexdigest()


class RunWriter:
    """``with RunWriter(out, meta, force) as tmp:`` write the run's files into the directory
    ``tmp``; on a clean exit the manifest is added and the directory renamed to ``out``
    (atomically, the module docstring); on an exception (Ctrl-C included) it is deleted and
    ``out`` is untouched."""

    def __init__(self, out: Path | str, meta: dict[str, Any], force: bool = False,
                 field_: str | None = None):
        self.out = Path(out)
        self.meta = meta
        self.force = force
        self.field = field_
        self.tmp: Path | None = None

    def __enter__(self) -> Path:
        check_target(self.out, self.force, self.field)
        parent = self.out.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.tmp-", dir=parent))
            os.chmod(self.tmp, default_mode(directory=True))
        except OSError as exc:
            raise SpecError(self.field or str(self.out), f"cannot create {parent} "
                            f"({exc.strerror})", "give a directory you can write to") from None
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        tmp = self.tmp
        if tmp is None:
            return
        if exc_type is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            return
        try:
            self._commit(tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def _commit(self, tmp: Path) -> None:
        files = {}
        for p in sorted(tmp.iterdir()):
            if p.name == MANIFEST:
                continue
            data = p.read_bytes()
            files[p.name] = {"sha256": sha256(data), "bytes": len(data)}
            _fsync(p)
        manifest = {"format": FORMAT, "version": VERSION, **self.meta, "files": files}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        _fsync(tmp / MANIFEST)
        _fsync(tmp, directory=True)
        check_target(self.out, self.force, self.field)     # (again: it may have changed)
        old = None
        if self.out.exists() and any(self.out.iterdir()):
            old = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.old-", dir=tmp.parent))
            os.rmdir(old)
            os.rename(self.out, old)
        try:
            os.replace(tmp, self.out)
        except BaseException:
            if old is not None:                  # put the previous run back
                os.rename(old, self.out)
            raise
        _fsync(self.out.absolute().parent, directory=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
