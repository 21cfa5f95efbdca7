"""Reading line-based text files that may not be what they claim (SCOTS ``.scs``): a missing
file, a directory, a binary or non-UTF-8 file and a malformed count are each a
:class:`~satsynth.errors.SpecError` naming the file (issue 10), never a traceback."""
from __future__ import annotations

from pathlib import Path

from ..errors import SpecError
from ..model.input_files import read_input


#: a size read from a file may be at most this (refused before anything that size is allocated)
MAX_COUNT = 1 << 31


def count(text: str, where: str, what: str, least: int = 0) -> int:
    """An integer field of a text file, at least ``least`` and at most :data:`MAX_COUNT`."""
    try:
        k = int(text)
    except ValueError:
        raise SpecError(where, f"{what} {text[:40]!r} is not an integer", "fix it") from None
    if not least <= k <= MAX_COUNT:
        raise SpecError(where, f"{what} {k} is not between {least} and {MAX_COUNT}", "fix it")
    return k


def ints(values: list[str], where: str, what: str) -> list[int]:
    """A list of integer fields (ids) of a text file."""
    try:
        return [int(v) for v in values]
    except ValueError:
        raise SpecError(where, f"{what}: a value is not an integer", "one integer per line") from None


def flags(text: str, where: str, what: str) -> tuple[bool, ...]:
    """A space-separated list of 0/1 flags."""
    vals = text.split()
    if any(v not in ("0", "1") for v in vals):
        raise SpecError(where, f"{what} {text[:40]!r} is not a list of 0/1 flags", "fix it")
    return tuple(v == "1" for v in vals)


def read_lines(path) -> list[str]:
    """The stripped non-empty lines of a SCOTS text file (a missing file, a directory, a
    binary file or a stream that does not end is a SpecError: :func:`read_input`)."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "check the path")
    if p.is_dir():
        raise SpecError(str(path), "is a directory, expected a .scs file", "give the file")
    try:
        data = read_input(p, str(path))
    except OSError as exc:
        raise SpecError(str(path), f"cannot be read ({exc.strerror})", "check the permissions") from None
    if b"\0" in data:
        raise SpecError(str(path), "is a binary file, not a SCOTS .scs text file",
                        "give a file written by SCOTS or `satsynth scots-export`")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError(str(path), "is not a text file (not UTF-8)",
                        "give a file written by SCOTS or `satsynth scots-export`") from None
    lines = [ln.strip() for ln in text.splitlines()]
    return [ln for ln in lines if ln != ""]
