"""Executors: where the trials of a campaign run.

Both run :func:`stlfalsify.campaign.worker.run_trial` and yield the records as trials
finish, in any order; the records do not depend on the executor (the seeds come from the
plan), only their ``elapsed_s`` does.

* :class:`LocalExecutor`: a process pool on this machine (``--workers N``); one worker
  runs the trials in this process.
* :class:`DaskExecutor`: Dask distributed, on a running scheduler (``--scheduler
  tcp://host:port``; every worker needs stlfalsify installed) or on a
  ``LocalCluster`` of ``N`` single-threaded worker processes that it starts
  (``--dask-local N``). Needs the ``dist`` extra.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from stlfalsify.campaign.plan import TrialSpec
from stlfalsify.campaign.worker import ignore_interrupts, run_trial
from stlfalsify.errors import StlFalsifyError


class CampaignError(StlFalsifyError, RuntimeError):
    """A campaign that cannot go on (a worker process died, no Dask installed, ...)."""


class Executor(Protocol):
    """Runs trials and yields their records as they finish."""

    @property
    def description(self) -> str:
        """How the trials run, for the results header and the console."""
        ...

    def run(self, trials: Sequence[TrialSpec]) -> Iterator[dict[str, Any]]:
        """Yield the record of every trial of ``trials``, in the order they finish."""
        ...


class LocalExecutor:
    """A pool of ``workers`` processes on this machine (spawned, so the same on every OS).

    With more than one worker each trial runs numba and BLAS on one thread.
    """

    def __init__(self, workers: int = 1) -> None:
        if workers < 1:
            raise CampaignError(f"--workers must be >= 1, got {workers}")
        self.workers = workers

    @property
    def description(self) -> str:
        return "in-process" if self.workers == 1 else f"local pool of {self.workers} processes"

    def run(self, trials: Sequence[TrialSpec]) -> Iterator[dict[str, Any]]:
        if self.workers == 1 or len(trials) <= 1:
            for trial in trials:
                yield run_trial(trial)
            return
        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(trials)),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=ignore_interrupts,
        )
        try:
            pending = {pool.submit(run_trial, trial, True) for trial in trials}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        except BrokenProcessPool as err:
            raise CampaignError(
                f"a worker process died ({err}); the finished trials are saved, run the same "
                "command again to resume"
            ) from None
        finally:
            _stop(pool)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Shut ``pool`` down now: cancel the queued trials and end the running ones."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())  # before shutdown
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


class DaskExecutor:
    """Dask distributed: a scheduler at ``address``, or a new ``LocalCluster`` of
    ``local_workers`` single-threaded processes."""

    def __init__(self, address: str | None = None, local_workers: int | None = None) -> None:
        if (address is None) == (local_workers is None):
            raise CampaignError("give either a scheduler address or a LocalCluster size")
        if local_workers is not None and local_workers < 1:
            raise CampaignError(f"--dask-local must be >= 1, got {local_workers}")
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise CampaignError(
                'Dask executors need the dist extra: pip install "stlfalsify[dist]"'
            ) from None
        self.address = address
        self.local_workers = local_workers

    @property
    def description(self) -> str:
        if self.address is not None:
            return f"dask scheduler {self.address}"
        return f"dask LocalCluster of {self.local_workers} processes"

    def run(self, trials: Sequence[TrialSpec]) -> Iterator[dict[str, Any]]:
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if self.address is None:
            cluster = LocalCluster(
                n_workers=self.local_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
        client = Client(cluster if cluster is not None else self.address)
        try:
            futures = client.map(run_trial, list(trials), single_thread=True, pure=False)
            for future in as_completed(futures):
                yield _dask_result(future)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _dask_result(future: Any) -> dict[str, Any]:
    try:
        return future.result()
    except Exception as err:  # a worker died or the scheduler went away
        raise CampaignError(
            f"a Dask task failed ({type(err).__name__}: {err}); the finished trials are "
            "saved, run the same command again to resume"
        ) from None


def make_executor(
    workers: int = 1, scheduler: str | None = None, dask_local: int | None = None
) -> Executor:
    """The executor the command-line options ask for."""
    if scheduler is not None and dask_local is not None:
        raise CampaignError("give --scheduler or --dask-local, not both")
    if scheduler is not None or dask_local is not None:
        return DaskExecutor(scheduler, dask_local)
    return LocalExecutor(workers)
