"""Grey wolf optimizers: GWO (Mirjalili et al. 2014) and the paper's extended GWO (EGWO).

One public function, :func:`minimize`, and the solver object behind it,
:class:`GreyWolfSolver`, which advances one iteration per :meth:`GreyWolfSolver.step` and can
save and restore its complete state as a plain JSON-serialisable dict, so that an interrupted
run resumes bit for bit.

The algorithm
-------------
Following Mirjalili, Mirjalili & Lewis, "Grey Wolf Optimizer", Adv. Eng. Softw. 69 (2014),
and the author's reference MATLAB code ``GWO.m``:

1. ``n_agents`` wolves are drawn uniformly in the bounds and evaluated (``n_agents``
   function evaluations; this is not an iteration).
2. The leaders alpha, beta, delta are the three best points found so far.
3. Iteration ``l = 0, ..., max_iter - 1``: ``a = 2 - l * (2 / max_iter)``; for every wolf,
   every dimension and every leader ``k`` draw fresh ``r1, r2 ~ U[0, 1)`` and form
   ``A = 2 a r1 - a``, ``C = 2 r2``, ``D = |C X_k - X|``, ``X'_k = X_k - A D``; the new
   position is ``(alpha_F X'_1 + beta_F X'_2 + delta_F X'_3) / 3``, clipped to the bounds.
   The whole population is then evaluated as one batch and the leaders are updated.
   ``history[l]`` is the alpha score after iteration ``l``.

GWO is EGWO with the emphasis ``(alpha_F, beta_F, delta_F) = (1, 1, 1)``; the paper's EGWO
uses ``(1.1, 1.0, 0.9)``.

Determinism
-----------
* Random numbers: the initial population is ``rng.random((n_agents, n_dim))``; iteration
  ``l`` draws one array ``r = rng.random((n_agents, n_dim, 3, 2))`` with
  ``r[i, j, k, 0] = r1`` and ``r[i, j, k, 1] = r2`` for wolf ``i``, dimension ``j`` and
  leader ``k`` (alpha, beta, delta) -- in C order this is exactly the order of the ``rand()``
  calls in ``GWO.m``.
* Leaders: a point enters the leaders if its score is strictly smaller than delta's; it is
  placed after every leader with a score smaller than *or equal to* its own. New points are
  considered in index order within a batch. The leaders are therefore the three best points
  evaluated so far, ties going to the point evaluated first (a new alpha demotes the old
  alpha to beta and the old beta to delta).
* Non-finite objective values (nan, +inf, -inf) are ranked as ``+inf``: they never displace a
  finite leader. Before anything finite has been seen the leaders are the first three wolves
  of the initial population (by score, then index); if nothing finite is ever found the
  result has ``fun = inf`` and ``success = False``.

Differences from ``GWO.m`` (on purpose): the old alpha is demoted to beta (and beta to delta)
instead of being discarded; every move is followed by an evaluation, so a run costs
``n_agents * (max_iter + 1)`` evaluations instead of ``n_agents * max_iter``.
"""

from __future__ import annotations

import math
import operator
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.optimize import Bounds, OptimizeResult

from ..errors import ParameterError, check_choice

__all__ = ["GreyWolfSolver", "minimize"]

#: Default emphasis ``(alpha_F, beta_F, delta_F)`` per method (a lookup table, not parsing).
METHODS: dict[str, tuple[float, float, float]] = {
    "egwo": (1.1, 1.0, 0.9),
    "gwo": (1.0, 1.0, 1.0),
}

STATE_FORMAT = "armsmc.optimize.GreyWolfSolver"
STATE_VERSION = 1

#: Bit generators a saved state may name; restored through this table only.
_BIT_GENERATORS: dict[str, type[np.random.BitGenerator]] = {
    "PCG64": np.random.PCG64,
    "PCG64DXSM": np.random.PCG64DXSM,
    "MT19937": np.random.MT19937,
    "Philox": np.random.Philox,
    "SFC64": np.random.SFC64,
}

_MESSAGES = {
    0: "maximum number of iterations reached",
    1: "stopped by the user callback",
    2: "maximum number of iterations reached without a finite objective value",
    3: "in progress",
}

