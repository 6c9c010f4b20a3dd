"""Statistics of a tuner comparison: success rate, quartiles, rollouts to target, rank tests.

:func:`compare_tuners` takes, for every tuner, one run per seed (the same seeds for every
tuner: the runs are paired by seed) and returns a plain, strict-JSON dict (``json.dumps(...,
allow_nan=False)`` works):

* **success rate**: the fraction of runs whose ``J`` is within a relative tolerance ``rtol``
  (default ``1e-3``, i.e. 0.1 %) of the best ``J`` any run found (or of ``best`` if given):
  ``J <= J* + rtol |J*|``;
* **median and quartiles** of ``J`` (linear interpolation, numpy's default; an interpolation
  that involves a diverged run is ``inf``);
* **rollouts to reach the target**: the first ``nfev_history[k]`` with
  ``history[k] <= target`` (``None`` if the run never got there, or has no history);
* **Friedman test** (``scipy.stats.friedmanchisquare``) over the tuners, blocked by seed;
  it needs at least three tuners; if every seed ties every tuner it is not defined and is
  reported as ``p = 1`` with a note;
* **pairwise Wilcoxon signed-rank tests** (``scipy.stats.wilcoxon``, two-sided, paired by
  seed, ``zero_method="wilcox"``: tied seeds are dropped), their p-values corrected by Holm's
  step-down method (:func:`holm`). When every paired difference is zero the test is not
  defined (scipy raises or returns nan, depending on the version): the pair is reported
  with ``p = 1`` and a note saying so -- there is no evidence of a difference.

Diverged runs (``J`` non-finite) rank last: for the rank tests every non-finite ``J`` is
replaced by one value above every finite ``J`` of the comparison, far enough that its
difference to any finite ``J`` is larger than any difference between two finite ones; two
diverged runs tie. In the returned dict an infinite value is written as ``None`` (``n_diverged``
says how many runs diverged).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError

__all__ = ["compare_tuners", "holm", "quantile", "rollouts_to_reach"]

RTOL = 1e-3
ALPHA = 0.05

NOTE_ALL_TIED = (
    "every paired difference is zero: the signed-rank test is not defined; reported as p = 1 "
    "(no evidence of a difference)"
)
NOTE_FRIEDMAN_TIED = (
    "every seed gives every tuner the same rank: the Friedman statistic is not defined; "
    "reported as p = 1 (no evidence of a difference)"
)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given.

    With the ``m`` p-values sorted ascending, ``p_(1) <= ... <= p_(m)``, the adjusted value of
    ``p_(i)`` is ``max_{j <= i} min(1, (m - j + 1) p_(j))``; rejecting where the adjusted value
    is below ``alpha`` controls the family-wise error rate at ``alpha``. Ties keep their order.
    """
    p = [float(v) for v in pvalues]
    for v in p:
        if not (0.0 <= v <= 1.0):
            raise ParameterError(f"p-values must be in [0, 1]; got {v!r}")
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def quantile(values: Sequence[float], q: float) -> float:
    """Quantile with linear interpolation; ``inf`` where it involves a non-finite value."""
    v = sorted(float(x) if math.isfinite(float(x)) else math.inf for x in values)
    if not v:
        return math.nan
    h = (len(v) - 1) * q
    lo = math.floor(h)
    frac = h - lo
    if frac == 0.0:
        return v[lo]
    a, b = v[lo], v[lo + 1]
    if not math.isfinite(b):
        return math.inf
    return a + (b - a) * frac


def rollouts_to_reach(
    history: Sequence[float] | None, nfev_history: Sequence[int] | None, target: float
) -> int | None:
    """The first ``nfev_history[k]`` with ``history[k] <= target``; ``None`` if none."""
    if history is None or nfev_history is None:
        return None
    if len(history) != len(nfev_history):
        raise ParameterError(
            f"history and nfev_history must have the same length; got {len(history)} and "
            f"{len(nfev_history)}"
        )
    for f, n in zip(history, nfev_history, strict=True):
        if f is not None and math.isfinite(float(f)) and float(f) <= target:
            return int(n)
    return None


# --------------------------------------------------------------------------- helpers


