"""Peer optimizers for the tuner comparison, in the harness of
:func:`armsmc.tuning.optimize.minimize`.

One public function, :func:`minimize_peer`, runs one of

``de``
    :func:`scipy.optimize.differential_evolution` (``best1bin``, ``updating="deferred"``,
    ``vectorized=True``), without polishing. The initial population is a Latin hypercube of
    exactly ``popsize`` rows drawn from the seeded generator; ``maxiter`` is the largest
    number of generations with ``popsize * (maxiter + 1) <= budget``. The convergence
    tolerance is off (``tol=0``) so that the run spends its budget as GWO does; pass
    ``tol=...`` to get scipy's default early stop back.
``de-polish``
    The same, then scipy's own polish (L-BFGS-B with finite-difference gradients, started
    from the best member). Its evaluations count in the budget: by default
    ``polish_budget = budget // 10`` rollouts are kept for it (generations that would eat into
    them are not run), and any budget the generations leave over goes to the polish too. The
    budget is a hard cap: the objective is wrapped by a counter that stops the run when it
    is spent, and the best point evaluated so far is returned.
``cma``
    CMA-ES through the ``cma`` package on the box scaled to ``[0, 1]`` (its ``bounds``
    option, boundary handling ``BoundTransform``), ``popsize`` candidates per generation,
    ``x0`` uniform in the box from the seeded generator, ``sigma0 = 0.3`` (of the scaled
    box). The last generation is cut to the rollouts left, so ``nfev == budget`` unless
    CMA-ES stops by one of its own termination criteria first (then ``message`` names it).
``random``
    Uniform random search over the box in batches of ``popsize`` (the last batch cut to the
    budget): ``nfev == budget``.

Common rules
------------
* ``budget`` counts objective rows (rollouts) exactly: ``nfev <= budget`` always.
* Non-finite objective values (nan, inf) rank last. They are reported as ``inf``; CMA-ES needs
  finite values, so it is told ``penalty`` (default ``1e30``, far above any finite J of this
  project) instead of ``inf`` -- ranking is all CMA-ES uses, so the penalty's size is moot as
  long as it exceeds every finite value.
* ``history[k]`` is the best value found after the ``k``-th call of ``fun`` (the first is the
  initial population, or the first batch) and ``nfev_history[k]`` the evaluations made by then,
  so "rollouts to reach a target" is the first ``nfev_history[k]`` with
  ``history[k] <= target``. For DE and CMA-ES a call is one generation; the polish of
  ``de-polish`` calls ``fun`` with one row at a time.
* The same seed gives the same result. ``cma`` draws from :mod:`numpy.random`'s global
  state; it is run on a private state that is swapped in around every call into ``cma``, so
  the caller's global state is neither used nor changed.
"""

from __future__ import annotations

import inspect
import math
import operator
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult

from ..errors import ParameterError, check_choice
from .optimize import BoundsLike, SeedLike, _check_bounds, _make_rng, evaluate_population

__all__ = ["PEER_METHODS", "minimize_peer"]

#: The methods :func:`minimize_peer` knows.
PEER_METHODS = ("de", "de-polish", "cma", "random")

_MIN_POPSIZE = {"de": 5, "de-polish": 5, "cma": 2, "random": 1}

#: What CMA-ES is told instead of a non-finite value.
CMA_PENALTY = 1e30

_MESSAGES = {
    0: "budget spent",
    1: "stopped by the user callback",
    2: "budget spent without a finite objective value",
}


class _BudgetSpent(Exception):
    """Raised inside the objective wrapper when the budget is spent (private)."""


class _UserStop(Exception):
    """Raised inside the objective wrapper when the user callback asks to stop (private)."""


def _as_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be an integer >= {minimum}; got {value!r}")
    try:
        v = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ParameterError(f"{name} must be an integer >= {minimum}; got {value!r}") from None
    if v < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}; got {v}")
    return v


