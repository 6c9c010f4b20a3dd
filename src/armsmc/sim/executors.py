"""Executors: where the rollouts of one population run (serial, threads, processes).

An executor evaluates the objective ``J`` (eq. 27) of every row of a population of gain
vectors through the compiled rollout. All executors give bit-identical values for the same
rows: each row is one independent rollout of the same compiled step, whatever the batch it
runs in, so the optimizer's result does not depend on the executor (tested).

``serial``
    One call into the compiled batch map, one thread (:class:`SerialExecutor`).
``threads``
    One call into the compiled batch map with ``workers`` threads inside C
    (:class:`ThreadExecutor`; default all cores).
``processes``
    A :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` or ``spawn``, never
    ``fork``); each worker loads the library from the content-hash cache and evaluates a
    contiguous slice of the population (:class:`ProcessExecutor`).

The interface is small so that other back-ends (a Dask cluster, say) slot in: subclass
:class:`Executor`, implement :meth:`Executor.map_population` (``scn, controller, X -> J``)
and, if it holds resources, :meth:`Executor.close`; add the class to :data:`EXECUTORS`.
:func:`evaluate_rows` is a plain module-level function that any remote worker can run, and
:func:`split_rows` cuts a population into contiguous slices.

Examples
--------
>>> import numpy as np
>>> from armsmc.params import PAPER, preset
>>> X = np.array([preset("nsmc-egwo").law_vector()] * 2)
>>> with make_executor("serial") as ex:
...     J = ex.map_population(PAPER.replace(horizon=0.2), "nsmc", X)
>>> J.shape, bool(J[0] == J[1])
((2,), True)
"""

from __future__ import annotations

import multiprocessing
import operator
import os
import signal
import threading
import time
from abc import ABC, abstractmethod
from concurrent.futures import ProcessPoolExecutor
from typing import Any, ClassVar

import numpy as np

from ..control.scenario import Scenario
from ..errors import ArmsmcError, ParameterError, check_choice

__all__ = [
    "EXECUTORS",
    "Executor",
    "ProcessExecutor",
    "SerialExecutor",
    "ThreadExecutor",
    "evaluate_rows",
    "make_executor",
    "split_rows",
]