def _j(run: Any) -> float:
    if isinstance(run, Mapping):
        for key in ("J", "fun"):
            if key in run:
                value = run[key]
                break
        else:
            raise ParameterError("a run must be a number or a mapping with 'J' or 'fun'")
    else:
        value = run
    value = math.inf if value is None else float(value)
    return value if math.isfinite(value) else math.inf


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _by_seed(runs: Any, name: str) -> dict[str, Any]:
    if isinstance(runs, Mapping):
        return {str(k): v for k, v in runs.items()}
    if isinstance(runs, (str, bytes)) or not isinstance(runs, Sequence):
        raise ParameterError(f"the runs of tuner {name!r} must be a mapping seed -> run or a list")
    return {str(i): v for i, v in enumerate(runs)}


def _ranked_matrix(J: np.ndarray) -> np.ndarray:
    """``J`` with every non-finite value replaced by one value that ranks last (see module)."""
    finite = J[np.isfinite(J)]
    if finite.size == 0:
        return np.zeros_like(J)
    lo, hi = float(finite.min()), float(finite.max())
    sentinel = hi + (hi - lo) + 1.0
    return np.where(np.isfinite(J), J, sentinel)


def _friedman(M: np.ndarray, names: list[str]) -> dict[str, Any]:
    from scipy import stats

    k, n = M.shape
    out: dict[str, Any] = {
        "test": "friedman (scipy.stats.friedmanchisquare), blocked by seed",
        "k": k,
        "n_seeds": n,
    }
    ranks = np.array([stats.rankdata(M[:, j]) for j in range(n)]).T if n else np.zeros((k, 0))
    out["mean_rank"] = {nm: float(ranks[i].mean()) if n else None for i, nm in enumerate(names)}
    if k < 3 or n < 2:
        out.update(statistic=None, p=None, note="needs at least 3 tuners and 2 seeds")
        return out
    if all(np.all(M[:, j] == M[0, j]) for j in range(n)):
        out.update(statistic=None, p=1.0, note=NOTE_FRIEDMAN_TIED)
        return out
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore")
        res = stats.friedmanchisquare(*M)
    stat, p = float(res.statistic), float(res.pvalue)
    if not math.isfinite(p):
        out.update(statistic=None, p=1.0, note=NOTE_FRIEDMAN_TIED)
    else:
        out.update(statistic=stat, p=p)
    return out


def _wilcoxon(a: np.ndarray, b: np.ndarray) -> tuple[float | None, float, str | None]:
    from scipy import stats

    d = a - b
    if np.all(d == 0):
        return None, 1.0, NOTE_ALL_TIED
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore")  # small samples / ties: scipy warns about the method
        res = stats.wilcoxon(a, b, zero_method="wilcox", alternative="two-sided")
    p = float(res.pvalue)
    if not math.isfinite(p):
        return None, 1.0, NOTE_ALL_TIED
    return float(res.statistic), p, None


# --------------------------------------------------------------------------- entry


