"""Independent columns solved side by side, in forked worker processes.

Each handle's problem shares the matrix but nothing else, so the columns are
spread over the cores. The workers are forked, so they inherit the solver
(its matrix and factorizations) instead of receiving a pickled copy; only the
column index goes out and the column's result comes back. Each worker's BLAS
is limited to one thread, the processes being the parallelism.
"""
from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Callable, Iterable, Iterator, TypeVar

R = TypeVar("R")

_TASK: Callable | None = None  # what a forked worker runs, set just before the pool forks

# Below this much work (matrix non-zeros times columns) forking costs more than it gains: measured, it
# already pays for woody-sized 2-D problems (3.6 s -> 1.8 s on two cores) and for the demo's 0.2 s one.
MIN_PARALLEL_WORK = 100_000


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


def one_blas_thread():
    """Limit this process's BLAS libraries to one thread each, where processes share the cores.

    Returns threadpoolctl's limiter, a context manager that restores the
    previous limits on exit (a worker that never exits need not use it).
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


def _run(j: int):
    return _TASK(j)


def map_columns(task: Callable[[int], R], order: Iterable[int], workers: int) -> Iterator[tuple[int, R]]:
    """Yield ``(j, task(j))`` for every ``j`` in ``order``, as they finish.

    Parameters
    ----------
    task : callable(int) -> result
        Solves one column; it may use anything in this process (the workers
        are forked). Its result must be picklable.
    order : iterable of int
        The columns, in the order to start them (longest first balances the
        cores best).
    workers : int
        Processes; 1 (or a platform without fork) runs here, in order.
    """
    global _TASK
    order = list(order)
    if workers <= 1 or len(order) <= 1 or not can_fork():
        for j in order:
            yield j, task(j)
        return
    _TASK = task
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork"),
                                 initializer=one_blas_thread) as pool:
            futures = {pool.submit(_run, j): j for j in order}
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
    finally:
        _TASK = None
