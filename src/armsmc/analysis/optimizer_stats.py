"""Statistics of tuning runs: a summary of ``J`` over runs that may diverge
(:func:`describe_J`) and the Wilcoxon rank-sum test of EGWO against GWO (:func:`compare`).

A diverged run counts with ``J = inf``; a statistic that is then undefined is ``nan`` and
named, and a test with nothing finite to rank is "not computed", with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Significance level of the reported tests.
ALPHA = 0.05


def _finite_quantile(a: np.ndarray, q: float, axis: int | None = None) -> np.ndarray:
    """``numpy.quantile`` where an interpolation between two ``inf`` is ``inf``, not nan."""
    with np.errstate(invalid="ignore"):
        out = np.quantile(a, q, axis=axis)
    out = np.asarray(out, dtype=float)
    return np.where(np.isnan(out), np.inf, out)


def describe_J(values: Sequence[float]) -> dict[str, Any]:
    """Best, worst, mean, median and sample standard deviation (``ddof=1``) of ``J``.

    A diverged run counts with ``J = inf`` (so ``worst`` and ``mean`` are then ``inf`` and
    ``std`` undefined); ``n_diverged`` counts them. A statistic that is undefined (``std``
    of one value or of values with a diverged one; everything when no value is given) is
    ``nan`` and named, with the reason, in ``"undefined"`` (present only then).
    """
    a = np.asarray(values, dtype=float).ravel()
    n_div = int(np.sum(~np.isfinite(a)))
    out: dict[str, Any] = {"n": int(a.size), "n_diverged": n_div}
    if a.size == 0:
        out.update(best=math.nan, worst=math.nan, mean=math.nan, median=math.nan, std=math.nan)
        out["undefined"] = {"best, worst, mean, median, std": "no values"}
        return out
    with np.errstate(invalid="ignore"):
        std = float(np.std(a, ddof=1)) if a.size > 1 and n_div == 0 else math.nan
        mean = float(np.mean(a))
    out.update(
        best=float(np.min(a)),
        worst=float(np.max(a)),
        mean=mean,
        median=float(_finite_quantile(a, 0.5)),
        std=std,
    )
    if math.isnan(std):
        out["undefined"] = {
            "std": "one value only"
            if a.size == 1 and n_div == 0
            else ("every run diverged" if n_div == a.size else "a run diverged (J = inf)")
        }
    return out


def _verdict(p: float, med_egwo: float, med_gwo: float, n: int) -> str:
    if not math.isfinite(p):
        return "not computed"
    if p < ALPHA:
        better = "EGWO" if med_egwo < med_gwo else "GWO"
        return (
            f"significant at α = {ALPHA:g}: the two optimizers' J differ (p = {p:.3g}); "
            f"{better} has the lower median J ({_f(med_egwo)} EGWO vs {_f(med_gwo)} GWO)"
        )
    return (
        f"not significant at α = {ALPHA:g} (p = {p:.3g}): these {n} runs per optimizer "
        f"give no evidence that EGWO's J differs from GWO's (medians {_f(med_egwo)} EGWO vs "
        f"{_f(med_gwo)} GWO)"
    )


def compare(egwo: Sequence[float], gwo: Sequence[float], what: str) -> dict[str, Any]:
    """Wilcoxon rank-sum test (``scipy.stats.ranksums``) of EGWO's values against GWO's.

    Two-sided (H0: same distribution; H1: one tends to be larger) for the verdict, and
    one-sided ``alternative="less"`` (H1: EGWO's values tend to be smaller, i.e. EGWO is
    better — the paper's claim). Also, because the two optimizers' runs with the same seed
    start from the same population, the paired signed-rank test (``scipy.stats.wilcoxon``,
    two-sided) when every value is finite and not every pair is tied.

    When no value of either side is finite (every run diverged) or a side is empty, there is
    nothing to rank: the statistic and p-values are ``nan`` and the verdict says why.
    """
    from scipy import stats

    x, y = np.asarray(egwo, dtype=float), np.asarray(gwo, dtype=float)
    if x.size == 0 or y.size == 0 or not (np.isfinite(x).any() or np.isfinite(y).any()):
        why = (
            "no runs"
            if x.size == 0 or y.size == 0
            else "every run of both optimizers diverged (J = ∞)"
        )
        nan = math.nan
        return {
            "what": what,
            "test": "wilcoxon rank-sum (scipy.stats.ranksums)",
            "x": "egwo",
            "y": "gwo",
            "n_egwo": int(x.size),
            "n_gwo": int(y.size),
            "statistic": nan,
            "pvalue_two_sided": nan,
            "pvalue_egwo_less": nan,
            "alpha": ALPHA,
            "significant": False,
            "median_egwo": float(_finite_quantile(x, 0.5)) if x.size else nan,
            "median_gwo": float(_finite_quantile(y, 0.5)) if y.size else nan,
            "verdict": f"not computed: {why}, so there is nothing to rank",
            "paired": {
                "test": "wilcoxon signed-rank (paired by seed)",
                "alternative": "two-sided",
                "statistic": None,
                "pvalue": None,
                "note": f"not computed ({why})",
            },
        }
    two = stats.ranksums(x, y, alternative="two-sided")
    less = stats.ranksums(x, y, alternative="less")
    paired: dict[str, Any] = {
        "test": "wilcoxon signed-rank (paired by seed)",
        "alternative": "two-sided",
    }
    if x.size == y.size and np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.any(x != y):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # small samples: scipy warns about the approximation
            w = stats.wilcoxon(x, y, alternative="two-sided")
        paired.update(statistic=float(w.statistic), pvalue=float(w.pvalue))
    else:
        paired.update(statistic=None, pvalue=None, note="not computed (diverged runs or all ties)")
    med_x, med_y = float(_finite_quantile(x, 0.5)), float(_finite_quantile(y, 0.5))
    return {
        "what": what,
        "test": "wilcoxon rank-sum (scipy.stats.ranksums)",
        "x": "egwo",
        "y": "gwo",
        "n_egwo": int(x.size),
        "n_gwo": int(y.size),
        "statistic": float(two.statistic),
        "pvalue_two_sided": float(two.pvalue),
        "pvalue_egwo_less": float(less.pvalue),
        "alpha": ALPHA,
        "significant": bool(two.pvalue < ALPHA),
        "median_egwo": med_x,
        "median_gwo": med_y,
        "verdict": _verdict(float(two.pvalue), med_x, med_y, min(x.size, y.size)),
        "paired": paired,
    }


def _f(x: Any, digits: int = 5) -> str:
    """A number in a verdict or a progress line: ``armsmc.text.num(x, digits)``,
    written here because computation does not import the reports."""
    if x is None:
        return "—"
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}"