def compare_tuners(
    runs: Mapping[str, Mapping[Any, Any] | Sequence[Any]],
    *,
    rtol: float = RTOL,
    best: float | None = None,
    alpha: float = ALPHA,
) -> dict[str, Any]:
    """Compare tuners run on the same seeds.

    Parameters
    ----------
    runs : mapping tuner -> (mapping seed -> run, or list of runs indexed by seed)
        A run is a number ``J`` or a mapping with ``"J"`` (or ``"fun"``) and optionally
        ``"history"`` and ``"nfev_history"`` (see :mod:`armsmc.tuning.peers`). Every tuner must have
        the same seeds.
    rtol : float, default 1e-3
        Relative tolerance of a success: ``J <= J* + rtol |J*|``.
    best : float, optional
        ``J*``; default the smallest finite ``J`` of all runs.
    alpha : float, default 0.05
        Level of the tests (after Holm's correction for the pairwise ones).

    Returns
    -------
    dict
        ``rtol, alpha, best, target, seeds, tuners`` (per tuner: ``n, n_diverged, successes,
        success_rate, median, q1, q3, best, worst, rollouts_to_target``), ``friedman`` and
        ``pairwise`` (a list with ``a, b, n, wins_a, wins_b, ties, statistic, p, p_holm,
        significant, better, note``).
    """
    if not isinstance(runs, Mapping) or len(runs) < 2:
        raise ParameterError("runs must map at least two tuner names to their runs")
    if not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and rtol >= 0):
        raise ParameterError(f"rtol must be a finite number >= 0; got {rtol!r}")
    if not (isinstance(alpha, (int, float)) and 0 < alpha < 1):
        raise ParameterError(f"alpha must be in (0, 1); got {alpha!r}")
    names = [str(k) for k in runs]
    by_seed = {nm: _by_seed(r, nm) for nm, r in zip(names, runs.values(), strict=True)}
    seeds = list(by_seed[names[0]])
    for nm in names[1:]:
        if set(by_seed[nm]) != set(seeds):
            raise ParameterError(
                f"every tuner must have the same seeds (runs are paired by seed); "
                f"{nm!r} differs from {names[0]!r}"
            )
    if not seeds:
        raise ParameterError("runs must hold at least one seed per tuner")
    J = np.array([[_j(by_seed[nm][s]) for s in seeds] for nm in names], dtype=float)
    finite = J[np.isfinite(J)]
    if best is None:
        best_j = float(finite.min()) if finite.size else math.inf
    else:
        best_j = float(best)
        if not math.isfinite(best_j):
            raise ParameterError(f"best must be a finite number; got {best!r}")
    target = best_j + rtol * abs(best_j) if math.isfinite(best_j) else -math.inf

    tuners: dict[str, Any] = {}
    for i, nm in enumerate(names):
        row = J[i]
        ok = np.isfinite(row) & (row <= target)
        reach: dict[str, int | None] = {}
        for s in seeds:
            run = by_seed[nm][s]
            if isinstance(run, Mapping):
                reach[s] = rollouts_to_reach(run.get("history"), run.get("nfev_history"), target)
            else:
                reach[s] = None
        reached = [v for v in reach.values() if v is not None]
        tuners[nm] = {
            "n": len(seeds),
            "n_diverged": int(np.sum(~np.isfinite(row))),
            "successes": int(ok.sum()),
            "success_rate": float(ok.mean()),
            "median": _json_float(quantile(row, 0.5)),
            "q1": _json_float(quantile(row, 0.25)),
            "q3": _json_float(quantile(row, 0.75)),
            "best": _json_float(float(row.min())),
            "worst": _json_float(float(row.max())),
            "rollouts_to_target": {
                "n_reached": len(reached),
                "median": _json_float(quantile(reached, 0.5)) if reached else None,
                "q1": _json_float(quantile(reached, 0.25)) if reached else None,
                "q3": _json_float(quantile(reached, 0.75)) if reached else None,
                "per_seed": reach,
            },
        }

    M = _ranked_matrix(J)
    pairwise: list[dict[str, Any]] = []
    for i, j in itertools.combinations(range(len(names)), 2):
        a, b = M[i], M[j]
        stat, p, note = _wilcoxon(a, b)
        wins_a, wins_b = int(np.sum(a < b)), int(np.sum(a > b))
        pairwise.append(
            {
                "a": names[i],
                "b": names[j],
                "n": len(seeds),
                "wins_a": wins_a,
                "wins_b": wins_b,
                "ties": len(seeds) - wins_a - wins_b,
                "statistic": stat,
                "p": p,
                "note": note,
            }
        )
    for entry, adj in zip(pairwise, holm([e["p"] for e in pairwise]), strict=True):
        entry["p_holm"] = adj
        entry["significant"] = bool(adj < alpha)
        better = None
        if entry["significant"] and entry["wins_a"] != entry["wins_b"]:
            better = entry["a"] if entry["wins_a"] > entry["wins_b"] else entry["b"]
        entry["better"] = better

    return {
        "rtol": float(rtol),
        "alpha": float(alpha),
        "best": _json_float(best_j),
        "target": _json_float(target),
        "seeds": seeds,
        "tuners": tuners,
        "friedman": _friedman(M, names),
        "pairwise": pairwise,
        "pairwise_test": "wilcoxon signed-rank (scipy.stats.wilcoxon, two-sided, paired by "
        "seed, zero_method='wilcox'), Holm-corrected",
    }
