"""Peer optimizers (armsmc.tuning.peers): seeded reproducibility and the exact rollout budget."""

from __future__ import annotations

import numpy as np
import pytest

from armsmc.errors import ParameterError
from armsmc.tuning.peers import PEER_METHODS, minimize_peer


def sphere(X):
    return np.sum(X**2, axis=1)


def rosenbrock(X):
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


BOX4 = [(-5.0, 5.0)] * 4


class Rows:
    """Wraps a batched objective; counts the rows it is given and checks the box."""

    def __init__(self, fun, bounds):
        self.fun = fun
        self.lo = np.array([b[0] for b in bounds])
        self.hi = np.array([b[1] for b in bounds])
        self.rows = 0
        self.calls = 0

    def __call__(self, X):
        assert X.ndim == 2 and X.shape[1] == self.lo.size
        assert np.all(X >= self.lo) and np.all(X <= self.hi)
        self.rows += X.shape[0]
        self.calls += 1
        return self.fun(X)


def _same(a, b):
    assert np.array_equal(a.x, b.x)
    assert a.fun == b.fun
    assert a.nfev == b.nfev and a.nit == b.nit
    assert np.array_equal(a.history, b.history)
    assert np.array_equal(a.nfev_history, b.nfev_history)


@pytest.mark.parametrize("method", PEER_METHODS)
@pytest.mark.parametrize("fun", [sphere, rosenbrock], ids=["sphere", "rosenbrock"])
def test_seeded_twice_identical_and_budget(method, fun):
    runs = []
    for _ in range(2):
        counted = Rows(fun, BOX4)
        res = minimize_peer(counted, BOX4, method, budget=2020, seed=7)
        # nfev is what the objective really saw, and never exceeds the budget
        assert res.nfev == counted.rows <= 2020
        assert res.nfev_history[-1] == res.nfev
        assert len(res.history) == len(res.nfev_history) == counted.calls
        assert np.all(np.diff(res.history) <= 0) and np.all(np.diff(res.nfev_history) > 0)
        assert res.fun == res.history[-1] == float(fun(res.x[None])[0])
        runs.append(res)
    _same(*runs)
    other = minimize_peer(fun, BOX4, method, budget=2020, seed=8)
    assert not np.array_equal(other.x, runs[0].x)


