"""Where the tasks of a campaign run: in this process, on a local process pool, or on a
Dask cluster.

Each runner takes ``submit(tag, fn, arg)`` and yields ``(tag, result)`` from
``completed()`` as tasks finish. The local pool rebuilds itself when a worker dies and
submits the lost tasks again (at most :data:`RETRIES` times each); on Dask the scheduler
reschedules them. The population executors of :mod:`armsmc.sim.executors` provide the
process start methods, the worker initialiser and the Dask cluster.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..errors import ParameterError, check_choice
from ..sim.executors import (
    DASK_TIMEOUT,
    START_METHODS,
    DaskExecutor,
    _worker_init,
    cpu_count,
    dask_failure,
)
from .campaign_spec import _int
from .records import CampaignError

#: Times a task may lose its worker (local pool) or raise (Dask) before the campaign stops.
RETRIES = 3


EXECUTOR_NAMES = ("local", "dask")


class _InlineRunner:
    """Tasks run one after the other in this process (for tests and debugging)."""

    def __init__(self) -> None:
        self._queue: list[tuple[Any, Callable, Any]] = []

    def submit(self, tag: Any, fn: Callable, arg: Any) -> None:
        self._queue.append((tag, fn, arg))

    def completed(self) -> Iterator[tuple[Any, Any]]:
        while self._queue:
            tag, fn, arg = self._queue.pop(0)
            yield tag, fn(arg)

    def close(self) -> None:
        self._queue.clear()

    def describe(self) -> dict[str, Any]:
        return {"executor": "inline", "workers": 1, "inner": "serial"}


class _LocalRunner:
    """A process pool on this machine; a pool that lost a worker is rebuilt and its
    unfinished tasks are submitted again (each at most :data:`RETRIES` times)."""

    def __init__(self, workers: int | None = None, retries: int = RETRIES) -> None:
        self.workers = workers or cpu_count()
        self.retries = retries
        available = multiprocessing.get_all_start_methods()
        self.start_method = next(m for m in START_METHODS if m in available)
        self._pool: ProcessPoolExecutor | None = None
        self._tasks: dict[Future, tuple[Any, Callable, Any, int]] = {}
        self._deferred: list[tuple[Any, Callable, Any, int]] = []
        self.restarts = 0

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context(self.start_method),
                initializer=_worker_init,
                initargs=(os.getpid(),),
            )
        return self._pool

    def submit(self, tag: Any, fn: Callable, arg: Any, attempts: int = 0) -> None:
        if not self._deferred:
            try:
                self._tasks[self._get_pool().submit(fn, arg)] = (tag, fn, arg, attempts)
                return
            except BrokenProcessPool:
                pass
        self._deferred.append((tag, fn, arg, attempts))  # for the next pool

    def completed(self) -> Iterator[tuple[Any, Any]]:
        while self._tasks or self._deferred:
            lost = bool(self._deferred)
            done = wait(list(self._tasks), return_when=FIRST_COMPLETED)[0] if self._tasks else ()
            for fut in done:
                tag, fn, arg, attempts = self._tasks[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    lost = True
                    continue
                del self._tasks[fut]
                yield tag, result
            if lost:
                self._restart()

    def _restart(self) -> None:
        """A worker died: every unfinished task of the broken pool goes to a new pool."""
        pending = [*self._tasks.values(), *self._deferred]
        self._tasks.clear()
        self._deferred.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        self.restarts += 1
        for tag, fn, arg, attempts in pending:
            if attempts >= self.retries:
                raise CampaignError(
                    f"task {tag} lost its worker process {attempts + 1} times (a crash in "
                    "the compiled code, or the machine ran out of memory?)"
                )
            self.submit(tag, fn, arg, attempts + 1)

    def close(self) -> None:
        self._tasks.clear()
        self._deferred.clear()
        if self._pool is not None:
            procs = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:  # an interrupted campaign does not wait for running tasks
                if p.is_alive():
                    p.terminate()
            self._pool = None

    def describe(self) -> dict[str, Any]:
        return {
            "executor": "local",
            "workers": self.workers,
            "start_method": self.start_method,
            "inner": "serial",
        }


def _worker_profiler() -> bool:
    """Whether Dask's statistical profiler is on in this (worker) process."""
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled", True))


