"""Writing files so that a reader never sees half of them (issue 10, "no partial output").

:func:`atomic_files` hands out one temporary path per target — beside it, in the same
directory, hidden, with the same suffix (matplotlib and numpy pick the format by suffix) — and
only when the whole ``with`` block succeeded fsyncs each and renames it over its target. On any
exception (Ctrl-C included) every temporary file is removed and no target is touched: a
command that refuses, or fails half-way, leaves nothing behind. A run directory is written the
same way, as one directory (:mod:`.manifest`).
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

from ..errors import SpecError


def default_mode(directory: bool = False) -> int:
    """The mode a new file (or directory) gets from the umask: ``tempfile`` makes its files
    0600 and directories 0700, which a renamed output must not keep."""
    mask = os.umask(0)
    os.umask(mask)
    return (0o777 if directory else 0o666) & ~mask


def probe_writable(directory: Path, field_: str) -> None:
    """Create and remove a hidden directory in ``directory``: what the write will do, tried
    before the work (``os.access`` says yes for root on a file system that refuses)."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".satsynth-probe-", dir=directory))
    except OSError as exc:
        raise SpecError(field_, f"nothing can be created in {directory} ({exc.strerror})",
                        "give a directory you can write to") from None


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_files(targets: Sequence[Path | str]) -> Iterator[list[Path]]:
    """``with atomic_files([a, b]) as (ta, tb):`` write ``ta`` and ``tb``; on success both are
    renamed onto ``a`` and ``b`` (parents created), on failure neither target changes."""
    outs = [Path(t) for t in targets]
    tmps: list[Path] = []
    try:
        for out in outs:
            parent = out.absolute().parent
            try:
                parent.mkdir(parents=True, exist_ok=True)
                fd, name = tempfile.mkstemp(prefix=f".{out.name}.tmp-", suffix=out.suffix,
                                            dir=parent)
            except OSError as exc:
                raise SpecError(str(out), f"cannot be written ({exc.strerror})",
                                "give a path in a directory you can write to") from None
            os.close(fd)
            tmps.append(Path(name))
            os.chmod(name, default_mode())
        yield tmps
        for t in tmps:
            _fsync(t)
        for t, out in zip(tmps, outs):
            os.replace(t, out)
        tmps = []
    finally:
        for t in tmps:
            try:
                t.unlink()
            except OSError:
                pass


def atomic_file(target: Path | str):
    """:func:`atomic_files` for one target: ``with atomic_file(p) as tmp:``."""
    return _single(target)


@contextmanager
def _single(target: Path | str) -> Iterator[Path]:
    with atomic_files([target]) as (tmp,):
        yield tmp
