"""
Where the cases of a sweep run: this process, a local process pool, or a Dask cluster.

:func:`run_sweep` hands :func:`~friction_drive_axis.core.simulation.sweep.run_case` to
``concurrent.futures.ProcessPoolExecutor`` (the default: one worker per core) or, given a
scheduler address, to an existing Dask distributed cluster (``distributed.Client``; the sweep is
scattered to the workers once). Results come back in case order; a case is a pure function of the
sweep and its values, so they are the same wherever it ran. No job system of our own.
"""

from concurrent.futures import ProcessPoolExecutor
import functools
import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

from friction_drive_axis.core.simulation.sweep import run_case, run_serial, Sweep
from threadpoolctl import threadpool_limits

Progress = Callable[[int, int], None]


def default_workers() -> int:
    """Return the number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def one_blas_thread() -> None:
    """
    Limit numpy's BLAS to one thread in this process (a pool worker's initializer).

    A case's matrices are tiny: BLAS threads only contend for the cores the other cases need
    (measured: the 2-process pool was no faster than a serial run until each used one thread).
    """
    threadpool_limits(1)


def run_pool(sweep: Sweep, cases: Sequence[Mapping[str, Any]], workers: Optional[int] = None,
             progress: Optional[Progress] = None) -> List[Dict[str, Any]]:
    """Run the cases on a local process pool (``workers`` processes, default: the cores)."""
    workers = workers or default_workers()
    if workers <= 1:
        with threadpool_limits(1):
            return run_serial(sweep, cases)
    chunk = max(1, len(cases) // (8 * workers))
    out: List[Dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=workers, initializer=one_blas_thread) as pool:
        for result in pool.map(functools.partial(run_case, sweep), cases, chunksize=chunk):
            out.append(result)
            if progress is not None:
                progress(len(out), len(cases))
    return out


def run_dask(sweep: Sweep, cases: Sequence[Mapping[str, Any]], scheduler: str,
             progress: Optional[Progress] = None) -> List[Dict[str, Any]]:
    """Run the cases on the Dask cluster whose scheduler is at ``scheduler``."""
    from distributed import as_completed, Client
    with Client(scheduler, set_as_default=False) as client:
        shared = client.scatter(sweep, broadcast=True)
        futures = client.map(run_case, [shared] * len(cases), list(cases), pure=False)
        if progress is not None:
            for done, _ in enumerate(as_completed(futures), 1):
                progress(done, len(cases))
        return client.gather(futures)


def run_sweep(sweep: Sweep, scheduler: Optional[str] = None, workers: Optional[int] = None,
              progress: Optional[Progress] = None) -> List[Dict[str, Any]]:
    """
    Run every case of ``sweep``; return the results in case order.

    :param scheduler: a Dask scheduler address (``tcp://host:8786``); None: the process pool.
    :param workers: processes of the local pool (1: serially in this process).
    """
    cases = sweep.cases()
    if scheduler:
        return run_dask(sweep, cases, scheduler, progress)
    return run_pool(sweep, cases, workers, progress)
