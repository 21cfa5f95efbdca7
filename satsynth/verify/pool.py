"""Running proof tasks: inline, or in a pool of processes (docs/z3-verification.md:
``--jobs 0``, the default, uses every core).

A task is one (cell, input) box with its faces; a *task function* ``fn(worker, task)`` (a
module-level function, so that it pickles — :func:`satsynth.verify.reach.prove_faces`,
:func:`satsynth.verify.tighten.bisect_faces`) runs it against a :class:`ProofWorker`: the
dynamics parsed back from their text, the state names and the grid.

* Inline (one process, or one task): :func:`run_tasks` builds its own worker and passes it to
  every call. No state outside the call.
* Pool: every process needs the worker, and a :class:`multiprocessing.pool.Pool` can hand a
  process its state only through the initializer. So each process keeps **one** worker in the
  module variable ``_PROCESS_WORKER``, set once by :func:`_init_process` when the process
  starts and read by :func:`_run_in_process`; it is never set in the parent process. This is
  inherent to multiprocessing's pool; nothing else in the verification floor has global state.
"""
from __future__ import annotations

import multiprocessing as mp
import os
from dataclasses import dataclass
from functools import partial
from fractions import Fraction
from typing import Any, Callable, Sequence, TypeVar

from ..errors import InternalError
from ..model import expr as E
from ..model import parse as P
from ..model.grid import Grid
from ..model.system import System
from .prove import cell_rational_box

T = TypeVar("T")
R = TypeVar("R")

#: what a process needs to rebuild a :class:`ProofWorker`: the grid, each input's dynamics as
#: text (parsed back in the worker, one per state dimension), the state names
Payload = tuple[Grid, list[list[str]], list[str]]
#: ``progress(done, total)``
Progress = Callable[[int, int], None]

#: a pool hands a process at most this many tasks at once ...
MAX_CHUNK = 64
#: ... and about this many chunks per process, so that the load balances and the progress bar
#: moves, while a chunk still amortises the pickling of its tasks
CHUNKS_PER_PROCESS = 8
#: new processes start from a clean server process, never by forking a parent that may hold
#: z3 contexts and their native threads ("spawn" where there is no fork server, e.g. Windows)
START_METHOD = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"


@dataclass
class ProofWorker:
    """What a task function proves against: the grid, the state names and, per input, the
    dynamics ``exprs[k][dim]`` (:mod:`satsynth.model.expr`). Built from a :data:`Payload`
    (:meth:`from_payload`), inline or once in each pool process."""

    grid: Grid
    names: list[str]
    exprs: list[list[E.Expr]]

    @classmethod
    def from_payload(cls, payload: Payload) -> ProofWorker:
        """Parse the payload's dynamics texts back into expressions."""
        grid, texts, names = payload
        exprs = [[P.parse(t, names, f"dynamics.x{i + 1}") for i, t in enumerate(fs)]
                 for fs in texts]
        return cls(grid, names, exprs)

    def cell_box(self, cell: int) -> tuple[list[Fraction], list[Fraction]]:
        """The closed rational box of ``cell`` (:func:`~.prove.cell_rational_box`)."""
        return cell_rational_box(self.grid, cell)


def payload(system: System) -> Payload:
    """The :data:`Payload` of a system: what a process needs to prove its faces."""
    texts = [[E.to_text(e) for e in fs] for fs in system.dynamics]
    return system.grid, texts, list(system.state_names)


def resolve_jobs(jobs: int | None) -> int:
    """The number of processes for ``--jobs``: 0 (or None) is every core."""
    return max(1, os.cpu_count() or 1) if not jobs else int(jobs)


# -- the pool side: one worker per process, set by the initializer ------------------------------
_PROCESS_WORKER: ProofWorker | None = None


def _init_process(data: Payload) -> None:
    """Pool initializer: build this process's worker (see the module docstring)."""
    global _PROCESS_WORKER
    _PROCESS_WORKER = ProofWorker.from_payload(data)


def _run_in_process(fn: Callable[[ProofWorker, T], R], task: T) -> R:
    if _PROCESS_WORKER is None:
        raise InternalError("a pool task ran in a process without a proof worker")
    return fn(_PROCESS_WORKER, task)


def run_tasks(system: System, fn: Callable[[ProofWorker, T], R], tasks: Sequence[T],
              jobs: int | None, progress: Progress | None = None,
              on_result: Callable[[int, R], None] | None = None) -> list[R]:
    """``[fn(worker, task) for task in tasks]`` in :func:`resolve_jobs` processes (inline for
    one process or one task), in task order, reporting ``progress(done, total)`` and handing
    each result as it arrives to ``on_result(index, result)`` (checkpoints, :mod:`.runners`)."""
    total = len(tasks)
    done = 0
    results: list[R] = []
    data = payload(system)
    if progress:
        progress(0, total)
    n = resolve_jobs(jobs)
    if n == 1 or len(tasks) <= 1:
        worker = ProofWorker.from_payload(data)
        for t in tasks:
            results.append(fn(worker, t))
            if on_result:
                on_result(done, results[-1])
            done += 1
            if progress:
                progress(done, total)
        return results
    ctx: Any = mp.get_context(START_METHOD)
    chunk = max(1, min(MAX_CHUNK, len(tasks) // (CHUNKS_PER_PROCESS * n)))
    with ctx.Pool(n, initializer=_init_process, initargs=(data,)) as pool:
        for r in pool.imap(partial(_run_in_process, fn), tasks, chunksize=chunk):
            results.append(r)
            if on_result:
                on_result(done, r)
            done += 1
            if progress:
                progress(done, total)
    return results
