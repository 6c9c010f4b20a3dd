"""Local polish on the exact gradient, and the hybrid tuner built on it.

:func:`polish` runs bounded L-BFGS-B (``scipy.optimize.minimize``) on ``J`` and its exact
gradient (:func:`armsmc.sim.simulate.rollout_grad`), in box-scaled coordinates ``u ∈ [0, 1]``
(the gains span four orders of magnitude), under a budget counted in *rollout
equivalents*: a rollout costs 1, a gradient evaluation (which returns ``J`` too) costs
:data:`GRAD_COST`. The budget is a hard cap: the evaluation that would exceed it is not
made, and the best point so far is returned.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import OptimizeResult
from scipy.optimize import minimize as sp_minimize

#: Cost of one gradient evaluation (with its J) in rollouts, measured by ``armsmc bench``
#: on the paper scenario (forward sensitivities of the 7 gains through 10,000 RK4 steps
#: against one plain rollout, same machine, in turn).
GRAD_COST = 6.0


class _Spent(Exception):
    """The budget does not allow another evaluation."""


def polish(
    fun_grad: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: Sequence[float],
    bounds: Sequence[tuple[float, float]],
    *,
    budget: float,
    cost: float = GRAD_COST,
    maxiter: int = 200,
) -> OptimizeResult:
    """Bounded L-BFGS-B from ``x0`` on ``fun_grad(x) -> (J, dJ/dx)`` within ``budget``.

    Parameters
    ----------
    fun_grad : callable
        ``J`` and its gradient at a point (``inf``/NaN for a diverged rollout: the point is
        rejected and L-BFGS-B backs off).
    x0 : array_like
        Start, inside ``bounds``.
    bounds : sequence of (lo, hi)
    budget : float
        Rollout equivalents available; each evaluation costs ``cost``.

    Returns
    -------
    OptimizeResult
        ``x, fun`` (the best point evaluated, never worse than ``x0``'s value), ``nfev``
        (gradient evaluations), ``cost`` (rollout equivalents spent), ``history`` (best J
        after each evaluation), ``message``.
    """
    lo = np.array([b[0] for b in bounds], float)
    hi = np.array([b[1] for b in bounds], float)
    width = hi - lo
    best = {"x": np.clip(np.asarray(x0, float), lo, hi), "fun": math.inf}
    hist: list[float] = []
    spent = [0.0]

    def f(u: np.ndarray) -> tuple[float, np.ndarray]:
        if spent[0] + cost > budget + 1e-9:
            raise _Spent
        spent[0] += cost
        x = lo + np.clip(u, 0.0, 1.0) * width
        J, g = fun_grad(x)
        if J < best["fun"]:
            best.update(x=x.copy(), fun=float(J))
        hist.append(best["fun"])
        if not (math.isfinite(J) and np.all(np.isfinite(g))):
            return 1e300, np.zeros_like(u)  # reject: L-BFGS-B's line search backs off
        return float(J), np.asarray(g, float) * width

    u0 = (best["x"] - lo) / width
    message = "budget spent"
    try:
        r = sp_minimize(f, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(lo),
                        options={"maxiter": maxiter, "ftol": 1e-12, "gtol": 1e-10})  # fmt: skip
        message = str(r.message)
    except _Spent:
        pass
    return OptimizeResult(
        x=best["x"], fun=best["fun"], nfev=len(hist), cost=spent[0], history=hist,
        message=message, success=math.isfinite(best["fun"]),
    )  # fmt: skip
