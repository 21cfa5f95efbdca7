"""Checkpoints of proof results, so that an interrupted ``verify-reach --all`` or ``check``
resumes where it stopped (docs/checking.md, "Scaling out").

A checkpoint is a JSON-lines file: a header line naming the system (a sha256 of its grid and
dynamics texts) and then one line per finished task — the task's key (cell, input, faces with
exact bounds, timeout, split depth) and its :class:`~.prove.QueryResult` list. Lines are
appended and flushed as results stream in; a torn last line (the process was killed while
writing) is ignored. A checkpoint of another system, or an unreadable one, is set aside (renamed
``*.stale``) and a fresh one started (a file that is not a checkpoint at all is refused, never
renamed): a result is reused only for exactly the same query.

One file may hold several *sections*, each a header and its records: the systems of one region
and dynamics on different grids (:func:`family` — the levels of a refined run, issue 21, whose
``check`` proves each level's boxes on that level's grid). A system reads only its own sections'
records and appends a header of its own before its first record when the file's last section is
another's; a file with no section of the same family is another system's, set aside as before.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from fractions import Fraction
from pathlib import Path
from typing import Any, Sequence

from ..errors import SpecError
from ..model.system import System
from .pool import payload
from .prove import QueryResult, Status

FORMAT = "satsynth-proof-checkpoint"


def fingerprint(system: System) -> str:
    """sha256 of the system's grid and dynamics (what every proof depends on)."""
    return _digest(system, cells=True)


def family(system: System) -> str:
    """sha256 of the system's region and dynamics without its cell counts: the same for every
    level of a refined run (module docstring), different for another system."""
    return _digest(system, cells=False)


def _digest(system: System, cells: bool) -> str:
    """sha256 of the region (with the cell counts ``n`` if ``cells``), the periodic
    dimensions and the dynamics, in the one key order every checkpoint header was written in."""
    grid, texts, names = payload(system)
    doc: dict = {"lo": [str(v) for v in grid.lo], "hi": [str(v) for v in grid.hi]}
    if cells:
        doc["n"] = list(grid.n)
    doc.update(periodic=list(grid.periodic), dynamics=texts, names=names)
    return hashlib.sha256(json.dumps(doc).encode()).hexdigest()


def task_key(task: Sequence[Any]) -> str:
    """A task's identity: every face with its exact bound, the timeout and the split depth."""
    cell, k, faces, timeout, depth = task
    return json.dumps([int(cell), int(k), [[int(d), s, str(Fraction(b)), None if h is None
                                            else float(h)] for d, s, b, h in faces],
                       float(timeout), int(depth)])


def _result_to_json(r: QueryResult) -> dict:
    d = asdict(r)
    d["status"] = str(r.status)
    d["bound"] = str(Fraction(r.bound)) if not isinstance(r.bound, float) else r.bound
    return d


def _result_from_json(d: dict) -> QueryResult:
    d = dict(d)
    d["status"] = Status(d["status"])
    b = d["bound"]
    d["bound"] = Fraction(b) if isinstance(b, str) else float(b)
    return QueryResult(**d)


def check_path(path) -> None:
    """Refuse (SpecError on ``--checkpoint``) a path that exists and is not a checkpoint: a
    directory, or a file whose first line is not a checkpoint header — it would otherwise be
    set aside or appended to. The CLI calls it before any work."""
    p = Path(path)
    if not p.exists():
        return
    if not p.is_file():
        raise SpecError("--checkpoint", f"{p} is not a file", "give a checkpoint file")
    try:
        with open(p, "rb") as fh:
            first = fh.readline().decode()
        head = json.loads(first) if first.strip() else None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        head = {}
    if head is not None and not (isinstance(head, dict) and head.get("format") == FORMAT):
        raise SpecError("--checkpoint", f"{p} exists and is not a satsynth checkpoint",
                        "give a new file name, or a checkpoint file")


class Checkpoint:
    """An append-only store of finished tasks for one system (module docstring)."""

    def __init__(self, path, system: System):
        self.path = Path(path)
        self.fp = fingerprint(system)
        self.family = family(system)
        self.done: dict[str, list[QueryResult]] = {}
        self._file: Any = None
        self._last: str | None = None     # the system of the file's last section
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        check_path(self.path)   # never set aside (or append to) a file that is not a checkpoint
        lines = self.path.read_text().splitlines()
        head = json.loads(lines[0]) if lines else {}
        if head.get("format") != FORMAT:   # an empty file: start afresh
            return
        mine = kin = False
        for ln in lines:
            try:
                rec = json.loads(ln)
                if isinstance(rec, dict) and rec.get("format") == FORMAT:   # a section
                    self._last = rec.get("system")
                    mine = self._last == self.fp
                    kin = kin or rec.get("family") == self.family
                elif mine:
                    self.done[rec["key"]] = [_result_from_json(r) for r in rec["results"]]
            except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError):
                continue          # a torn line: the task runs again
        if not kin and head.get("system") != self.fp:   # another system's: set aside
            os.replace(self.path, self.path.with_name(self.path.name + ".stale"))
            self.done, self._last = {}, None

    def _open(self):
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fresh = not self.path.exists()
            torn = not fresh and not self.path.read_bytes().endswith(b"\n")
            self._file = open(self.path, "a")
            if torn:              # a line cut short by an interruption: start a new one
                self._file.write("\n")
            if fresh or self._last != self.fp:    # a new file, or a section of our own
                self._file.write(json.dumps({"format": FORMAT, "system": self.fp,
                                             "family": self.family}) + "\n")
                self._last = self.fp
        return self._file

    def add(self, task: Sequence[Any], results: list[QueryResult]) -> None:
        """Record one finished task (flushed at once)."""
        key = task_key(task)
        self.done[key] = results
        f = self._open()
        f.write(json.dumps({"key": key, "results": [_result_to_json(r) for r in results]})
                + "\n")
        f.flush()

    def get(self, task: Sequence[Any]) -> list[QueryResult] | None:
        """The stored results of a task, or None."""
        return self.done.get(task_key(task))

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()
            self._file = None
