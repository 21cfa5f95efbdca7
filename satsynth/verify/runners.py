"""Where the z3 proof tasks of ``check`` and ``verify-reach`` run: Dask (a LocalCluster with one
worker per core by default, or a running scheduler), the process pool of :mod:`.pool`, or
inline (docs/checking.md, "Scaling out"; docs/z3-verification.md).

A runner is called as ``runner(system, tasks, progress) -> results`` (one list of
:class:`~.prove.QueryResult` per task, in task order). Every runner here

* skips the tasks its :class:`~.checkpoint.Checkpoint` already holds and appends each result
  as it arrives, so an interrupted run resumes where it stopped;
* reports ``progress(done, total)`` as results stream back.

The Dask runner sends the system once per worker (scattered with ``broadcast``) and **batches**
many tasks into one Dask task (:func:`batch_size`), so that Dask's per-task cost — scheduling,
serialisation, a round trip, a few milliseconds — stays far below the z3 work of a batch;
batches come back with ``as_completed``. Workers are separate processes, each building its
:class:`~.pool.ProofWorker` from the payload once per batch (parsing the dynamics: ~1 ms).
"""
from __future__ import annotations

import logging
import math
import re
import signal
import threading
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

from ..errors import SpecError
from ..model.system import System
from .checkpoint import Checkpoint
from .pool import START_METHOD, Payload, ProofWorker, payload, resolve_jobs, run_tasks
from .reach import VerifyTask, prove_faces

#: Dask batches per worker at least (load balance and a moving progress bar) ...
BATCHES_PER_WORKER = 16
#: ... and tasks per batch within these bounds (a task is one (cell, input) box: 2n queries)
MIN_BATCH, MAX_BATCH = 8, 256


def batch_size(n_tasks: int, workers: int, batch: int = 0) -> int:
    """Tasks per Dask task: ``batch`` if given, else ``n_tasks / (workers · 16)`` clamped to
    [8, 256] — at ~1–5 ms a query that is ≥ 30 ms of z3 work per Dask task."""
    if batch:
        return max(1, int(batch))
    return max(MIN_BATCH, min(MAX_BATCH, math.ceil(n_tasks / max(1, workers * BATCHES_PER_WORKER))))


def run_batch(data: Payload, batch: list[VerifyTask]) -> list:
    """A Dask task: prove every task of the batch (module docstring)."""
    worker = ProofWorker.from_payload(data)
    return [prove_faces(worker, t) for t in batch]


class _Runner:
    """Checkpointing around a way of running the tasks that are not stored yet."""

    def __init__(self, checkpoint: str | None):
        self.checkpoint_path = checkpoint
        self.stats: dict[str, Any] = {}

    def __call__(self, system: System, tasks: Sequence[VerifyTask],
                 progress: Callable[[int, int], None] | None = None) -> list:
        ck = Checkpoint(self.checkpoint_path, system) if self.checkpoint_path else None
        out: list = [None] * len(tasks)
        todo = []
        for i, t in enumerate(tasks):
            got = ck.get(t) if ck is not None else None
            if got is not None:
                out[i] = got
            else:
                todo.append(i)
        self.stats["resumed_tasks"] = len(tasks) - len(todo)
        self.stats["resumed_queries"] = self.stats.get("resumed_queries", 0) + sum(
            len(r) for r in out if r is not None)     # (every call's: see check.from_checkpoint)
        done = [len(tasks) - len(todo)]
        total = len(tasks)
        if progress:
            progress(done[0], total)

        def deliver(i: int, res: list) -> None:
            out[i] = res
            if ck is not None:
                ck.add(tasks[i], res)
            done[0] += 1
            if progress:
                progress(done[0], total)
        try:
            if todo:
                self.run(system, tasks, todo, deliver)
        finally:
            if ck is not None:
                ck.close()
        return out

    def run(self, system, tasks, todo, deliver) -> None:
        """Run ``tasks[i]`` for i in ``todo``, calling ``deliver(i, results)`` for each."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers (nothing for the pool, which lives per call)."""


class PoolRunner(_Runner):
    """The process pool of :mod:`.pool` (``jobs`` processes; 1 runs inline), each result
    checkpointed as it comes."""

    def __init__(self, jobs: int | None = 0, checkpoint: str | None = None):
        super().__init__(checkpoint)
        self.jobs = jobs

    def run(self, system, tasks, todo, deliver) -> None:
        run_tasks(system, prove_faces, [tasks[i] for i in todo], self.jobs,
                  on_result=lambda j, r: deliver(todo[j], r))