class _DaskRunner:
    """Tasks on a Dask cluster (an :class:`~armsmc.sim.executors.DaskExecutor`'s client)."""

    def __init__(self, executor: DaskExecutor, own: bool, retries: int = RETRIES) -> None:
        from distributed import as_completed

        self.executor, self.own, self.retries = executor, own, retries
        self.client = executor.client
        self._ac = as_completed(loop=self.client.loop)
        self._tags: dict[str, Any] = {}
        try:
            flags = set(self.client.run(_worker_profiler).values())
        except Exception:  # noqa: BLE001 - informational only
            flags = set()
        self.profiler = {frozenset([True]): "on", frozenset([False]): "off"}.get(
            frozenset(flags), "mixed" if flags else "unknown"
        )

    def submit(self, tag: Any, fn: Callable, arg: Any) -> None:
        key = f"armsmc-{fn.__name__}-{uuid.uuid4().hex}"
        fut = self.client.submit(fn, arg, key=key, pure=False, retries=self.retries)
        self._tags[fut.key] = tag
        self._ac.add(fut)

    def completed(self) -> Iterator[tuple[Any, Any]]:
        """Finished tasks as they come; :class:`~armsmc.sim.executors.DaskError` when the
        scheduler is lost or the cluster has had no worker for the executor's
        ``progress_timeout`` (what finished before is already in the results files)."""
        from distributed import KilledWorker

        watch = self.executor.stall_watch()
        address = self.executor.describe()["scheduler"]
        while not self._ac.is_empty():
            if not self._ac.has_ready():
                watch.check()
                time.sleep(0.05)
                continue
            fut = next(self._ac)
            watch.progress()
            tag = self._tags.pop(fut.key)
            try:
                result = fut.result()
            except KilledWorker as exc:
                raise CampaignError(
                    f"task {tag} killed its Dask worker too often ({exc}); a crash in the "
                    "compiled code, or a worker out of memory?"
                ) from None
            except Exception as exc:
                lost = dask_failure(exc, address)
                if lost is None:
                    raise
                raise lost from None
            fut.release()
            yield tag, result

    def close(self) -> None:
        futures = list(self._ac.futures) if hasattr(self._ac, "futures") else []
        try:
            if futures:
                self.client.cancel(futures)
        except Exception:  # noqa: BLE001 - the scheduler may be gone; nothing to cancel
            pass
        if self.own:
            self.executor.close()

    def describe(self) -> dict[str, Any]:
        d = self.executor.describe()
        return {
            "executor": "dask",
            "workers": d["workers"],
            "scheduler": d["scheduler"],
            "worker_profiler": self.profiler,
            "inner": "serial",
        }


def _check_executor(executor: Any, workers: int | None, scheduler: str | None) -> None:
    """Validate the execution options before anything is written."""
    if isinstance(executor, DaskExecutor):
        if workers is not None or scheduler is not None:
            raise ParameterError("workers and scheduler belong to the DaskExecutor given")
        return
    check_choice("executor", executor, (*EXECUTOR_NAMES, "inline"))
    if executor == "dask":
        from ..sim.executors import _distributed

        _distributed()  # the one-line install hint when the dask extra is missing
    if scheduler is not None and executor != "dask":
        raise ParameterError(f"scheduler needs executor 'dask'; got executor {executor!r}")
    if workers is not None:
        _int("workers", workers, 1)
        if executor == "inline" and workers != 1:
            raise ParameterError(f"workers must be 1 with executor 'inline'; got {workers}")
        if scheduler is not None:
            raise ParameterError(
                "workers must not be given with a scheduler (the cluster has its own)"
            )


def _make_runner(
    executor: Any,
    workers: int | None,
    scheduler: str | None,
    backend: str,
    dask_timeout: float = DASK_TIMEOUT,
):
    if isinstance(executor, DaskExecutor):
        return _DaskRunner(executor, own=False)
    if executor == "inline":
        return _InlineRunner()
    if executor == "local":
        return _LocalRunner(workers)
    ex = DaskExecutor(workers, backend=backend, scheduler=scheduler, progress_timeout=dask_timeout)
    return _DaskRunner(ex, own=True)
