"""Reading an input file that may never end (README, "Resource guards"; the fuzz finding of
issue 19: one case grew to 24 GB).

A regular file ends where its size says. Anything else a path can name — a character device
(``/dev/zero`` and ``/dev/full`` give zeros for ever), a FIFO or the pipe behind
``/dev/stdin`` or ``<(...)``, a block device — is a *stream*: reading it "to the end" may
never stop, and ``Path.read_bytes()`` keeps every byte, so the process grows until the machine
kills it. :func:`read_input` is the one path of every input a user names (a spec, a SCOTS
file, an abstraction JSON file, a run's geometry file by path): a regular file is read whole,
a stream up to :data:`MAX_STREAM_BYTES` — a stream that gives more is a
:class:`~satsynth.errors.SpecError` naming the file and the limit (exit 2), read in chunks so
that no more than the limit is ever held. A stream within the limit is read as a file is
(``satsynth run /dev/stdin < spec.toml``, ``scots-import <(zcat C.scs.gz)`` work). A
directory is refused by each caller as before; errors of the open itself (missing file,
permission) propagate as :class:`OSError` for the caller to word.
"""
from __future__ import annotations

import os
import stat

from ..errors import SpecError

#: the most bytes read from an input that is not a regular file (a FIFO, a pipe, a device)
MAX_STREAM_BYTES = 256 << 20
_CHUNK = 1 << 20


def read_input(path: str | os.PathLike, field_: str | None = None) -> bytes:
    """The bytes of the input file ``path``: a regular file whole, any other kind (a stream:
    module docstring) up to :data:`MAX_STREAM_BYTES`, beyond which it is a SpecError on
    ``field_`` (default: the path) naming the limit."""
    with open(path, "rb") as fh:
        if stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            return fh.read()
        buf = bytearray()
        while True:
            chunk = fh.read(min(_CHUNK, MAX_STREAM_BYTES + 1 - len(buf)))
            if not chunk:
                return bytes(buf)
            buf += chunk
            if len(buf) > MAX_STREAM_BYTES:
                where = os.fspath(path)
                what = "is" if field_ in (None, where) else f"{where} is"
                raise SpecError(field_ or where, f"{what} not a regular file and gave more than "
                                f"{MAX_STREAM_BYTES >> 20} MiB without ending (a device such as "
                                "/dev/zero never ends)", "give a regular file (save the stream "
                                "to one first)")


def read_input_text(path: str | os.PathLike, field_: str | None = None) -> str:
    """:func:`read_input` decoded as UTF-8 (a :class:`UnicodeDecodeError` propagates)."""
    return read_input(path, field_).decode("utf-8")

