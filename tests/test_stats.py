"""Tuner-comparison statistics (armsmc.analysis.stats) on synthetic data with a known answer."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from armsmc.analysis.stats import NOTE_ALL_TIED, compare_tuners, holm, quantile, rollouts_to_reach
from armsmc.errors import ParameterError

J_STAR = 3.3056


def test_holm_hand_example():
    # sorted: 0.005 (x4) -> 0.02; 0.01 (x3) -> 0.03; 0.03 (x2) -> 0.06; 0.04 (x1) -> 0.04,
    # raised to 0.06 by the step-down maximum
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert holm([0.02]) == [0.02]
    assert holm([]) == []
    # two equal p-values: the second is not adjusted below the first
    assert holm([0.01, 0.01, 0.2]) == pytest.approx([0.03, 0.03, 0.2])


def test_holm_rejects_bad_p():
    with pytest.raises(ParameterError, match="p-values must be in"):
        holm([0.1, 1.5])


def test_quantile_with_infinity():
    assert quantile([1.0, 2.0, 3.0, 4.0], 0.25) == pytest.approx(1.75)
    assert quantile([1.0, 2.0, math.inf], 0.5) == 2.0  # exact position: no interpolation
    assert quantile([1.0, 2.0, math.inf], 0.75) == math.inf
    assert quantile([math.inf, math.inf], 0.5) == math.inf
    assert np.quantile([1.0, 2.0, 3.0, 4.0, 5.0], 0.75) == quantile([1, 2, 3, 4, 5], 0.75)


def test_rollouts_to_reach():
    h, n = [5.0, 4.0, 3.31, 3.30], [20, 40, 60, 80]
    assert rollouts_to_reach(h, n, 3.31) == 60
    assert rollouts_to_reach(h, n, 3.0) is None
    assert rollouts_to_reach(None, None, 3.0) is None
    with pytest.raises(ParameterError, match="same length"):
        rollouts_to_reach(h, n[:2], 3.0)


def _synthetic(n_seeds=30):
    """'good' always within 1e-5 of J*, 'bad' 5-15 % worse, 'bad-copy' identical to 'bad',
    'diverging' is 'bad' with every other seed diverged."""
    rng = np.random.default_rng(0)
    good = J_STAR * (1 + 1e-5 * rng.random(n_seeds))
    bad = J_STAR * (1.05 + 0.1 * rng.random(n_seeds))
    diverging = bad.copy()
    diverging[::2] = np.inf
    runs = {"good": {}, "bad": {}, "bad-copy": {}, "diverging": {}}
    for s in range(n_seeds):
        # the good tuner gets within 0.1 % after 40 + 20 * (s % 5) rollouts
        k = 2 + s % 5
        hist = [10.0] * k + [float(good[s])] * 3
        nfev = [20 * (i + 1) for i in range(len(hist))]
        runs["good"][s] = {"J": float(good[s]), "history": hist, "nfev_history": nfev}
        runs["bad"][s] = {
            "J": float(bad[s]),
            "history": [10.0, float(bad[s])],
            "nfev_history": [20, 40],
        }
        runs["bad-copy"][s] = float(bad[s])
        runs["diverging"][s] = float(diverging[s])
    return runs


def test_one_tuner_clearly_better_one_tie():
    out = compare_tuners(_synthetic())
    json.dumps(out, allow_nan=False)  # strict JSON
    assert out["best"] == pytest.approx(J_STAR, rel=1e-5)
    t = out["tuners"]
    assert t["good"]["successes"] == 30 and t["good"]["success_rate"] == 1.0
    assert t["bad"]["successes"] == t["bad-copy"]["successes"] == 0
    assert t["diverging"]["n_diverged"] == 15 and t["diverging"]["worst"] is None
    assert t["diverging"]["median"] is None  # 15 of 30 diverged: the median interpolates to inf
    assert t["bad"]["median"] == pytest.approx(
        np.median([r["J"] for r in _synthetic()["bad"].values()])
    )
    r = t["good"]["rollouts_to_target"]
    assert r["n_reached"] == 30 and r["per_seed"]["0"] == 60 and r["per_seed"]["4"] == 140
    assert r["median"] == 100.0
    assert t["bad"]["rollouts_to_target"]["n_reached"] == 0
    assert t["bad"]["rollouts_to_target"]["median"] is None

    fr = out["friedman"]
    assert fr["k"] == 4 and fr["n_seeds"] == 30 and fr["p"] < 0.01
    assert fr["mean_rank"]["good"] == 1.0 and fr["mean_rank"]["diverging"] > fr["mean_rank"]["bad"]

    pair = {(e["a"], e["b"]): e for e in out["pairwise"]}
    assert len(pair) == 6
    gb = pair[("good", "bad")]
    assert gb["p_holm"] < 0.05 and gb["significant"] and gb["better"] == "good"
    assert gb["wins_a"] == 30 and gb["p_holm"] >= gb["p"]
    tie = pair[("bad", "bad-copy")]
    assert tie["p"] == 1.0 and tie["p_holm"] == 1.0 and not tie["significant"]
    assert tie["ties"] == 30 and tie["better"] is None and tie["note"] == NOTE_ALL_TIED
    # a diverged run ranks last: 'bad' beats 'diverging' on the 15 diverged seeds, ties the rest
    bd = pair[("bad", "diverging")]
    assert (bd["wins_a"], bd["wins_b"], bd["ties"]) == (15, 0, 15)
    assert bd["significant"] and bd["better"] == "bad"
    # Holm over the six p-values, checked against the function on its own
    assert [e["p_holm"] for e in out["pairwise"]] == holm([e["p"] for e in out["pairwise"]])


def test_given_best_and_tolerance():
    runs = {"a": [3.3056, 3.31, 3.4], "b": [3.3060, 3.5, 3.6]}
    out = compare_tuners(runs, best=3.3056, rtol=1e-3)
    assert out["target"] == pytest.approx(3.3056 * 1.001)
    assert out["tuners"]["a"]["successes"] == 1 and out["tuners"]["b"]["successes"] == 1
    loose = compare_tuners(runs, best=3.3056, rtol=0.02)
    assert loose["tuners"]["a"]["successes"] == 2
    assert out["friedman"]["p"] is None  # two tuners: not defined


def test_all_tied_friedman():
    runs = {"a": [1.0, 2.0, 3.0], "b": [1.0, 2.0, 3.0], "c": [1.0, 2.0, 3.0]}
    out = compare_tuners(runs)
    assert out["friedman"]["p"] == 1.0 and "not defined" in out["friedman"]["note"]
    assert all(e["p"] == 1.0 and not e["significant"] for e in out["pairwise"])


def test_all_diverged():
    out = compare_tuners({"a": [math.inf, math.inf], "b": [math.nan, None]})
    json.dumps(out, allow_nan=False)
    assert out["best"] is None and out["tuners"]["a"]["successes"] == 0
    assert out["pairwise"][0]["p"] == 1.0


@pytest.mark.parametrize(
    ("runs", "kwargs", "match"),
    [
        ({"a": [1.0]}, {}, "at least two tuner"),
        ({"a": {0: 1.0, 1: 2.0}, "b": {0: 1.0, 2: 2.0}}, {}, "same seeds"),
        ({"a": [1.0], "b": [2.0]}, {"rtol": -1.0}, "rtol must be"),
        ({"a": [1.0], "b": [2.0]}, {"alpha": 1.0}, "alpha must be"),
        ({"a": [{"x": 1.0}], "b": [2.0]}, {}, "'J' or 'fun'"),
        ({"a": [1.0], "b": [2.0]}, {"best": math.inf}, "best must be"),
    ],
)
def test_bad_input(runs, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        compare_tuners(runs, **kwargs)


def test_runs_diverged_on_the_same_seed_tie():
    # Both diverge on seed 0 (a tie, dropped); 'a' is better on the 6 others: exact p = 2 / 2^6
    a = [math.inf, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    b = [math.inf, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5]
    (e,) = compare_tuners({"a": a, "b": b})["pairwise"]
    assert (e["wins_a"], e["wins_b"], e["ties"]) == (6, 0, 1)
    assert e["p"] == pytest.approx(2 / 2**6) and e["note"] is None