BoundsLike = Bounds | Sequence[Sequence[float]] | np.ndarray
SeedLike = None | int | np.random.Generator


# --------------------------------------------------------------------------- validation


def _as_int(name: str, value: object, minimum: int, why: str = "") -> int:
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be an integer >= {minimum}{why}; got {value!r}")
    try:
        v = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ParameterError(
            f"{name} must be an integer >= {minimum}{why}; got {value!r}"
        ) from None
    if v < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}{why}; got {v}")
    return v


def _check_bounds(bounds: object) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(lo, hi)`` as float arrays of shape ``(n_dim,)``."""
    allowed = "a sequence of (lo, hi) pairs (shape (n_dim, 2)) or a scipy.optimize.Bounds"
    if isinstance(bounds, Bounds):
        try:
            lo, hi = np.broadcast_arrays(
                np.asarray(bounds.lb, dtype=float), np.asarray(bounds.ub, dtype=float)
            )
        except ValueError as exc:
            raise ParameterError(
                f"bounds must be {allowed}; got a Bounds whose lb and ub do not match: {exc}"
            ) from None
        if lo.ndim != 1 or lo.size == 0:
            raise ParameterError(
                f"bounds must be {allowed}; got a Bounds with lb/ub of shape {lo.shape} "
                "(give one-dimensional arrays: scalars do not fix the number of dimensions)"
            )
        lo, hi = lo.copy(), hi.copy()
    else:
        if isinstance(bounds, (str, bytes)) or bounds is None:
            raise ParameterError(f"bounds must be {allowed}; got {bounds!r}")
        try:
            arr = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"bounds must be {allowed}; got {bounds!r}") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
            raise ParameterError(f"bounds must be {allowed}; got an array of shape {arr.shape}")
        lo, hi = arr[:, 0].copy(), arr[:, 1].copy()
    for j, (lo_j, hi_j) in enumerate(zip(lo.tolist(), hi.tolist(), strict=True)):
        if not (math.isfinite(lo_j) and math.isfinite(hi_j)):
            raise ParameterError(
                f"bounds must be finite; got ({lo_j!r}, {hi_j!r}) for dimension {j}"
            )
        if not lo_j < hi_j:
            raise ParameterError(
                f"bounds must have lo < hi in every dimension; got ({lo_j!r}, {hi_j!r}) "
                f"for dimension {j}"
            )
    return lo, hi


def _check_emphasis(method: str, emphasis: object) -> tuple[float, float, float]:
    if emphasis is None:
        return METHODS[method]
    try:
        arr = np.asarray(emphasis, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ParameterError(
            f"emphasis must be three finite numbers (alpha_F, beta_F, delta_F); got {emphasis!r}"
        )
    value = (float(arr[0]), float(arr[1]), float(arr[2]))
    if method == "gwo" and value != METHODS["gwo"]:
        raise ParameterError(
            "emphasis must be (1, 1, 1) or None with method='gwo' (use method='egwo' for "
            f"other weights); got {emphasis!r}"
        )
    total = value[0] + value[1] + value[2]
    if abs(total - 3.0) > 1e-9:
        warnings.warn(
            f"emphasis {value} sums to {total:g}, not 3: the position update is then not an "
            "affine combination of the three leader moves and pulls the wolves towards "
            "(sum < 3) or away from (sum > 3) the coordinate origin",
            stacklevel=3,
        )
    return value


def _make_rng(seed: object) -> tuple[np.random.Generator, int | None]:
    """Return the generator and the integer seed to record (None if there is none)."""
    if seed is None:
        return np.random.default_rng(), None
    if isinstance(seed, np.random.Generator):
        if type(seed.bit_generator).__name__ not in _BIT_GENERATORS:
            raise ParameterError(
                f"seed must use one of the bit generators {', '.join(_BIT_GENERATORS)}; "
                f"got a Generator({type(seed.bit_generator).__name__})"
            )
        return seed, None
    if isinstance(seed, bool):
        raise ParameterError(f"seed must be None, an int >= 0 or a Generator; got {seed!r}")
    try:
        s = operator.index(seed)  # type: ignore[arg-type]
    except TypeError:
        raise ParameterError(
            f"seed must be None, an int >= 0 or a numpy.random.Generator; got {seed!r}"
        ) from None
    if s < 0:
        raise ParameterError(f"seed must be None, an int >= 0 or a Generator; got {s}")
    return np.random.default_rng(s), s


# --------------------------------------------------------------------------- JSON helpers


def _to_json(obj: Any) -> Any:
    """Convert numpy containers and scalars to plain Python (ints stay exact ints)."""
    if isinstance(obj, Mapping):
        return {str(k): _to_json(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _to_json(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [_to_json(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def _from_json_like(value: Any, template: Any) -> Any:
    """Give ``value`` (from JSON) the array types of ``template`` (a fresh generator state)."""
    if isinstance(template, Mapping):
        if not isinstance(value, Mapping):
            raise TypeError("expected a mapping")
        return {k: _from_json_like(value[k], template[k]) for k in template}
    if isinstance(template, np.ndarray):
        arr = np.asarray(value, dtype=template.dtype)
        if arr.shape != template.shape:
            raise ValueError(f"expected shape {template.shape}, got {arr.shape}")
        return arr
    return value


def _scores_to_json(values: np.ndarray) -> list[float | None]:
    """Finite floats as floats, +inf as None: the state is then strict JSON."""
    return [float(v) if math.isfinite(v) else None for v in values.tolist()]


def _scores_from_json(values: Sequence[float | None]) -> np.ndarray:
    return np.array([np.inf if v is None else float(v) for v in values], dtype=float)


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return _to_json(rng.bit_generator.state)


def _rng_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    name = state.get("bit_generator") if isinstance(state, Mapping) else None
    if name not in _BIT_GENERATORS:
        raise ParameterError(
            f"state['rng'] must name one of the bit generators {', '.join(_BIT_GENERATORS)}; "
            f"got {name!r}"
        )
    bg = _BIT_GENERATORS[name]()
    try:
        bg.state = _from_json_like(state, bg.state)
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"state['rng'] is not a valid {name} state: {exc}") from None
    return np.random.Generator(bg)


# --------------------------------------------------------------------------- the solver


def evaluate_population(fun, X: np.ndarray, batch: bool) -> np.ndarray:
    """``fun`` at the rows of ``X`` (one call with ``batch``, else one per row), checked
    to be one real number per row; non-finite values replaced by ``+inf``. The one
    population evaluation of GWO/EGWO and of the peers (:mod:`armsmc.tuning.peers`)."""
    n = X.shape[0]
    if batch:
        raw = fun(X.copy())
        try:
            f = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"fun (batch=True) must return {n} real numbers; got {raw!r:.80}"
            ) from None
        if f.shape != (n,):
            raise ParameterError(
                f"fun (batch=True) must return an array of shape ({n},), one value per "
                f"row of its ({n}, {X.shape[1]}) argument; got shape {f.shape}"
            )
    else:
        f = np.empty(n)
        for i in range(n):
            raw = fun(X[i].copy())
            try:
                v = np.asarray(raw, dtype=float)
            except (TypeError, ValueError):
                v = None
            if v is None or v.size != 1:
                shape = "" if v is None else f" of shape {v.shape}"
                raise ParameterError(
                    "fun (batch=False) must return one real number for a point of shape "
                    f"({X.shape[1]},); got {raw!r:.80}{shape} (use batch=True if fun "
                    "evaluates a whole population)"
                )
            f[i] = v.reshape(())
    return np.where(np.isfinite(f), f, np.inf)


class GreyWolfSolver:
    """Grey wolf optimizer (GWO / EGWO) that advances one iteration per :meth:`step`.

    Creating the solver draws the initial population and evaluates it (``n_agents``
    evaluations, no iteration). Most users want :func:`minimize`, which wraps this class.

    Parameters
    ----------
    fun : callable
        Objective to minimise. With ``batch=False``, ``fun(x) -> float`` for ``x`` of shape
        ``(n_dim,)``; with ``batch=True``, ``fun(X) -> array (n_agents,)`` for ``X`` of shape
        ``(n_agents, n_dim)``. ``fun`` receives a copy and may keep or modify it.
    bounds : sequence of (lo, hi) pairs or scipy.optimize.Bounds
        Finite box with ``lo < hi`` in every dimension. Every evaluated point lies inside.
    method : {"egwo", "gwo"}, default "egwo"
        ``"gwo"`` is Mirjalili's GWO; ``"egwo"`` the paper's extended GWO.
    n_agents : int, default 20
        Number of wolves, at least 3 (alpha, beta and delta).
    max_iter : int, default 100
        Number of iterations, at least 1; also sets the schedule ``a = 2 - l (2 / max_iter)``.
    seed : None, int or numpy.random.Generator, optional
        Source of randomness (a Generator is used, and advanced, in place).
    emphasis : (float, float, float), optional
        ``(alpha_F, beta_F, delta_F)``. Default ``(1.1, 1.0, 0.9)`` for EGWO and
        ``(1, 1, 1)`` for GWO, which accepts nothing else.
    batch : bool, default False
        Whether ``fun`` evaluates a whole population per call.

    Notes
    -----
    With the paper's emphasis ``(1.1, 1.0, 0.9)`` the weights sum to 3, so
    ``X(t+1) = (1.1 X1 + 1.0 X2 + 0.9 X3) / 3`` is still an affine combination (a weighted
    mean, weights summing to 1) of the three leader moves: EGWO only biases the wolves
    towards alpha. Weights that do not sum to 3 trigger a warning.

    See the module docstring for the exact order of the random draws, the tie rule for the
    leaders and the treatment of non-finite objective values.

    Examples
    --------
    >>> import numpy as np
    >>> solver = GreyWolfSolver(lambda x: float(np.sum(x**2)), [(-5, 5)] * 3,
    ...                         method="gwo", max_iter=50, seed=1)
    >>> while not solver.finished:
    ...     _ = solver.step()
    >>> state = solver.get_state()        # plain dict: json.dumps(state) works
    >>> bool(solver.result().fun < 1e-6), state["nit"]
    (True, 50)
    """

    def __init__(
        self,
        fun: Callable[..., Any],
        bounds: BoundsLike,
        *,
        method: str = "egwo",
        n_agents: int = 20,
        max_iter: int = 100,
        seed: SeedLike = None,
        emphasis: Sequence[float] | None = None,
        batch: bool = False,
    ) -> None:
        self._setup(fun, bounds, method, n_agents, max_iter, emphasis, batch)
        self._rng, self._seed = _make_rng(seed)
        n, d = self.n_agents, self.n_dim
        # Uniform in the box; clipped because lo + u (hi - lo) may round onto (or past) hi.
        u = self._rng.random((n, d))
        self._population = np.clip(self._lo + u * self._span, self._lo, self._hi)
        self._fitness = self._evaluate(self._population)
        self._nfev = n
        self._nit = 0
        self._history: list[float] = []
        # Initial leaders: the three best initial wolves, ties (including +inf) by index.
        order = np.argsort(self._fitness, kind="stable")[:3]
        self._leaders = self._population[order].copy()
        self._leader_scores = self._fitness[order].copy()

    def _setup(
        self,
        fun: Callable[..., Any],
        bounds: BoundsLike,
        method: str,
        n_agents: int,
        max_iter: int,
        emphasis: Sequence[float] | None,
        batch: bool,
    ) -> None:
        if not callable(fun):
            raise TypeError(f"fun must be callable; got {fun!r}")
        self.fun = fun
        self._lo, self._hi = _check_bounds(bounds)
        self._span = self._hi - self._lo
        self.method = check_choice("method", method, METHODS)
        self.n_agents = _as_int("n_agents", n_agents, 3, " (one each for alpha, beta and delta)")
        self.max_iter = _as_int("max_iter", max_iter, 1)
        self.emphasis = _check_emphasis(self.method, emphasis)
        if not isinstance(batch, (bool, np.bool_)):
            raise ParameterError(f"batch must be True or False; got {batch!r}")
        self.batch = bool(batch)

    # ------------------------------------------------------------------ properties

    @property
    def n_dim(self) -> int:
        """Number of dimensions of the search space."""
        return int(self._lo.size)

    @property
    def bounds(self) -> np.ndarray:
        """The box as an ``(n_dim, 2)`` array of ``(lo, hi)`` rows (a copy)."""
        return np.column_stack([self._lo, self._hi])

    @property
    def nit(self) -> int:
        """Iterations completed."""
        return self._nit

    @property
    def nfev(self) -> int:
        """Objective evaluations so far (rows of the population, not calls of ``fun``)."""
        return self._nfev

    @property
    def finished(self) -> bool:
        """Whether all ``max_iter`` iterations have been done."""
        return self._nit >= self.max_iter

    @property
    def x(self) -> np.ndarray:
        """Best point found so far (alpha), a copy."""
        return self._leaders[0].copy()

    @property
    def fun_value(self) -> float:
        """Objective value of :attr:`x` (``inf`` if nothing finite has been found)."""
        return float(self._leader_scores[0])

    @property
    def leaders(self) -> np.ndarray:
        """Positions of alpha, beta and delta, shape ``(3, n_dim)`` (a copy)."""
        return self._leaders.copy()

    @property
    def leader_scores(self) -> np.ndarray:
        """Scores of alpha, beta and delta, shape ``(3,)`` (a copy)."""
        return self._leader_scores.copy()

    # ------------------------------------------------------------------ the algorithm

    def _evaluate(self, X: np.ndarray) -> np.ndarray:
        """Objective values of the rows of ``X``, non-finite ones replaced by ``+inf``."""
        return evaluate_population(self.fun, X, self.batch)

    def _update_leaders(self, X: np.ndarray, f: np.ndarray) -> None:
        # Current leaders first, then the new points in index order; a stable sort keeps the
        # earlier point ahead on ties -- the same as inserting the new points one by one.
        scores = np.concatenate([self._leader_scores, f])
        order = np.argsort(scores, kind="stable")[:3]
        points = np.concatenate([self._leaders, X])
        self._leaders = points[order].copy()
        self._leader_scores = scores[order].copy()

    def _move(self) -> np.ndarray:
        """New, clipped positions for iteration ``self._nit`` (draws the random numbers)."""
        a = 2.0 - self._nit * (2.0 / self.max_iter)
        X = self._population
        # r[i, j, k, 0] = r1 and r[i, j, k, 1] = r2 for wolf i, dimension j, leader k.
        r = self._rng.random((self.n_agents, self.n_dim, 3, 2))
        A = 2.0 * a * r[..., 0] - a  # (n_agents, n_dim, 3)
        C = 2.0 * r[..., 1]
        L = self._leaders.T[np.newaxis]  # (1, n_dim, 3)
        D = np.abs(C * L - X[..., np.newaxis])
        Xk = L - A * D
        wa, wb, wd = self.emphasis
        new = (wa * Xk[..., 0] + wb * Xk[..., 1] + wd * Xk[..., 2]) / 3.0
        return np.clip(new, self._lo, self._hi)

    def step(self) -> OptimizeResult:
        """Do one iteration: move, clip, evaluate the population, update the leaders.

        Returns
        -------
        OptimizeResult
            The intermediate result (see :meth:`result`), ``message="in progress"``.

        Raises
        ------
        RuntimeError
            If all ``max_iter`` iterations are done already.

        Notes
        -----
        If ``fun`` raises, the exception propagates and the solver is left as it was before
        the call (the random generator included), so :meth:`get_state` still resumes exactly.
        """
        if self.finished:
            raise RuntimeError(f"the run is finished: all max_iter={self.max_iter} iterations done")
        rng_state = self._rng.bit_generator.state
        try:
            X = self._move()
            f = self._evaluate(X)
        except BaseException:
            # Leave the solver as it was, so that get_state() still resumes exactly.
            self._rng.bit_generator.state = rng_state
            raise
        self._population, self._fitness = X, f
        self._nfev += self.n_agents
        self._update_leaders(X, f)
        self._nit += 1
        self._history.append(float(self._leader_scores[0]))
        return self._result(status=3)

    def solve(
        self,
        callback: Callable[[OptimizeResult], Any] | None = None,
        checkpoint: Callable[[dict[str, Any]], Any] | None = None,
    ) -> OptimizeResult:
        """Run the remaining iterations and return the result.

        Parameters
        ----------
        callback : callable, optional
            ``callback(intermediate_result)`` after every iteration; returning a true value or
            raising ``StopIteration`` stops the run (``status = 1``).
        checkpoint : callable, optional
            ``checkpoint(state)`` with :meth:`get_state` after every iteration, before
            ``callback``; resuming from the last state continues the run exactly.
        """
        status = None
        while not self.finished:
            intermediate = self.step()
            if checkpoint is not None:
                checkpoint(self.get_state())
            if callback is not None:
                try:
                    stop = bool(callback(intermediate))
                except StopIteration:
                    stop = True
                if stop:
                    status = 1
                    break
        if status is None:
            status = 0 if math.isfinite(self.fun_value) else 2
        return self._result(status=status)

    def _result(self, status: int) -> OptimizeResult:
        return OptimizeResult(
            x=self.x,
            fun=self.fun_value,
            nit=self._nit,
            nfev=self._nfev,
            success=status == 0,
            status=status,
            message=_MESSAGES[status],
            history=np.array(self._history, dtype=float),
            population=self._population.copy(),
            fitness=self._fitness.copy(),
        )

    def result(self) -> OptimizeResult:
        """The result so far, with the schema documented in :func:`minimize`."""
        if not self.finished:
            return self._result(status=3)
        return self._result(status=0 if math.isfinite(self.fun_value) else 2)

    # ------------------------------------------------------------------ checkpointing

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue the run, as a plain JSON-serialisable dict.

        Floats are Python floats (``json`` writes them with ``repr``, which round-trips
        exactly), ``+inf`` scores are ``None`` (so ``json.dumps(state, allow_nan=False)``
        works), and the bit-generator state holds exact Python ints.
        """
        return {
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "method": self.method,
            "emphasis": list(self.emphasis),
            "bounds": self.bounds.tolist(),
            "n_agents": self.n_agents,
            "max_iter": self.max_iter,
            "seed": self._seed,
            "nit": self._nit,
            "nfev": self._nfev,
            "population": self._population.tolist(),
            "fitness": _scores_to_json(self._fitness),
            "leaders": self._leaders.tolist(),
            "leader_scores": _scores_to_json(self._leader_scores),
            "history": _scores_to_json(np.array(self._history, dtype=float)),
            "rng": _rng_state(self._rng),
        }

    @classmethod
    def from_state(
        cls, fun: Callable[..., Any], state: Mapping[str, Any], *, batch: bool = False
    ) -> GreyWolfSolver:
        """Rebuild a solver from :meth:`get_state` output (possibly through JSON).

        No function is evaluated; the next :meth:`step` continues exactly where the saved run
        stopped.

        Raises
        ------
        ParameterError
            If ``state`` is not a state written by :meth:`get_state`.
        """
        if not isinstance(state, Mapping) or state.get("format") != STATE_FORMAT:
            raise ParameterError(
                f"state must be a dict from GreyWolfSolver.get_state() (format {STATE_FORMAT!r})"
                f"; got {type(state).__name__}"
                + (f" with format {state.get('format')!r}" if isinstance(state, Mapping) else "")
            )
        if state.get("version") != STATE_VERSION:
            raise ParameterError(
                f"state['version'] must be {STATE_VERSION}; got {state.get('version')!r}"
            )
        self = cls.__new__(cls)
        try:
            with warnings.catch_warnings():  # an odd emphasis was reported when the run began
                warnings.simplefilter("ignore")
                self._setup(
                    fun,
                    state["bounds"],
                    state["method"],
                    state["n_agents"],
                    state["max_iter"],
                    state["emphasis"],
                    batch,
                )
            n, d = self.n_agents, self.n_dim
            self._seed = state["seed"]
            if self._seed is not None:
                self._seed = _as_int("state['seed']", self._seed, 0)
            self._nit = _as_int("state['nit']", state["nit"], 0)
            self._nfev = _as_int("state['nfev']", state["nfev"], n)
            self._population = np.array(state["population"], dtype=float)
            self._fitness = _scores_from_json(state["fitness"])
            self._leaders = np.array(state["leaders"], dtype=float)
            self._leader_scores = _scores_from_json(state["leader_scores"])
            self._history = _scores_from_json(state["history"]).tolist()
            rng_state = state["rng"]
        except KeyError as exc:
            raise ParameterError(f"state is missing the entry {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise ParameterError(f"state holds invalid settings: {exc}") from None
            raise ParameterError(f"state holds a malformed entry: {exc}") from None
        shapes = {
            "population": (self._population.shape, (n, d)),
            "fitness": (self._fitness.shape, (n,)),
            "leaders": (self._leaders.shape, (3, d)),
            "leader_scores": (self._leader_scores.shape, (3,)),
        }
        for key, (got, want) in shapes.items():
            if got != want:
                raise ParameterError(f"state[{key!r}] must have shape {want}; got {got}")
        if len(self._history) != self._nit or self._nit > self.max_iter:
            raise ParameterError(
                f"state is inconsistent: nit={self._nit}, max_iter={self.max_iter}, "
                f"{len(self._history)} history entries"
            )
        self._rng = _rng_from_state(rng_state)
        return self


# --------------------------------------------------------------------------- entry point


def _check_resume(solver: GreyWolfSolver, given: dict[str, Any]) -> None:
    """Refuse arguments that contradict the state being resumed, naming the argument."""
    lo, hi = _check_bounds(given["bounds"])
    method = check_choice("method", given["method"], METHODS)
    wanted = {
        "bounds": np.column_stack([lo, hi]).tolist(),
        "method": method,
        "n_agents": _as_int("n_agents", given["n_agents"], 3),
        "max_iter": _as_int("max_iter", given["max_iter"], 1),
        "emphasis": _check_emphasis(method, given["emphasis"]),
    }
    saved = {
        "bounds": solver.bounds.tolist(),
        "method": solver.method,
        "n_agents": solver.n_agents,
        "max_iter": solver.max_iter,
        "emphasis": solver.emphasis,
    }
    for name, value in wanted.items():
        if value != saved[name]:
            raise ParameterError(
                f"{name} must match the state being resumed, which has {saved[name]!r}; "
                f"got {value!r}"
            )
    seed = given["seed"]
    if seed is not None:
        _make_rng(seed)  # validates it
        if isinstance(seed, np.random.Generator) or solver._seed is None or seed != solver._seed:
            raise ParameterError(
                "seed must be None or the integer seed of the state being resumed "
                f"({solver._seed!r}); the random generator is restored from the state; "
                f"got {seed!r}"
            )


def minimize(
    fun: Callable[..., Any],
    bounds: BoundsLike,
    method: str = "egwo",
    n_agents: int = 20,
    max_iter: int = 100,
    seed: SeedLike = None,
    emphasis: Sequence[float] | None = None,
    batch: bool = False,
    callback: Callable[[OptimizeResult], Any] | None = None,
    state: Mapping[str, Any] | None = None,
    checkpoint: Callable[[dict[str, Any]], Any] | None = None,
) -> OptimizeResult:
    """Minimise ``fun`` over a box with the grey wolf optimizer (GWO) or its extension (EGWO).

    Parameters
    ----------
    fun : callable
        With ``batch=False``: ``fun(x) -> float``, ``x`` of shape ``(n_dim,)``. With
        ``batch=True``: ``fun(X) -> array of shape (n_agents,)``, ``X`` of shape
        ``(n_agents, n_dim)`` (the whole population in one call). Non-finite values (nan,
        inf) are allowed and rank last.
    bounds : sequence of (lo, hi) pairs or scipy.optimize.Bounds
        Finite box, ``lo < hi`` in every dimension; no point outside it is ever evaluated.
    method : {"egwo", "gwo"}, default "egwo"
        The paper's extended GWO, or Mirjalili et al.'s GWO.
    n_agents : int, default 20
        Number of wolves (>= 3). The paper uses 20.
    max_iter : int, default 100
        Number of iterations (>= 1). The paper uses 100.
    seed : None, int or numpy.random.Generator, optional
        Seed or generator; the same seed gives the same result.
    emphasis : (float, float, float), optional
        ``(alpha_F, beta_F, delta_F)``; default ``(1.1, 1.0, 0.9)`` for EGWO, ``(1, 1, 1)``
        for GWO (the only value GWO accepts).
    batch : bool, default False
        Whether ``fun`` takes the whole population at once.
    callback : callable, optional
        ``callback(intermediate_result)`` after every iteration, with an ``OptimizeResult``
        holding ``x, fun, nit, nfev, history, population, fitness``. Returning a true value
        or raising ``StopIteration`` stops the run.
    state : dict, optional
        A dict from :meth:`GreyWolfSolver.get_state` (or the ``checkpoint`` hook), possibly
        through JSON: continue that run instead of starting a new one. The settings come
        from the state and the arguments must agree with them (``bounds``, ``method``,
        ``n_agents``, ``max_iter``, ``emphasis``; ``seed`` may be None or the state's integer
        seed). The continued run gives exactly the
        result of an uninterrupted one.
    checkpoint : callable, optional
        ``checkpoint(state_dict)`` after every iteration (before ``callback``) with the
        JSON-serialisable state; writing it to disk is the caller's job.

    Returns
    -------
    OptimizeResult
        ``x`` (best point, alpha), ``fun`` (its value, ``inf`` if nothing finite was
        found), ``nit`` (iterations done), ``nfev`` (evaluations: ``n_agents * (nit + 1)``),
        ``success`` (all iterations done and ``fun`` finite), ``status`` (0 done, 1 stopped
        by the callback, 2 done without a finite value), ``message``, ``history`` (alpha's
        score after each iteration, shape ``(nit,)``), ``population`` and ``fitness`` (the
        last evaluated population and its values, non-finite ones as ``inf``).

    Raises
    ------
    armsmc.errors.ParameterError
        A ``ValueError`` naming the argument, for bad bounds, ``n_agents < 3``,
        ``max_iter < 1``, an unknown method, a bad emphasis or seed, a malformed state, or an
        objective that returns the wrong shape.

    See Also
    --------
    GreyWolfSolver : the solver object, for stepping and checkpointing by hand.

    Notes
    -----
    Algorithm, random-number order, tie rule and the treatment of non-finite values are
    documented in :mod:`armsmc.tuning.optimize`. With the paper's emphasis ``(1.1, 1.0, 0.9)`` the
    weights sum to 3, so the update ``(alpha_F X1 + beta_F X2 + delta_F X3) / 3`` is still an
    affine combination (weights 1.1/3 + 1/3 + 0.9/3 = 1): EGWO only biases towards alpha.

    References
    ----------
    S. Mirjalili, S. M. Mirjalili, A. Lewis, "Grey Wolf Optimizer", Advances in Engineering
    Software 69 (2014) 46-61.

    Examples
    --------
    >>> import numpy as np
    >>> from armsmc.tuning.optimize import minimize
    >>> def sphere(X):
    ...     return np.sum(X**2, axis=1)
    >>> res = minimize(sphere, [(-100, 100)] * 5, method="gwo", n_agents=20,
    ...                max_iter=200, seed=0, batch=True)
    >>> bool(res.fun < 1e-12), res.nit, res.nfev, res.history.shape
    (True, 200, 4020, (200,))
    """
    if state is None:
        solver = GreyWolfSolver(
            fun,
            bounds,
            method=method,
            n_agents=n_agents,
            max_iter=max_iter,
            seed=seed,
            emphasis=emphasis,
            batch=batch,
        )
    else:
        solver = GreyWolfSolver.from_state(fun, state, batch=batch)
        _check_resume(
            solver,
            {
                "bounds": bounds,
                "method": method,
                "n_agents": n_agents,
                "max_iter": max_iter,
                "emphasis": emphasis,
                "seed": seed,
            },
        )
    return solver.solve(callback=callback, checkpoint=checkpoint)