@pytest.mark.parametrize("budget", [2020, 999, 37])
def test_random_spends_the_budget_exactly(budget):
    counted = Rows(rosenbrock, BOX4)
    res = minimize_peer(counted, BOX4, "random", budget=budget, seed=0, popsize=20)
    assert res.nfev == counted.rows == budget
    assert res.nit == -(-budget // 20)


def test_cma_spends_the_budget_exactly_when_it_does_not_converge():
    # Rosenbrock in 4-D does not trigger CMA-ES's own stops within 2,030 rows; the last
    # generation (2030 = 101 * 20 + 10) is cut to the rows left.
    counted = Rows(rosenbrock, BOX4)
    res = minimize_peer(counted, BOX4, "cma", budget=2030, seed=1)
    assert res.nfev == counted.rows == 2030
    assert res.nfev_history[-2:].tolist() == [2020, 2030]


def test_de_generations_fit_the_budget():
    counted = Rows(sphere, BOX4)
    res = minimize_peer(counted, BOX4, "de", budget=2030, seed=1, popsize=20)
    # popsize rows initially, then popsize per generation: 20 * (100 + 1) <= 2030
    assert res.nit == 100 and res.nfev == counted.rows == 2020
    assert set(np.diff(res.nfev_history).tolist()) == {20}


def test_de_polish_budget_is_a_hard_cap():
    # With only 3 rows left for the polish, L-BFGS-B by finite differences on Rosenbrock
    # would need far more: the counter stops it at the budget and the best point is kept.
    counted = Rows(rosenbrock, BOX4)
    res = minimize_peer(counted, BOX4, "de-polish", budget=2023, seed=2, polish_budget=3)
    assert res.nfev == counted.rows == 2023
    assert res.nit == 100  # (2023 - 3) // 20 - 1 generations
    assert res.polish_nfev == 3 and res.message == "budget spent"
    plain = minimize_peer(rosenbrock, BOX4, "de", budget=2020, seed=2)
    assert res.fun <= plain.fun  # same DE run, then polish steps that only keep improvements
    assert np.array_equal(res.history[: plain.nit + 1], plain.history)


def test_de_polish_counts_the_polish():
    counted = Rows(sphere, BOX4)
    res = minimize_peer(counted, BOX4, "de-polish", budget=2020, seed=3)
    # 202 rows reserved: 89 generations (1,800 rows), the polish gets the rest at most
    assert res.nit == 89
    assert 1800 < res.nfev == counted.rows <= 2020
    assert res.polish_nfev == res.nfev - 1800


def test_batch_false_and_generator_seed():
    def single(x):
        assert x.shape == (4,)
        return float(np.sum(x**2))

    a = minimize_peer(single, BOX4, "cma", budget=200, seed=np.random.default_rng(5), batch=False)
    b = minimize_peer(sphere, BOX4, "cma", budget=200, seed=np.random.default_rng(5))
    _same(a, b)


def test_cma_leaves_the_global_numpy_state_alone():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = minimize_peer(sphere, BOX4, "cma", budget=100, seed=4)
    assert np.array_equal(np.random.get_state()[1], before)
    np.random.seed(999)  # a different global state does not change the run
    _same(first, minimize_peer(sphere, BOX4, "cma", budget=100, seed=4))


def test_non_finite_values_rank_last():
    def half_inf(X):
        f = np.sum(X**2, axis=1)
        return np.where(X[:, 0] > 0, np.inf, np.where(X[:, 1] > 0, np.nan, f))

    for method in PEER_METHODS:
        res = minimize_peer(half_inf, BOX4, method, budget=400, seed=0)
        assert np.isfinite(res.fun) and res.x[0] <= 0 and res.x[1] <= 0, method
        assert res.status == 0
    never = minimize_peer(lambda X: np.full(len(X), np.inf), BOX4, "random", budget=40, seed=0)
    assert never.fun == np.inf and never.status == 2 and not never.success


def test_callback_stops():
    seen = []

    def cb(r):
        seen.append(r.nfev)
        return r.nfev >= 60

    res = minimize_peer(sphere, BOX4, "de", budget=2000, seed=0, callback=cb)
    assert res.status == 1 and res.nfev == 60 and seen == [20, 40, 60]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "pso", "budget": 10}, "method must be one of"),
        ({"method": "de", "budget": 0}, "budget must be an integer >= 1"),
        ({"method": "de", "budget": 19}, "initial population"),
        ({"method": "de", "budget": 100, "popsize": 4}, "popsize must be an integer >= 5"),
        ({"method": "de", "budget": 100, "maxiter": 3}, "sets maxiter itself"),
        ({"method": "cma", "budget": 100, "sigma0": -1.0}, "sigma0 must be a positive"),
        ({"method": "cma", "budget": 100, "sigmo0": 1.0}, "got sigmo0"),
        ({"method": "random", "budget": 100, "sigma0": 1.0}, "takes no options"),
        ({"method": "de", "budget": 100, "polish_budget": 5}, "only for method 'de-polish'"),
        ({"method": "de", "budget": 100, "updating": "immediate"}, "sets updating itself"),
        ({"method": "de", "budget": 100, "mutaton": 0.5}, "got mutaton"),
    ],
)
def test_bad_arguments(kwargs, match):
    kwargs = {"seed": 0, **kwargs}
    with pytest.raises(ParameterError, match=match):
        minimize_peer(sphere, BOX4, **kwargs)


def test_arm_objective_budget_and_seed():
    from armsmc.control.scenario import GAIN_NAMES, PAPER
    from armsmc.sim.simulate import rollout_batch

    scn = PAPER.replace(horizon=0.5)
    bounds = [PAPER.bounds_dict[n] for n in GAIN_NAMES]
    counted = Rows(lambda X: rollout_batch(scn, "nsmc", X), bounds)
    for method in PEER_METHODS:
        opts = {"polish_budget": 30} if method == "de-polish" else {}
        runs = []
        for _ in range(2):
            counted.rows = 0
            res = minimize_peer(counted, bounds, method, budget=125, seed=11, popsize=10, **opts)
            assert res.nfev == counted.rows <= 125, method
            if method in ("random", "cma"):
                assert res.nfev == 125, method
            assert np.isfinite(res.fun), method
            runs.append(res)
        _same(*runs)
        # the reported value is the rollout of the reported gains
        assert res.fun == rollout_batch(scn, "nsmc", res.x[None])[0]
