"""Writing files so that a reader never sees half of them (issue 10, "no partial output").

:func:`atomic_files` hands out one temporary path per target — beside it, in the same
directory, hidden, with the same suffix (matplotlib and numpy pick the format by suffix) — and
only when the whole ``with`` block succeeded fsyncs each and renames it over its target. On any
exception (Ctrl-C included) every temporary file is removed and no target is touched: a
command that refuses, or fails half-way, leaves nothing behind. A run directory is written the
same way, as one directory (:mod:`.manifest`).

A target that exists and is not a regular file (issue 19 A1) is never renamed over:

* a FIFO or a character device (``/dev/null``, ``/dev/stdout`` on a terminal or a pipe, a named
  pipe), and a descriptor's name whatever it leads to (``-o /dev/stdout > fig.png``:
  :func:`names_descriptor`), is a stream: it is written directly, opened for writing with no temporary file — the
  Unix idiom ``-o /dev/null`` or ``-o FIFO``; a FIFO with no reader waits for one, as ``echo >
  FIFO`` does; nothing written to a stream can be taken back, so it is not atomic;
* a directory, a socket, a block device (a disk: writing it would destroy a file system) or
  any other kind is refused (:func:`output_kind`);
* a symbolic link to a regular file is written through: the file it names is replaced, the
  link stays.

A write that fails (disk full, file too large, I/O error, permission denied, read-only file
system, a closed pipe) is a :class:`WriteError` — exit 2 ``cannot write PATH: reason`` — and no
target is touched (a stream may have received part of it).
"""
from __future__ import annotations

import errno
import os
import re
import stat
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


#: the errors of a write that are the place's, not satsynth's (exit 2, not an internal error)
WRITE_ERRNOS = frozenset(getattr(errno, name) for name in (
    "ENOSPC", "EFBIG", "EIO", "EACCES", "EPERM", "EROFS", "EDQUOT", "EPIPE", "ENXIO", "ETXTBSY")
    if hasattr(errno, name))


class WriteError(SpecError):
    """A file that could not be written: ``cannot write PATH: reason — fix`` (exit 2)."""

    def __init__(self, path: Path | str, reason: str, fix: str = ""):
        super().__init__(str(path), f"cannot be written ({reason})", fix)
        self.args = (f"cannot write {path}: {reason}" + (f" — {fix}" if fix else ""),)

    def __str__(self) -> str:
        return str(self.args[0])


def write_error(path: Path | str, exc: OSError) -> WriteError:
    """The :class:`WriteError` of an ``OSError`` raised while writing ``path``."""
    reason = exc.strerror or type(exc).__name__
    fix = {errno.ENOSPC: "free some space, or write elsewhere",
           errno.EFBIG: "write to a file system that holds files this large",
           errno.EPIPE: "keep the reader of the pipe open"}.get(
        exc.errno or 0, "give a path you can write to")
    return WriteError(path, reason, fix)


#: a path that names an open file descriptor, whatever it leads to
_DESCRIPTOR = re.compile(r"/dev/(stdin|stdout|stderr|fd/[0-9]+)|/proc/(self|[0-9]+)/fd/[0-9]+")


def names_descriptor(path: Path | str) -> bool:
    """Whether ``path`` names an open file descriptor (``/dev/stdout``, ``/dev/fd/N``,
    ``/proc/self/fd/N``): the shell's redirection behind it is written through it, as a stream
    — never renamed over (that would unlink the file the shell opened and replace the link),
    and given no suffix."""
    return bool(_DESCRIPTOR.fullmatch(os.path.abspath(os.fspath(path))))