class DaskRunner(_Runner):
    """``dask.distributed``: a LocalCluster of ``jobs`` single-threaded worker processes (0 =
    one per core), or the scheduler at ``scheduler`` (module docstring)."""

    def __init__(self, jobs: int | None = 0, scheduler: str | None = None,
                 checkpoint: str | None = None, batch: int = 0):
        super().__init__(checkpoint)
        self.jobs, self.scheduler, self.batch = jobs, scheduler, batch
        self._client: Any = None
        self._cluster: Any = None

    def client(self):
        """The Dask client (the LocalCluster is started on first use)."""
        if self._client is None:
            try:
                from distributed import Client, LocalCluster
            except ImportError:    # pragma: no cover - a dependency of satsynth
                raise SpecError("--dask", "dask.distributed is not installed",
                                "pip install distributed, or use --no-dask") from None
            if self.scheduler:
                try:
                    self._client = Client(self.scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise SpecError("--scheduler", f"cannot reach {self.scheduler} ({exc})",
                                    "start `dask scheduler` and `dask worker` first "
                                    "(docs/checking.md)") from None
            else:
                import dask
                with dask.config.set({"distributed.worker.multiprocessing-method":
                                      START_METHOD}):
                    sigint_ignoring_forkserver()
                    self._cluster = LocalCluster(n_workers=resolve_jobs(self.jobs),
                                                 threads_per_worker=1, processes=True,
                                                 dashboard_address=None,
                                                 silence_logs=logging.ERROR)
                self._client = Client(self._cluster)
        return self._client

    def workers(self) -> int:
        """The number of worker threads the scheduler knows."""
        info = self.client().scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def run(self, system, tasks, todo, deliver) -> None:
        from distributed import as_completed
        client = self.client()
        b = batch_size(len(todo), self.workers(), self.batch)
        self.stats["batch"] = b
        data = client.scatter(payload(system), broadcast=True)
        futures = {}
        for a in range(0, len(todo), b):
            idx = todo[a:a + b]
            fut = client.submit(run_batch, data, [tasks[i] for i in idx], pure=False)
            futures[fut] = idx
        for fut in as_completed(list(futures)):
            for i, r in zip(futures.pop(fut), fut.result()):
                deliver(i, r)

    def close(self) -> None:
        """Close the client and the LocalCluster it started, without distributed's logs (on
        Ctrl-C they are tracebacks of the tasks and comms being cut, none of them news)."""
        with loggers_silenced(DASK_LOGGERS):
            if self._client is not None:
                self._client.close()
                self._client = None
            if self._cluster is not None:
                self._cluster.close()
                self._cluster = None


#: the loggers that report on a LocalCluster's shutdown
DASK_LOGGERS = ("distributed", "tornado", "asyncio")


@contextmanager
def loggers_silenced(names: Sequence[str]) -> Iterator[None]:
    """Only critical records from the loggers ``names`` inside the block."""
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def sigint_ignoring_forkserver() -> None:
    """Start multiprocessing's fork server with SIGINT ignored, so that the processes it forks
    (the Dask workers) ignore Ctrl-C: it reaches the whole foreground process group, and each
    worker printed its own KeyboardInterrupt traceback (or "Fatal Python error" while it
    started). The parent keeps its handler but for the instant of the server's spawn; the
    workers end when it closes the cluster. A no-op where there is no fork server, outside the
    main thread (which alone may set handlers), or when the server already runs."""
    if START_METHOD != "forkserver" or threading.current_thread() is not threading.main_thread():
        return
    from multiprocessing import forkserver
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, before)


#: the address forms of a Dask scheduler accepted by ``--scheduler``
SCHEDULER_FORMS = "tcp://HOST:PORT, tls://HOST:PORT, ws://HOST:PORT, wss://HOST:PORT or HOST:PORT"
_SCHEDULER = re.compile(r"(?:(?:tcp|tls|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})")


def check_scheduler(address: str) -> None:
    """Refuse (SpecError on ``--scheduler``) an address that is no Dask scheduler's: another
    scheme (``udp://``), no port, a port outside 1..65535 (issue 19 D7)."""
    m = _SCHEDULER.fullmatch(address)
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise SpecError("--scheduler", f"{address[:80]!r} is not a scheduler address",
                        f"give {SCHEDULER_FORMS}")


def make_runner(dask: bool = True, scheduler: str | None = None, jobs: int | None = 0,
                checkpoint: str | None = None, batch: int = 0) -> _Runner:
    """The runner of the command-line options: Dask unless ``dask`` is False (then the process
    pool with ``jobs``); ``jobs == 1`` without a scheduler runs inline."""
    if scheduler and not dask:
        raise SpecError("--scheduler", "given with --no-dask", "drop one of them")
    if scheduler is not None:
        check_scheduler(scheduler)
    if dask and (scheduler or resolve_jobs(jobs) > 1):
        return DaskRunner(jobs, scheduler, checkpoint, batch)
    return PoolRunner(jobs if dask is False else 1, checkpoint)