class _Counter:
    """The objective as every peer sees it: counts rows, keeps the best, enforces the cap."""

    def __init__(self, fun, lo, hi, budget, batch, callback):
        self.fun, self.lo, self.hi = fun, lo, hi
        self.budget, self.batch, self.callback = budget, batch, callback
        self.nfev = 0
        self.nit = 0
        self.best_x = lo + 0.5 * (hi - lo)
        self.best_f = math.inf
        self.history: list[float] = []
        self.nfev_history: list[int] = []

    @property
    def left(self) -> int:
        return self.budget - self.nfev

    def _raw(self, X: np.ndarray) -> np.ndarray:
        return evaluate_population(self.fun, X, self.batch)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Values of the rows of ``X`` (clipped to the box); raises once the budget is gone.

        A call with more rows than are left evaluates the rows that fit, records them and
        raises :class:`_BudgetSpent`, so that ``nfev`` ends at the budget exactly.
        """
        X = np.clip(np.atleast_2d(np.asarray(X, dtype=float)), self.lo, self.hi)
        if self.left <= 0:
            raise _BudgetSpent
        cut = X.shape[0] > self.left
        if cut:
            X = X[: self.left]
        f = self._raw(X)
        self.nfev += X.shape[0]
        i = int(np.argmin(f))  # first of the smallest: ties go to the earlier point
        if f[i] < self.best_f:
            self.best_f, self.best_x = float(f[i]), X[i].copy()
        self.history.append(self.best_f)
        self.nfev_history.append(self.nfev)
        if self.callback is not None:
            try:
                stop = bool(self.callback(self.result(status=3, message="in progress")))
            except StopIteration:
                stop = True
            if stop:
                raise _UserStop
        if cut:
            raise _BudgetSpent
        return f

    def result(self, status: int, message: str | None = None, **extra) -> OptimizeResult:
        if message is None:
            message = _MESSAGES[status]
        return OptimizeResult(
            x=self.best_x.copy(),
            fun=self.best_f,
            nit=self.nit,
            nfev=self.nfev,
            success=status == 0,
            status=status,
            message=message,
            history=np.array(self.history, dtype=float),
            nfev_history=np.array(self.nfev_history, dtype=np.int64),
            **extra,
        )


# --------------------------------------------------------------------------- the peers


def _run_random(obj: _Counter, rng: np.random.Generator, popsize: int, **options) -> str:
    if options:
        raise ParameterError(f"method 'random' takes no options; got {', '.join(options)}")
    span = obj.hi - obj.lo
    while obj.left > 0:
        k = min(popsize, obj.left)
        obj(obj.lo + rng.random((k, obj.lo.size)) * span)
        obj.nit += 1
    return _MESSAGES[0]


def _run_de(
    obj: _Counter,
    rng: np.random.Generator,
    popsize: int,
    polish: bool,
    polish_budget: int | None = None,
    **options,
) -> str:
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    forbidden = {
        "vectorized", "polish", "rng", "seed", "maxiter", "popsize", "init", "callback",
        "updating", "func", "bounds", "workers",
    }  # fmt: skip
    bad = sorted(forbidden & set(options))
    if bad:
        raise ParameterError(
            f"method 'de' sets {', '.join(bad)} itself (use budget, popsize and seed)"
        )
    unknown = sorted(set(options) - set(inspect.signature(differential_evolution).parameters))
    if unknown:
        raise ParameterError(
            "method 'de' takes polish_budget (de-polish) and keywords of "
            f"scipy.optimize.differential_evolution; got {', '.join(unknown)}"
        )
    budget = obj.budget
    if polish:
        reserve = budget // 10 if polish_budget is None else polish_budget
        reserve = _as_int("polish_budget", reserve, 0)
    else:
        if polish_budget is not None:
            raise ParameterError("polish_budget is only for method 'de-polish'")
        reserve = 0
    if budget - reserve < popsize:
        raise ParameterError(
            f"budget must leave room for the initial population of popsize={popsize} rows"
            + (f" besides polish_budget={reserve}" if polish else "")
            + f"; got budget={budget}"
        )
    maxiter = (budget - reserve) // popsize - 1
    n = obj.lo.size
    init = qmc.LatinHypercube(d=n, rng=rng).random(popsize)
    init = obj.lo + init * (obj.hi - obj.lo)
    kwargs: dict[str, Any] = {"tol": 0.0, "atol": 0.0}
    kwargs.update(options)

    def vfun(XT: np.ndarray) -> np.ndarray:  # scipy hands (n_dim, S) when vectorized
        return obj(np.asarray(XT).T)

    def count(intermediate_result) -> None:  # scipy passes by this name
        obj.nit += 1

    # inf/nan objective values make L-BFGS-B's finite differences warn; they still rank last
    with np.errstate(invalid="ignore"):
        res = differential_evolution(
            vfun,
            list(zip(obj.lo.tolist(), obj.hi.tolist(), strict=True)),
            maxiter=maxiter,
            init=init,
            rng=rng,
            polish=polish,
            vectorized=True,
            updating="deferred",
            callback=count,
            **kwargs,
        )
    if polish:
        return f"DE then scipy's polish finished within the budget ({obj.nfev} of {budget})"
    return f"DE: {obj.nit} generations ({res.message})"


def _run_cma(
    obj: _Counter,
    rng: np.random.Generator,
    popsize: int,
    sigma0: float = 0.3,
    x0: Any = None,
    penalty: float = CMA_PENALTY,
    **options,
) -> str:
    import cma

    n = obj.lo.size
    span = obj.hi - obj.lo
    if x0 is None:
        z0 = rng.random(n)
    else:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"x0 must be {n} finite numbers; got {x0!r}")
        z0 = np.clip((x0 - obj.lo) / span, 0.0, 1.0)
    if not (isinstance(sigma0, (int, float)) and math.isfinite(sigma0) and sigma0 > 0):
        raise ParameterError(f"sigma0 must be a positive number; got {sigma0!r}")
    cma_seed = int(rng.integers(1, 2**32 - 1))  # cma: seed 0 or None means "from the clock"
    opts = {
        "bounds": [0.0, 1.0],
        "popsize": popsize,
        "seed": cma_seed,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
    }
    unknown = sorted(set(options) - set(cma.CMAOptions()))
    if unknown:
        raise ParameterError(
            f"method 'cma' takes sigma0, x0, penalty and cma options; got {', '.join(unknown)}"
        )
    opts.update(options)

    # cma draws from numpy.random's global state: run it on a private one.
    private = np.random.RandomState(cma_seed).get_state()

    def in_private(call):
        nonlocal private
        saved = np.random.get_state()
        np.random.set_state(private)
        try:
            return call()
        finally:
            private = np.random.get_state()
            np.random.set_state(saved)

    es = in_private(lambda: cma.CMAEvolutionStrategy(z0.tolist(), float(sigma0), opts))
    while obj.left > 0:
        stop = in_private(es.stop)
        if stop:
            return "CMA-ES stopped before the budget was spent: " + ", ".join(map(str, stop))
        Z = in_private(es.ask)
        Zarr = np.clip(np.asarray(Z, dtype=float), 0.0, 1.0)
        f = obj(obj.lo + Zarr * span)  # raises _BudgetSpent after a cut last generation
        told = np.where(np.isfinite(f), f, penalty).tolist()
        in_private(lambda Z=Z, told=told: es.tell(Z, told))
        obj.nit += 1
    return _MESSAGES[0]


# --------------------------------------------------------------------------- entry


def minimize_peer(
    fun: Callable[..., Any],
    bounds: BoundsLike,
    method: str,
    *,
    budget: int,
    seed: SeedLike,
    batch: bool = True,
    popsize: int = 20,
    callback: Callable[[OptimizeResult], Any] | None = None,
    **options: Any,
) -> OptimizeResult:
    """Minimise ``fun`` over a box with a peer of the grey wolf optimizers, on a rollout budget.

    Parameters
    ----------
    fun : callable
        With ``batch=True`` (default) ``fun(X) -> array (S,)`` for ``X`` of shape
        ``(S, n_dim)``; with ``batch=False`` ``fun(x) -> float``. Non-finite values rank last.
    bounds : sequence of (lo, hi) pairs or scipy.optimize.Bounds
        Finite box; no point outside it is evaluated.
    method : {"de", "de-polish", "cma", "random"}
        See the module docstring.
    budget : int
        Objective evaluations (rows) allowed, a hard cap: ``nfev <= budget``.
    seed : None, int or numpy.random.Generator
        Same seed, same result.
    popsize : int, default 20
        Rows per generation (DE, CMA-ES) or per batch (random).
    callback : callable, optional
        ``callback(intermediate_result)`` after every call of ``fun``; a true return value or
        ``StopIteration`` stops the run (``status = 1``).
    **options
        ``de``/``de-polish``: further keywords of ``differential_evolution`` (``strategy``,
        ``mutation``, ``recombination``, ``tol``, ...) and, for ``de-polish``,
        ``polish_budget`` (default ``budget // 10``). ``cma``: ``sigma0`` (default 0.3),
        ``x0`` (in the units of ``bounds``; default uniform from ``seed``), ``penalty``
        (default ``1e30``) and further ``cma`` options.

    Returns
    -------
    OptimizeResult
        ``x``, ``fun`` (best value, ``inf`` if none was finite), ``nit`` (generations or
        batches), ``nfev``, ``success``, ``status`` (0 done, 1 stopped by the callback, 2 done
        without a finite value), ``message``, ``history``, ``nfev_history``, ``method``,
        ``budget``, ``popsize`` and, for ``de-polish``, ``polish_nfev`` (rows spent polishing).
    """
    method = check_choice("method", method, PEER_METHODS)
    lo, hi = _check_bounds(bounds)
    budget = _as_int("budget", budget, 1)
    popsize = _as_int("popsize", popsize, _MIN_POPSIZE[method])
    rng, _ = _make_rng(seed)
    obj = _Counter(fun, lo, hi, budget, bool(batch), callback)
    status = None
    try:
        if method == "random":
            message = _run_random(obj, rng, popsize, **options)
        elif method in ("de", "de-polish"):
            message = _run_de(obj, rng, popsize, polish=method == "de-polish", **options)
        else:
            message = _run_cma(obj, rng, popsize, **options)
    except _BudgetSpent:
        message = _MESSAGES[0]
    except _UserStop:
        status, message = 1, _MESSAGES[1]
    if status is None:
        status = 0 if math.isfinite(obj.best_f) else 2
        if status == 2:
            message = _MESSAGES[2]
    extra: dict[str, Any] = {"method": method, "budget": budget, "popsize": popsize}
    if method == "de-polish":
        # every generation (and the initial population) evaluates popsize rows
        extra["polish_nfev"] = max(0, obj.nfev - popsize * (obj.nit + 1))
    return obj.result(status, message, **extra)
