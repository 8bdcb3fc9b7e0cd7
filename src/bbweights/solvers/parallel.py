"""Independent columns solved side by side, in forked worker processes.

Each handle's problem shares the matrix but nothing else, so the columns are
spread over the cores. The workers are forked (:class:`ColumnExecutor`), so
they inherit the solver (its matrix and factorizations) instead of receiving
a pickled copy; only the column index goes out and the column's result comes
back. Each worker's BLAS is limited to one thread, the processes being the
parallelism.

A worker ends when the process that forked it ends, however that ends
(``kill -9`` included): see :func:`~bbweights.child_processes.die_with_parent`.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable, Iterator, TypeVar

from ..child_processes import die_with_parent

R = TypeVar("R")

# Below this much work (matrix non-zeros times columns) forking costs more than it gains: measured, it
# already pays for woody-sized 2-D problems (3.6 s -> 1.8 s on two cores) and for the demo's 0.2 s one.
MIN_PARALLEL_WORK = 100_000
# Forking and the workers' first steps cost about 0.1 s on a 2-core machine, and two processes side by side
# each run slower than one alone, so a solve whose number of processes is chosen automatically forks only
# where its columns would take at least FORK_MIN_SECONDS on one core (docs/solver-design.md has the
# measurements behind the figure). Where the whole matrix's factorization operations (CHOLMOD's count)
# times the columns are below PROBE_MAX_FLOPS (woody's cases: 5e7 to 1.5e8; the hand's 4 points, whose
# steps mostly skip the free blocks' factorizations, 9e8, and the 3-D limb's 3 bones 1.3e9; the shared 3-D
# cases: 2e9 to 1e10), the first columns are solved here for PROBE_SECONDS and tell (see map_columns'
# probe); above it the columns are forked at once.
FORK_MIN_SECONDS = 0.5
# Seconds between the column solvers' progress reports of the active-set steps within their columns (solved
# here; forked workers' steps are reported as often by map_columns' tick).
STEP_REPORT_SECONDS = 1.0
PROBE_MAX_FLOPS = 1.5e9
PROBE_SECONDS = 0.05


def can_fork() -> bool:
    """Whether worker processes can be forked here (they inherit the solver instead of a pickled copy)."""
    return "fork" in mp.get_all_start_methods()


def column_workers(requested: int | None, m: int, work: int) -> int:
    """Processes to use for ``m`` columns: ``requested``, or every core when ``work`` is large enough.

    1 where processes cannot be forked.
    """
    if not can_fork():
        return 1
    if requested is not None:
        return max(1, min(int(requested), m))
    return min(os.cpu_count() or 1, m) if work > MIN_PARALLEL_WORK else 1


def should_probe(requested: int | None, workers: int, factor_flops: float | None, columns: int) -> bool:
    """Whether :func:`map_columns` should solve columns here before forking (its ``probe``).

    Only where the number of processes was chosen automatically (``requested`` None) as more than one,
    and the predicted work, the whole matrix's factorization operations ``factor_flops`` (None where
    unknown) times the ``columns``, is below :data:`PROBE_MAX_FLOPS`: small enough that forking may not pay.
    """
    return (requested is None and workers > 1 and factor_flops is not None
            and factor_flops * columns < PROBE_MAX_FLOPS)


def longest_first(X0) -> "np.ndarray":
    """The columns of the starts ``X0 (n, m)`` in the order to solve them: the largest ``sum |x0|`` first.

    A column's time follows the mass of its start, better than its
    support's size (docs/solver-design.md); started longest first, no long
    column starts last and leaves the other cores idle.
    """
    import numpy as np

    return np.argsort(-np.abs(X0).sum(axis=0), kind="stable")


def factoring_message(n: int, note: str = "") -> str:
    """The progress message of column solvers as they factor their ``n``-row matrix (``note``: the memory plan's)."""
    return f"columns solved: none yet, factoring the {n:,}-row matrix" + (f" ({note})" if note else "")


def starting_message(workers: int, probe: bool) -> str:
    """The progress message of column solvers as their columns start (``probe`` as :func:`map_columns`')."""
    return "columns solved: starting, " + (f"here, then in up to {workers} processes" if probe else
                                          f"in {workers} process{'es' if workers > 1 else ''}")


def one_blas_thread():
    """Limit this process's BLAS libraries to one thread each, where processes share the cores.

    Returns threadpoolctl's limiter, a context manager that restores the
    previous limits on exit (a worker that never exits need not use it).
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


class ColumnSteps:
    """Each column's latest active-set step and free entries, written where it runs and read here.

    With ``shared`` the table lives in shared memory made before the workers
    fork, so a forked worker's :meth:`record` is seen here at once (the
    parent's ``tick`` of :func:`map_columns` reports it); otherwise it is
    this process's own.

    Parameters
    ----------
    m : int
        Columns.
    shared : bool
        Whether forked workers will write it.
    report : callable() or None
        Tells the caller's progress about the table. Without ``shared``
        (the columns are solved here) :meth:`record` calls it, at most every
        ``every`` seconds; with it, the caller's ``tick`` does.
    every : float
        Seconds between those reports.
    """

    def __init__(self, m: int, shared: bool, report: Callable[[], None] | None = None,
                 every: float = STEP_REPORT_SECONDS):
        import numpy as np

        if shared:
            raw = mp.get_context("fork").RawArray("q", 2 * m)
            self._table = np.frombuffer(raw, dtype=np.int64).reshape(m, 2)
        else:
            self._table = np.zeros((m, 2), dtype=np.int64)
        self.finished = np.zeros(m, dtype=bool)
        self._report = None if shared else report
        self._every = every
        self._last = time.perf_counter()

    def record(self, j: int, step: int, free: int) -> None:
        """Column ``j`` is at active-set step ``step`` with ``free`` free entries (reported where it is due)."""
        self._table[j] = (step, free)
        if self._report is not None and time.perf_counter() - self._last >= self._every:
            self._last = time.perf_counter()
            self._report()

    def message(self) -> str:
        """The columns under way, e.g. "column 2 at active-set step 37 (1,234,567 free entries)"; "" if none.

        Several are joined by ", ", the later ones as "column 4 at step 12 (...)".
        """
        running = [(j, int(s), int(f)) for j, (s, f) in enumerate(self._table) if s > 0 and not self.finished[j]]
        return ", ".join(f"column {j + 1} at {'active-set ' if k == 0 else ''}step {s} ({f:,} free entries)"
                         for k, (j, s, f) in enumerate(running))


# In a worker process, and only there: the task that its pool's initializer received through the fork.
_worker_task: Callable | None = None


def _start_worker(parent: int, task: Callable) -> None:
    global _worker_task
    die_with_parent(parent)
    one_blas_thread()
    _worker_task = task


def _run_in_worker(j: int):
    return _worker_task(j)


class ColumnExecutor:
    """Forked worker processes that run one task on the column indices sent to them.

    The task reaches the workers through the fork, as an argument of the
    pool's initializer (with this process's id, for :func:`die_with_parent`):
    it is never pickled, so it may use anything in this process, and this
    process keeps nothing of it outside the executor. Executors are
    independent: several may run at once, from several threads, each with its
    own task.

    Parameters
    ----------
    task : callable(int) -> result
        Solves one column; its result must be picklable.
    workers : int
        Processes (at least 1), forked when the first column is sent.

    Examples
    --------
    >>> with ColumnExecutor(lambda j: j * j, workers=2) as pool:
    ...     sorted(pool.map(range(4)))
    [(0, 0), (1, 1), (2, 4), (3, 9)]
    """

    def __init__(self, task: Callable[[int], R], workers: int):
        self.task = task
        self.workers = max(1, int(workers))
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "ColumnExecutor":
        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("fork"),
                                         initializer=_start_worker, initargs=(os.getpid(), self.task))
        return self

    def __exit__(self, *exc) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True)

    def map(self, order: Iterable[int], tick: Callable[[], None] | None = None,
            every: float = 1.0) -> Iterator[tuple[int, R]]:
        """Yield ``(j, task(j))`` for every ``j`` in ``order`` as the workers finish them (see :func:`map_columns`).

        Raises
        ------
        SolverError
            A worker process died (killed, e.g. by the kernel for lack of memory).
        """
        if self._pool is None:
            raise RuntimeError("ColumnExecutor.map runs inside its `with` block")
        futures = {self._pool.submit(_run_in_worker, j): j for j in order}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=every if tick is not None else None, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    value = fut.result()
                except BrokenProcessPool as exc:
                    from ..errors import SolverError

                    raise SolverError("a worker process solving columns died (killed, perhaps by the system "
                                      "for lack of memory); solve with fewer workers (workers=1)") from exc
                yield futures[fut], value
            if not done and tick is not None:
                tick()


def map_columns(task: Callable[[int], R], order: Iterable[int], workers: int,
                tick: Callable[[], None] | None = None, every: float = 1.0,
                probe: bool = False) -> Iterator[tuple[int, R]]:
    """Yield ``(j, task(j))`` for every ``j`` in ``order``, as they finish.

    Parameters
    ----------
    task : callable(int) -> result
        Solves one column; it may use anything in this process (the workers
        are forked, :class:`ColumnExecutor`). Its result must be picklable.
    order : iterable of int
        The columns, in the order to start them (longest first balances the
        cores best).
    workers : int
        Processes; 1 (or a platform without fork) runs here, in order.
    tick : callable() or None
        Called here about every ``every`` seconds while the workers run (to
        report their progress, e.g. from shared memory they write); not
        called when the columns run here (``task`` reports for itself then).
    every : float
        Seconds between ticks.
    probe : bool
        Solve columns here for :data:`PROBE_SECONDS` first (at least one),
        then fork the rest only where, at the mean time of those, they would
        take at least :data:`FORK_MIN_SECONDS` on one core; else solve them
        here too.

    Raises
    ------
    SolverError
        A worker process died (killed, e.g. by the kernel for lack of memory).
    """
    order = list(order)
    if probe and order:
        t0, done = time.perf_counter(), 0
        while order and (done == 0 or time.perf_counter() - t0 < PROBE_SECONDS):
            j = order.pop(0)
            yield j, task(j)
            done += 1
        if (time.perf_counter() - t0) / done * len(order) < FORK_MIN_SECONDS:
            workers = 1
    if workers <= 1 or len(order) <= 1 or not can_fork():
        for j in order:
            yield j, task(j)
        return
    with ColumnExecutor(task, workers) as pool:
        yield from pool.map(order, tick, every)