def output_kind(path: Path | str, field_: str | None = None) -> str:
    """How an output path is written: ``"new"`` (nothing there yet), ``"file"`` (a regular
    file, or a link to one: replaced atomically) or ``"stream"`` (a FIFO or a character device,
    or a descriptor's name such as ``/dev/stdout`` whatever is behind it: written directly). A directory, socket, block device or other node is a SpecError naming
    ``field_`` (default: the path)."""
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):   # (under a file: the caller says so)
        return "new"
    except OSError as exc:
        raise SpecError(field_ or str(path), f"{path} cannot be examined ({exc.strerror})",
                        "give another path") from None
    mode = st.st_mode
    if stat.S_ISREG(mode) and names_descriptor(path):   # `-o /dev/stdout > fig.png`
        return "stream"
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISFIFO(mode) or stat.S_ISCHR(mode):
        return "stream"
    kind = ("a directory" if stat.S_ISDIR(mode) else "a socket" if stat.S_ISSOCK(mode) else
            "a block device" if stat.S_ISBLK(mode) else "not a regular file")
    raise SpecError(field_ or str(path), f"{path} is {kind}: satsynth writes regular files, "
                    "FIFOs and character devices only", "give a file name")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_files(targets: Sequence[Path | str]) -> Iterator[list[Path]]:
    """``with atomic_files([a, b]) as (ta, tb):`` write ``ta`` and ``tb``; on success both are
    renamed onto ``a`` and ``b`` (parents created), on failure neither target changes. A
    stream target (:func:`output_kind`) is handed out as itself and written directly."""
    outs = [Path(t) for t in targets]
    tmps: list[Path] = []
    finals: list[Path | None] = []   # where each temporary file goes (None: a stream)
    try:
        for out in outs:
            if output_kind(out) == "stream":
                tmps.append(out)
                finals.append(None)
                continue
            real = Path(os.path.realpath(out)) if out.is_symlink() else out
            parent = real.absolute().parent
            try:
                parent.mkdir(parents=True, exist_ok=True)
                fd, name = tempfile.mkstemp(prefix=f".{real.name}.tmp-", suffix=real.suffix,
                                            dir=parent)
            except OSError as exc:
                raise SpecError(str(out), f"cannot be written ({exc.strerror})",
                                "give a path in a directory you can write to") from None
            os.close(fd)
            tmps.append(Path(name))
            finals.append(real)
            os.chmod(name, default_mode())
        try:
            yield tmps
            for t, final in zip(tmps, finals):
                if final is not None:
                    _fsync(t)
        except OSError as exc:
            if exc.errno not in WRITE_ERRNOS:
                raise
            raise write_error(_which(exc, tmps, outs), exc) from None
        for t, final in zip(tmps, finals):
            if final is not None:
                os.replace(t, final)
        tmps = []
    finally:
        for t, final in zip(tmps, finals):
            if final is None:
                continue
            try:
                t.unlink()
            except OSError:
                pass


def _which(exc: OSError, tmps: list[Path], outs: list[Path]) -> str:
    """The target a failed write was for: the one its error names; else the one the innermost
    frame of the failure that refers to exactly one of the temporary paths refers to (a write
    to an open file raises with no file name: its frame holds the file, or the path it was
    opened from); else all of them."""
    where = {str(t.absolute()): str(out) for t, out in zip(tmps, outs)}
    if exc.filename is not None and os.path.abspath(str(exc.filename)) in where:
        return where[os.path.abspath(str(exc.filename))]
    tb, frames = exc.__traceback__, []
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    for frame in reversed(frames):    # innermost first (not atomic_files' own frame)
        if frame.f_code is _OWN_CODE:
            continue
        named = {hit for v in frame.f_locals.values() for hit in _paths_of(v, where)}
        if len(named) == 1:
            return where[named.pop()]
    return str(outs[0]) if len(outs) == 1 else "one of " + ", ".join(str(o) for o in outs)


def _paths_of(value, where: dict[str, str]) -> list[str]:
    """The temporary paths (keys of ``where``) a frame's local ``value`` is or holds open: a
    path, or a file-like object whose ``name`` / ``filename`` is one."""
    out = []
    for v in (value, getattr(value, "name", None), getattr(value, "filename", None)):
        if isinstance(v, (str, os.PathLike)):
            try:
                p = os.path.abspath(os.fspath(v))
            except (TypeError, ValueError):
                continue
            if p in where:
                out.append(p)
    return out


_OWN_CODE = atomic_files.__wrapped__.__code__   # type: ignore[attr-defined]


def atomic_file(target: Path | str):
    """:func:`atomic_files` for one target: ``with atomic_file(p) as tmp:``."""
    return _single(target)


@contextmanager
def _single(target: Path | str) -> Iterator[Path]:
    with atomic_files([target]) as (tmp,):
        yield tmp