def cpu_count() -> int:
    """Cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _check_workers(name: str, workers: object) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool):
        raise ParameterError(f"workers must be an integer >= 1; got {workers!r}")
    try:
        n = operator.index(workers)  # type: ignore[arg-type]
    except TypeError:
        raise ParameterError(f"workers must be an integer >= 1; got {workers!r}") from None
    if n < 1:
        raise ParameterError(f"workers must be an integer >= 1; got {n}")
    return n


def _check_population(X: object) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise ParameterError(
            f"X must be a population of gain vectors, shape (rows >= 1, width); got {X.shape}"
        )
    return X


def evaluate_rows(
    scn: Scenario, controller: str, X: np.ndarray, backend: str = "auto", threads: int = 1
) -> np.ndarray:
    """Objective ``J`` of every row of ``X`` in one call into the compiled batch map.

    A thin, picklable wrapper of :func:`armsmc.sim.simulate.rollout_batch` for workers in
    other processes (or on other machines): it loads the library for ``(scn, controller,
    len(X), threads)`` from the content-hash cache, compiling it once if needed.

    Parameters
    ----------
    scn : Scenario
    controller : str
        Controller of the compiled law (``"nsmc"`` when tuning).
    X : ndarray, shape (rows, width)
        Gain vectors ``[kp1, kd1, kp2, kd2, Ks, gamma, mu]``.
    backend : {"auto", "c", "vm"}
    threads : int
        Threads inside the compiled map (1: serial; 0: all cores).

    Returns
    -------
    ndarray, shape (n,)
        ``J`` per row, ``inf`` for diverged or invalid rows.
    """
    from .simulate import rollout_batch

    return rollout_batch(scn, controller, X, backend=backend, threads=threads)


def split_rows(n: int, parts: int) -> list[slice]:
    """``min(parts, n)`` contiguous slices covering ``range(n)``, sizes differing by <= 1.

    Examples
    --------
    >>> split_rows(5, 2)
    [slice(0, 3, None), slice(3, 5, None)]
    """
    parts = max(1, min(parts, n))
    q, r = divmod(n, parts)
    out, start = [], 0
    for i in range(parts):
        stop = start + q + (1 if i < r else 0)
        out.append(slice(start, stop))
        start = stop
    return out


class Executor(ABC):
    """Evaluates populations of gain vectors; the base class of every executor.

    Parameters
    ----------
    workers : int, optional
        Degree of parallelism (its meaning depends on the executor); None for its default.
    backend : {"auto", "c", "vm"}, default "auto"
        Compiled C or the CasADi virtual machine (see :func:`armsmc.sim.codegen.load`).

    Notes
    -----
    Executors are context managers; :meth:`close` releases what they hold (a process pool,
    a cluster connection) and is safe to call twice.
    """

    #: The name under which the executor is registered in :data:`EXECUTORS`.
    name: ClassVar[str] = ""

    def __init__(self, workers: int | None = None, *, backend: str = "auto") -> None:
        from .codegen import BACKENDS

        self._workers = _check_workers(self.name, workers)
        self.backend = check_choice("backend", backend, BACKENDS)

    @property
    def workers(self) -> int:
        """Degree of parallelism actually used."""
        return self._workers or cpu_count()

    @abstractmethod
    def map_population(self, scn: Scenario, controller: str, X: np.ndarray) -> np.ndarray:
        """``J`` of every row of ``X`` (gain vectors, shape ``(rows, width)``: see
        :func:`~armsmc.sim.simulate.rollout_batch`) under ``scn``; shape ``(rows,)``.

        Diverged or invalid rows give ``inf``; the values do not depend on the executor.
        """

    def close(self) -> None:  # noqa: B027 - optional hook, not abstract
        """Release resources (nothing for in-process executors)."""

    def describe(self) -> dict[str, Any]:
        """``{"executor": name, "workers": n, "backend": backend}`` for result files."""
        return {"executor": self.name, "workers": self.workers, "backend": self.backend}

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers}, backend={self.backend!r})"


class SerialExecutor(Executor):
    """The whole population in one call into the compiled map, on one thread."""

    name = "serial"

    def __init__(self, workers: int | None = None, *, backend: str = "auto") -> None:
        super().__init__(workers, backend=backend)
        if self._workers not in (None, 1):
            raise ParameterError(
                f"workers must be 1 (or not given) with the serial executor; got "
                f"{self._workers} (use executor 'threads' or 'processes')"
            )

    @property
    def workers(self) -> int:
        return 1

    def map_population(self, scn: Scenario, controller: str, X: np.ndarray) -> np.ndarray:
        return evaluate_rows(scn, controller, _check_population(X), self.backend, threads=1)


class ThreadExecutor(Executor):
    """The whole population in one call into the compiled map, ``workers`` threads in C.

    ``workers`` defaults to the cores available; the compiled map uses at most one thread
    per row.
    """

    name = "threads"

    def map_population(self, scn: Scenario, controller: str, X: np.ndarray) -> np.ndarray:
        X = _check_population(X)
        return evaluate_rows(scn, controller, X, self.backend, threads=self.workers)


def _watch_main(main: int, pidfd: int | None) -> None:  # pragma: no cover - in workers
    """Exit this worker as soon as the main process is gone (e.g. killed with -9).

    Under ``forkserver`` a worker's parent is the fork server, which itself stays alive
    while any worker does, so the main process is watched directly: through a pidfd where
    Linux has one (readable once the process has terminated), else by polling.
    """
    if pidfd is not None:
        import select

        poller = select.poll()
        poller.register(pidfd, select.POLLIN)
        poller.poll()
        os._exit(1)
    import time

    parent = os.getppid()
    while True:
        time.sleep(0.5)
        try:
            os.kill(main, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:
            pass
        if os.getppid() != parent and parent == main:
            os._exit(1)


def _worker_init(main: int) -> None:  # pragma: no cover - runs in the workers
    # Ctrl-C in a terminal reaches the whole process group: only the main process reacts
    # (it saves nothing new and shuts the pool down); the workers finish their slice.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A pool whose main process was killed must not outlive it.
    try:
        pidfd = os.pidfd_open(main)
    except (AttributeError, OSError):
        pidfd = None
    threading.Thread(target=_watch_main, args=(main, pidfd), daemon=True).start()


#: Start methods a :class:`ProcessExecutor` accepts (``fork`` is unsafe once CasADi or the
#: compiled map has started threads in the parent).
START_METHODS = ("forkserver", "spawn")


class ProcessExecutor(Executor):
    """A pool of worker processes, each evaluating a contiguous slice of the population.

    Parameters
    ----------
    workers : int, optional
        Number of processes (default: the cores available). A population of ``n`` rows is
        cut into ``min(workers, n)`` slices by :func:`split_rows`.
    backend : {"auto", "c", "vm"}
    start_method : {"forkserver", "spawn"}, optional
        Default ``forkserver`` where the platform has it, else ``spawn``.

    Notes
    -----
    The pool starts at the first :meth:`map_population`. Each worker pays, once, the cost
    of importing armsmc and building the CasADi functions (the compiled library itself comes
    from the content-hash cache; the first worker to need a slice size compiles it).
    Workers ignore SIGINT (the main process handles Ctrl-C) and exit when the main process
    disappears.
    """

    name = "processes"

    def __init__(
        self,
        workers: int | None = None,
        *,
        backend: str = "auto",
        start_method: str | None = None,
    ) -> None:
        super().__init__(workers, backend=backend)
        available = multiprocessing.get_all_start_methods()
        if start_method is None:
            start_method = "forkserver" if "forkserver" in available else "spawn"
        check_choice("start_method", start_method, [m for m in START_METHODS if m in available])
        self.start_method = start_method
        self._pool: ProcessPoolExecutor | None = None

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method)
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=ctx,
                initializer=_worker_init,
                initargs=(os.getpid(),),
            )
        return self._pool

    def map_population(self, scn: Scenario, controller: str, X: np.ndarray) -> np.ndarray:
        X = _check_population(X)
        pool = self._get_pool()
        futures = [
            pool.submit(evaluate_rows, scn, controller, X[sl], self.backend, 1)
            for sl in split_rows(X.shape[0], self.workers)
        ]
        try:
            return np.concatenate([np.asarray(f.result(), dtype=float) for f in futures])
        except BaseException:
            for f in futures:
                f.cancel()
            raise

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "start_method": self.start_method}


#: Executors by name; :func:`make_executor` and ``armsmc tune --executor`` look names up
#: here (add an entry to register another executor, e.g. one that runs on Dask).
EXECUTORS: dict[str, type[Executor]] = {
    "serial": SerialExecutor,
    "threads": ThreadExecutor,
    "processes": ProcessExecutor,
}


def make_executor(
    name: str = "threads", workers: int | None = None, *, backend: str = "auto", **options: Any
) -> Executor:
    """The executor registered as ``name`` in :data:`EXECUTORS`.

    Parameters
    ----------
    name : str
        ``"serial"``, ``"threads"`` (default) or ``"processes"``, or any registered name.
    workers : int, optional
        Threads or processes (default: all cores; must be 1 or None for ``"serial"``).
    backend : {"auto", "c", "vm"}
    **options
        Passed to the executor class (e.g. ``start_method`` for ``"processes"``).

    Raises
    ------
    armsmc.errors.ParameterError
        For an unknown name, ``workers < 1`` or an unknown backend.
    """
    check_choice("executor", name, EXECUTORS)
    return EXECUTORS[name](workers, backend=backend, **options)


# --------------------------------------------------------------------------- Dask (optional)


def _distributed() -> Any:
    """The ``distributed`` module, or a one-line error saying how to install it."""
    try:
        import dask  # noqa: F401 - the package that distributed needs
        import distributed
    except ImportError:
        raise ParameterError(
            "executor 'dask' needs Dask distributed: pip install 'armsmc[dask]' "
            "(from a clone: python -m pip install -e '.[dask]')"
        ) from None
    return distributed


#: Default of ``DaskExecutor(progress_timeout=...)`` and ``campaign --dask-timeout`` [s].
DASK_TIMEOUT = 300.0


class DaskError(ArmsmcError, RuntimeError):
    """The Dask cluster lost its scheduler, or went without workers for too long."""


def dask_failure(exc: BaseException, address: str) -> DaskError | None:
    """The one-line :class:`DaskError` for an exception that means the cluster is gone
    (a cancelled future, a closed connection), else ``None``."""
    from concurrent.futures import CancelledError

    try:
        from distributed.comm.core import CommClosedError
    except ImportError:  # pragma: no cover - distributed is there when this is called
        CommClosedError = OSError  # noqa: N806
    if isinstance(exc, CancelledError):
        why = str(exc).split("\n")[0].strip() or type(exc).__name__
        return DaskError(f"the Dask scheduler at {address} was lost ({why})")
    if isinstance(exc, (CommClosedError, OSError)):
        cause = exc.__cause__ or exc.__context__
        why = type(cause if isinstance(cause, OSError) else exc).__name__
        return DaskError(f"the Dask scheduler at {address} was lost (connection failed: {why})")
    return None


class _StallWatch:
    """Raises :class:`DaskError` when no task has finished while the cluster had no worker
    for ``timeout`` seconds (probing the scheduler about once a second)."""

    def __init__(self, client: Any, timeout: float, address: str) -> None:
        self.client, self.timeout, self.address = client, float(timeout), address
        self.last = time.monotonic()
        self._probe_at = 0.0
        self._interval = min(1.0, self.timeout / 4)

    def progress(self) -> None:
        self.last = time.monotonic()

    def check(self) -> None:
        now = time.monotonic()
        if now < self._probe_at:
            return
        self._probe_at = now + self._interval
        try:
            workers = len(self.client.nthreads())
        except Exception:  # noqa: BLE001 - an unreachable scheduler has no workers for us
            workers = 0
        if workers:
            self.last = now
        elif now - self.last > self.timeout:
            raise DaskError(
                f"no Dask worker for {self.timeout:g} s (scheduler {self.address}) and no task "
                "finished; start workers, or raise the timeout (--dask-timeout)"
            )


class DaskExecutor(Executor):
    """A Dask distributed cluster: each worker evaluates a contiguous slice of the population.

    Needs ``dask[distributed]`` (the ``dask`` extra), imported only when the executor
    connects, so armsmc works without it.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the :class:`distributed.LocalCluster` started when there is no
        scheduler (default: the cores available; one thread each). Must not be given with
        ``scheduler``: a running cluster has its own workers.
    backend : {"auto", "c", "vm"}
    scheduler : str, optional
        Address of a running scheduler, e.g. ``"tcp://127.0.0.1:8786"`` (``dask scheduler``
        plus ``dask worker`` processes). Default: Dask's ``scheduler-address`` setting
        (``$DASK_SCHEDULER_ADDRESS``) if set, else a ``LocalCluster`` on the loopback
        interface.
    timeout : float, default 10
        Seconds to wait for the scheduler.
    progress_timeout : float, default :data:`DASK_TIMEOUT` (300)
        Seconds a computation may go with no worker connected and no task finished before
        it is abandoned with a :class:`DaskError` (every worker gone: Dask would wait for
        one forever). A lost scheduler is a :class:`DaskError` at once.

    Notes
    -----
    The executor connects at its first use (:attr:`client`). Tasks carry the scenario and
    the gain rows, nothing binary: each worker loads the compiled library from its own
    content-hash cache, generating and compiling it once if needed, so the values are those
    of every other executor. A task that raises is retried :attr:`retries` times; one whose
    worker dies is rescheduled by the scheduler (up to Dask's
    ``distributed.scheduler.allowed-failures``).

    The local cluster's workers run without Dask's statistical profiler (with it, a tuning
    run took about 25 % longer on a 2-core machine); start the workers of a cluster of your
    own with ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` for the same speed.

    Examples
    --------
    >>> import numpy as np
    >>> from armsmc.params import PAPER, preset
    >>> with DaskExecutor(2) as ex:  # doctest: +SKIP
    ...     J = ex.map_population(PAPER.replace(horizon=0.2), "nsmc",
    ...                           np.array([preset("nsmc-egwo").law_vector()] * 4))
    """

    name = "dask"
    #: Retries of a task that raised (passed to ``Client.submit``).
    retries: ClassVar[int] = 2

    def __init__(
        self,
        workers: int | None = None,
        *,
        backend: str = "auto",
        scheduler: str | None = None,
        timeout: float = 10.0,
        progress_timeout: float = DASK_TIMEOUT,
    ) -> None:
        super().__init__(workers, backend=backend)
        if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
            raise ParameterError(
                f"scheduler must be an address such as tcp://HOST:PORT; got {scheduler!r}"
            )
        if scheduler is not None and self._workers is not None:
            raise ParameterError(
                "workers must not be given with a scheduler (the cluster at "
                f"{scheduler} has its own workers); got workers={self._workers}"
            )
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout > 0:
            raise ParameterError(f"timeout must be a number of seconds > 0; got {timeout!r}")
        if (
            isinstance(progress_timeout, bool)
            or not isinstance(progress_timeout, (int, float))
            or not 0 < progress_timeout < float("inf")
        ):
            raise ParameterError(
                f"progress_timeout must be a number of seconds > 0; got {progress_timeout!r}"
            )
        self.scheduler = scheduler.strip() if scheduler else None
        self.timeout = float(timeout)
        self.progress_timeout = float(progress_timeout)
        self._client: Any = None
        self._cluster: Any = None
        self._address: str | None = None

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` (connecting, or starting the local cluster, first)."""
        if self._client is None:
            self._connect()
        return self._client

    def _connect(self) -> None:
        distributed = _distributed()
        import logging

        import dask

        address = self.scheduler or dask.config.get("scheduler-address", None)
        if address:
            try:
                self._client = distributed.Client(
                    address, timeout=self.timeout, set_as_default=False
                )
            except (OSError, TimeoutError, ValueError) as exc:
                raise ParameterError(
                    f"cannot connect to the Dask scheduler at {address}: {exc}"
                ) from None
            self._address = str(address)
            return
        # Dask's statistical profiler samples every worker thread each 10 ms; it made a tuning
        # run about 25 % longer (2 cores), so the local cluster runs without it.
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            self._cluster = distributed.LocalCluster(
                n_workers=self._workers or cpu_count(),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",  # only the loopback interface
                silence_logs=logging.ERROR,
            )
        self._client = distributed.Client(self._cluster, set_as_default=False)
        self._address = None

    @property
    def workers(self) -> int:
        """Worker threads of the cluster (with a scheduler: those connected right now)."""
        if self._cluster is not None or (self._client is None and self.scheduler is None):
            return self._workers or cpu_count()
        return max(1, sum(self.client.nthreads().values()))

    def map_population(self, scn: Scenario, controller: str, X: np.ndarray) -> np.ndarray:
        X = _check_population(X)
        client = self.client
        futures = [
            client.submit(
                evaluate_rows,
                scn,
                controller,
                X[sl],
                self.backend,
                1,
                pure=False,
                retries=self.retries,
            )
            for sl in split_rows(X.shape[0], self.workers)
        ]
        try:
            self.wait(futures)
            parts = client.gather(futures)
        except BaseException as exc:
            try:
                client.cancel(futures)
            except Exception:  # noqa: BLE001 - the cluster may be gone already
                pass
            lost = dask_failure(exc, self.describe()["scheduler"])
            if lost is not None:
                raise lost from None
            raise
        return np.concatenate([np.asarray(p, dtype=float) for p in parts])

    def stall_watch(self) -> _StallWatch:
        """A watch of this cluster for :attr:`progress_timeout` (see :class:`_StallWatch`)."""
        return _StallWatch(self.client, self.progress_timeout, self.describe()["scheduler"])

    def wait(self, futures: list) -> None:
        """Wait until every future is done; :class:`DaskError` if the cluster stalls."""
        watch = self.stall_watch()
        pending = list(futures)
        while pending:
            still = [f for f in pending if not f.done()]
            if len(still) < len(pending):
                watch.progress()
            else:
                watch.check()
                time.sleep(0.02)
            pending = still

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def describe(self) -> dict[str, Any]:
        where = self._address or self.scheduler or "LocalCluster (loopback)"
        return {**super().describe(), "scheduler": where}


EXECUTORS["dask"] = DaskExecutor
__all__ += ["DaskExecutor", "DaskError"]
