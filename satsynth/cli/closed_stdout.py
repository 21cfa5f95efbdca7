"""Standard output whose reader may leave: ``satsynth run ... | head -1``.

Once the reader of stdout has closed its end, a write raises :class:`BrokenPipeError`. That is
no failure of the command: its work (a run directory, a certificate) goes on and its exit
status is its own. :class:`ClosedPipeStdout` wraps ``sys.stdout`` for :func:`.main.main`: on
the first broken pipe it points file descriptor 1 at ``/dev/null`` (so what is still buffered,
and the interpreter's own flush at exit, go nowhere instead of raising again) and drops every
later write.
"""
from __future__ import annotations

import os
from typing import Any, TextIO


class ClosedPipeStdout:
    """``stream`` (the real stdout), with writes after a broken pipe dropped silently."""

    def __init__(self, stream: TextIO):
        self.stream = stream
        self.closed_by_reader = False

    def write(self, text: str) -> int:
        if not self.closed_by_reader:
            try:
                return self.stream.write(text)
            except BrokenPipeError:
                self._drop_output()
        return len(text)

    def flush(self) -> None:
        if not self.closed_by_reader:
            try:
                self.stream.flush()
            except BrokenPipeError:
                self._drop_output()

    def _drop_output(self) -> None:
        """The reader is gone: send fd 1 (and what is still buffered) to ``/dev/null``."""
        self.closed_by_reader = True
        try:
            fd = self.stream.fileno()
        except (OSError, ValueError):   # (a stream without a descriptor: nothing to redirect)
            return
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, fd)
        finally:
            os.close(null)

    def __getattr__(self, name: str) -> Any:   # isatty, fileno, encoding, ...: the stream's
        return getattr(self.stream, name)
