"""Tests of armsmc.tuning.optimize: GWO / EGWO.

Layers: the update equations against a literal transcription of GWO.m's loops; the leader
rule on scripted objective values; published benchmark results (Mirjalili et al. 2014,
30 wolves, 500 iterations, 30 dimensions); properties (bounds, non-finite values); seeded
reproducibility and bit-identical checkpoint/resume; argument checking.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from scipy.optimize import Bounds, OptimizeResult

from armsmc.errors import ParameterError
from armsmc.tuning.optimize import GreyWolfSolver, minimize

# --------------------------------------------------------------------------- objectives
# Vectorised (batch=True) versions of the standard functions of Mirjalili et al. (2014).


def sphere(X):  # F1, [-100, 100]^30, minimum 0
    return np.sum(X**2, axis=1)


def rosenbrock(X):  # F5, [-30, 30]^30, minimum 0 at x = 1
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (X[:, :-1] - 1.0) ** 2, axis=1)


def rastrigin(X):  # F9, [-5.12, 5.12]^30, minimum 0
    return np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X) + 10.0, axis=1)


def ackley(X):  # F10, [-32, 32]^30, minimum 0
    n = X.shape[1]
    return (
        -20.0 * np.exp(-0.2 * np.sqrt(np.sum(X**2, axis=1) / n))
        - np.exp(np.sum(np.cos(2.0 * np.pi * X), axis=1) / n)
        + 20.0
        + np.e
    )


def griewank(X):  # F11, [-600, 600]^30, minimum 0
    i = np.sqrt(np.arange(1, X.shape[1] + 1))
    return np.sum(X**2, axis=1) / 4000.0 - np.prod(np.cos(X / i), axis=1) + 1.0


# name: (objective, half-width of the box, published GWO mean over 30 runs (Table 5 of
# Mirjalili et al. 2014), threshold for one seeded run in the quick suite).
# The single-run thresholds are loose but fail for a broken optimizer: the value at a
# random point of the box is ~1e5 (F1), ~1e8 (F5), ~500 (F9), ~21 (F10), ~300 (F11).
BENCHMARKS = {
    "F1-sphere": (sphere, 100.0, 6.59e-28, 1e-20),
    "F5-rosenbrock": (rosenbrock, 30.0, 26.81, 50.0),
    "F9-rastrigin": (rastrigin, 5.12, 0.31, 20.0),
    "F10-ackley": (ackley, 32.0, 1.06e-13, 1e-10),
    "F11-griewank": (griewank, 600.0, 0.0045, 0.1),
}
DIM, WOLVES, ITERS, RUNS = 30, 30, 500, 30


def run_benchmark(name, seed, solver_class=GreyWolfSolver, method="gwo"):
    fun, half, _, _ = BENCHMARKS[name]
    solver = solver_class(
        fun,
        [(-half, half)] * DIM,
        method=method,
        n_agents=WOLVES,
        max_iter=ITERS,
        seed=seed,
        batch=True,
    )
    return solver.solve()


class ReferenceLeaderSolver(GreyWolfSolver):
    """GWO with the leader update of the reference code GWO.m, kept for comparison.

    GWO.m replaces alpha without demoting it to beta (``if f < alpha ...; if f > alpha &&
    f < beta ...; if f > alpha && f > beta && f < delta ...``), wolf by wolf, starting
    from three empty leaders. Everything else is the armsmc implementation.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._leaders = np.zeros_like(self._leaders)
        self._leader_scores = np.full(3, np.inf)
        self._update_leaders(self._population, self._fitness)

    def _update_leaders(self, X, f):
        s, L = self._leader_scores, self._leaders
        for i in range(len(f)):
            if f[i] < s[0]:
                s[0], L[0] = f[i], X[i]
            if s[0] < f[i] < s[1]:
                s[1], L[1] = f[i], X[i]
            if f[i] > s[0] and f[i] > s[1] and f[i] < s[2]:
                s[2], L[2] = f[i], X[i]


# --------------------------------------------------------------------------- equations


def test_first_iteration_matches_literal_transcription_of_gwo_m():
    """One move computed with GWO.m's scalar loops and scalar rand() calls, same generator."""
    bounds = [(-3.0, 2.0), (0.5, 4.0), (-1.0, 1.0), (10.0, 11.0)]
    emphasis = (1.2, 1.0, 0.8)
    fun = lambda X: np.sum((X - 0.3) ** 2, axis=1)  # noqa: E731
    solver = GreyWolfSolver(
        fun, bounds, n_agents=5, max_iter=7, seed=11, emphasis=emphasis, batch=True
    )
    solver.step()  # iteration l = 0
    solver.step()  # iteration l = 1: reproduce this one
    before = solver.get_state()
    X = np.array(before["population"])
    leaders = np.array(before["leaders"])
    rng = GreyWolfSolver.from_state(fun, before, batch=True)._rng
    lo, hi = np.array(bounds).T
    a = 2 - 2 * (2 / 7)
    expected = np.empty_like(X)
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            moves = []
            for k in range(3):
                r1 = rng.random()
                r2 = rng.random()
                A = 2 * a * r1 - a
                C = 2 * r2
                D = abs(C * leaders[k, j] - X[i, j])
                moves.append(leaders[k, j] - A * D)
            x = (emphasis[0] * moves[0] + emphasis[1] * moves[1] + emphasis[2] * moves[2]) / 3
            expected[i, j] = min(max(x, lo[j]), hi[j])
    res = solver.step()
    assert_array_equal(res.population, expected)
    assert_array_equal(res.fitness, fun(expected))


def test_initial_population_is_uniform_in_the_bounds_and_counts_as_evaluations():
    rng = np.random.default_rng(5)
    u = rng.random((7, 2))
    solver = GreyWolfSolver(sphere, [(-1.0, 3.0), (2.0, 2.5)], n_agents=7, seed=5, batch=True)
    expected = np.array([-1.0, 2.0]) + u * np.array([4.0, 0.5])
    assert_array_equal(solver.result().population, expected)
    assert solver.nit == 0 and solver.nfev == 7


def scripted(values):
    """A batch objective that returns the given arrays in turn."""
    it = iter(values)

    def fun(X):
        return np.asarray(next(it), dtype=float)

    return fun


def test_leaders_are_the_best_three_so_far_with_demotion_and_ties_to_the_earlier():
    inf = np.inf
    fun = scripted(
        [
            [5.0, 4.0, 3.0, 2.0, 1.0],  # initial: alpha 1 (wolf 4), beta 2, delta 3
            [0.5, inf, 9.0, 9.0, 9.0],  # new alpha: old alpha -> beta, old beta -> delta
            [9.0, 9.0, 0.5, 9.0, 9.0],  # tie with alpha: the earlier alpha stays first
            [np.nan, -inf, inf, 9.0, 0.25],  # non-finite never leads; 0.25 new alpha
        ]
    )
    solver = GreyWolfSolver(fun, [(0.0, 1.0)] * 2, n_agents=5, max_iter=3, seed=0, batch=True)
    assert_array_equal(solver.leader_scores, [1.0, 2.0, 3.0])
    initial = solver.result().population
    assert_array_equal(solver.leaders, initial[[4, 3, 2]])
    first = solver.step().population
    assert_array_equal(solver.leader_scores, [0.5, 1.0, 2.0])
    assert_array_equal(solver.leaders, [first[0], initial[4], initial[3]])
    second = solver.step().population
    assert_array_equal(solver.leader_scores, [0.5, 0.5, 1.0])
    assert_array_equal(solver.leaders, [first[0], second[2], initial[4]])
    res = solver.step()
    assert_array_equal(solver.leader_scores, [0.25, 0.5, 0.5])
    assert_array_equal(res.fitness, [inf, inf, inf, 9.0, 0.25])
    assert_array_equal(res.history, [0.5, 0.5, 0.25])


def test_constant_objective_keeps_first_three_wolves_as_leaders():
    solver = GreyWolfSolver(
        lambda X: np.ones(len(X)), [(0, 1)] * 3, n_agents=6, max_iter=4, seed=2, batch=True
    )
    initial = solver.result().population
    res = solver.solve()
    assert_array_equal(solver.leaders, initial[:3])
    assert res.success and res.fun == 1.0


# --------------------------------------------------------------------------- benchmarks


@pytest.mark.parametrize("name", list(BENCHMARKS))
def test_benchmark_single_run(name):
    threshold = BENCHMARKS[name][3]
    res = run_benchmark(name, seed=0)
    assert res.success
    assert res.nit == ITERS and res.nfev == WOLVES * (ITERS + 1)
    assert res.fun < threshold
    assert np.all(np.diff(res.history) <= 0.0)  # alpha's score never gets worse


#: Bands from the published tables (Mirjalili et al. 2014, Tables 5-6: mean, std of 30 runs),
#: not from our own output. Where the published std is usable the band is the mean ± 2
#: standard errors of a 30-run mean (std/√30), clipped at 0: F9 0.3105 ± 2·47.36/√30,
#: F11 0.004485 ± 2·0.006659/√30. F1's and F10's published stds are misprints (6.34e-5 and
#: 0.0778 for means 6.59e-28 and 1.06e-13), so those get an order-of-magnitude band; F5's
#: (69.9) would allow 1–52, so the band is the tighter ±2 around its mean 26.81.
PUBLISHED_BANDS = {
    "F1-sphere": (0.0, 6.59e-26),  # no worse than 100 × the published mean
    "F5-rosenbrock": (24.81, 28.81),
    "F9-rastrigin": (0.0, 0.3105 + 2 * 47.36 / RUNS**0.5),
    "F10-ackley": (0.0, 1.06e-12),  # no worse than 10 × the published mean
    "F11-griewank": (
        max(0.0, 0.004485 - 2 * 0.006659 / RUNS**0.5),
        0.004485 + 2 * 0.006659 / RUNS**0.5,
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PUBLISHED_BANDS))
def test_benchmark_mean_of_30_runs(name):
    """armsmc's leader rule (docs/mathematics.md, GWO: demotion of α to β). Means measured
    with seeds 0..29: F1 3.4e-31, F5 26.82, F9 8.0, F10 3.5e-14, F11 0.0060."""
    lower, upper = PUBLISHED_BANDS[name]
    mean = np.mean([run_benchmark(name, seed).fun for seed in range(RUNS)])
    assert lower <= mean <= upper


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PUBLISHED_BANDS))
def test_benchmark_mean_of_30_runs_with_gwo_m_leader_rule_matches_published(name):
    """The leader rule of the author's GWO.m. Means measured with seeds 0..29: F1 1.4e-27,
    F5 27.27, F9 1.8, F10 9.9e-14, F11 0.0041 — checks the movement equations and random
    draws against the published table independently of our choice of leader rule."""
    lower, upper = PUBLISHED_BANDS[name]
    mean = np.mean([run_benchmark(name, s, ReferenceLeaderSolver).fun for s in range(RUNS)])
    assert lower <= mean <= upper


def test_egwo_converges_on_sphere():
    # (1.1 + 1.0 + 0.9) / 3 = 1: the EGWO update is a weighted mean of the three leader
    # moves (weights summing to 1), biased towards alpha; it must still converge.
    res = minimize(sphere, [(-100, 100)] * 30, n_agents=30, max_iter=500, seed=0, batch=True)
    assert res.success and res.fun < 1e-20
    assert np.all(np.diff(res.history) <= 0.0)


def test_paper_settings_defaults():
    res = minimize(sphere, [(-100, 100)] * 7, seed=3, batch=True)
    assert res.nit == 100 and res.nfev == 20 * 101
    assert res.population.shape == (20, 7) and res.fitness.shape == (20,)
    assert res.history.shape == (100,) and res.history[-1] == res.fun
    assert res.fun < 1e-8


# --------------------------------------------------------------------------- equivalences


def test_egwo_with_unit_emphasis_equals_gwo_exactly():
    kw = dict(n_agents=12, max_iter=60, seed=42, batch=True)
    gwo = minimize(rastrigin, [(-5.12, 5.12)] * 6, method="gwo", **kw)
    egwo = minimize(rastrigin, [(-5.12, 5.12)] * 6, method="egwo", emphasis=(1, 1, 1), **kw)
    assert_array_equal(gwo.x, egwo.x)
    assert_array_equal(gwo.history, egwo.history)
    assert_array_equal(gwo.population, egwo.population)
    default = minimize(rastrigin, [(-5.12, 5.12)] * 6, method="egwo", **kw)
    assert not np.array_equal(default.history, gwo.history)


def test_batch_and_per_row_evaluation_agree():
    kw = dict(n_agents=8, max_iter=30, seed=9)
    a = minimize(ackley, [(-32, 32)] * 4, batch=True, **kw)
    b = minimize(lambda x: ackley(x[np.newaxis])[0], [(-32, 32)] * 4, batch=False, **kw)
    assert_array_equal(a.x, b.x)
    assert_array_equal(a.history, b.history)
    assert a.nfev == b.nfev == 8 * 31


def test_bounds_object_equals_pairs():
    kw = dict(n_agents=6, max_iter=20, seed=1, batch=True)
    a = minimize(sphere, [(-1, 2), (-3, 4)], **kw)
    b = minimize(sphere, Bounds([-1, -3], [2, 4]), **kw)
    c = minimize(sphere, np.array([[-1.0, 2.0], [-3.0, 4.0]]), **kw)
    assert_array_equal(a.x, b.x)
    assert_array_equal(a.x, c.x)


# --------------------------------------------------------------------------- reproducibility


def test_same_seed_same_result_and_different_seeds_differ():
    kw = dict(n_agents=10, max_iter=40, batch=True)
    a = minimize(griewank, [(-600, 600)] * 5, seed=7, **kw)
    b = minimize(griewank, [(-600, 600)] * 5, seed=7, **kw)
    c = minimize(griewank, [(-600, 600)] * 5, seed=8, **kw)
    assert_array_equal(a.x, b.x)
    assert a.nfev == b.nfev and a.fun == b.fun
    assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.x, c.x)


def test_generator_seed_accepted_and_advanced():
    kw = dict(n_agents=10, max_iter=40, batch=True)
    a = minimize(sphere, [(-5, 5)] * 3, seed=123, **kw)
    rng = np.random.default_rng(123)
    b = minimize(sphere, [(-5, 5)] * 3, seed=rng, **kw)
    assert_array_equal(a.x, b.x)
    c = minimize(sphere, [(-5, 5)] * 3, seed=rng, **kw)  # the generator moved on
    assert not np.array_equal(a.x, c.x)
    d = minimize(sphere, [(-5, 5)] * 3, seed=np.random.Generator(np.random.MT19937(1)), **kw)
    assert d.success


def test_unseeded_runs_differ():
    a = minimize(sphere, [(-5, 5)] * 3, n_agents=5, max_iter=3, batch=True)
    b = minimize(sphere, [(-5, 5)] * 3, n_agents=5, max_iter=3, batch=True)
    assert not np.array_equal(a.population, b.population)


# --------------------------------------------------------------------------- properties


@pytest.mark.parametrize("batch", [True, False])
def test_no_evaluated_point_leaves_the_bounds(batch):
    lo, hi = np.array([-1.0, 0.0, 5.0]), np.array([2.0, 3.0, 5.5])
    seen = []

    def fun(X):
        seen.append(np.atleast_2d(X).copy())
        # optimum at (10, -10, 0): outside the box, so the wolves press against it
        target = np.array([10.0, -10.0, 0.0])
        return (
            np.sum((np.atleast_2d(X) - target) ** 2, axis=1)
            if batch
            else float(np.sum((X - target) ** 2))
        )

    res = minimize(fun, np.column_stack([lo, hi]), n_agents=9, max_iter=50, seed=4, batch=batch)
    points = np.concatenate(seen)
    assert points.shape == (res.nfev, 3)
    assert np.all(points >= lo) and np.all(points <= hi)
    assert_array_equal(res.x, [2.0, 0.0, 5.0])  # the corner nearest the optimum, exactly


def test_nan_and_inf_values_do_not_break_the_run():
    def fun(X):
        f = sphere(X - 1.0)
        f[X[:, 0] > 0.0] = np.nan  # half of the box is undefined
        f[X[:, 1] > 3.0] = np.inf
        f[X[:, 1] < -3.0] = -np.inf  # -inf is non-finite too: it ranks last, not first
        return f

    res = minimize(fun, [(-5, 5)] * 3, n_agents=15, max_iter=80, seed=0, batch=True)
    assert res.success and math.isfinite(res.fun)
    assert res.x[0] <= 0.0 and -3.0 <= res.x[1] <= 3.0
    assert np.all(np.isfinite(res.history))
    assert not np.any(np.isnan(res.fitness))
    # the infimum is 1 at x = (0, 1, 1), on the edge of the undefined half
    assert 1.0 < res.fun < 1.01


def test_objective_that_is_never_finite():
    res = minimize(
        lambda X: np.full(len(X), np.nan),
        [(0, 1)] * 2,
        n_agents=4,
        max_iter=5,
        seed=0,
        batch=True,
    )
    assert not res.success and res.status == 2 and res.fun == np.inf
    assert res.nit == 5 and "finite" in res.message
    assert np.all((res.x >= 0) & (res.x <= 1))


def test_finite_value_found_late_becomes_alpha():
    calls = {"n": 0}

    def fun(X):
        calls["n"] += 1
        return np.full(len(X), np.inf) if calls["n"] < 4 else sphere(X)

    res = minimize(fun, [(-1, 1)] * 2, n_agents=5, max_iter=10, seed=0, batch=True)
    assert res.success and math.isfinite(res.fun)
    assert res.history[1] == np.inf and math.isfinite(res.history[2])


# --------------------------------------------------------------------------- callback


def test_callback_returning_true_stops_the_run():
    seen = []

    def callback(intermediate_result):
        assert isinstance(intermediate_result, OptimizeResult)
        seen.append((intermediate_result.nit, len(intermediate_result.history)))
        return intermediate_result.nit == 5

    res = minimize(
        sphere, [(-5, 5)] * 2, n_agents=5, max_iter=50, seed=0, batch=True, callback=callback
    )
    assert res.nit == 5 and len(res.history) == 5 and res.nfev == 5 * 6
    assert not res.success and res.status == 1
    assert res.message == "stopped by the user callback"
    assert seen == [(k, k) for k in range(1, 6)]


def test_callback_raising_stopiteration_stops_the_run():
    def callback(intermediate_result):
        if intermediate_result.fun < 1e-2:
            raise StopIteration

    res = minimize(
        sphere, [(-5, 5)] * 2, n_agents=5, max_iter=200, seed=0, batch=True, callback=callback
    )
    assert res.nit < 200 and res.fun < 1e-2 and res.status == 1


def test_callback_sees_copies():
    def callback(intermediate_result):
        intermediate_result.x[:] = 99.0
        intermediate_result.population[:] = 99.0

    a = minimize(
        sphere, [(-5, 5)] * 2, n_agents=5, max_iter=20, seed=0, batch=True, callback=callback
    )
    b = minimize(sphere, [(-5, 5)] * 2, n_agents=5, max_iter=20, seed=0, batch=True)
    assert_array_equal(a.x, b.x)


# --------------------------------------------------------------------------- checkpoint/resume


def nan_sphere(X):
    f = sphere(X)
    f[X[:, 0] > 3.0] = np.nan  # so that the state holds non-finite fitness values
    return f


RESUME_KW = dict(method="egwo", n_agents=7, max_iter=25, batch=True)


def roundtrip(state):
    text = json.dumps(state, allow_nan=False)  # strict JSON: no NaN/Infinity tokens
    return json.loads(text)


@pytest.mark.parametrize("k", [0, 1, 12, 24, 25])
@pytest.mark.parametrize(
    "bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox, np.random.SFC64]
)
def test_interrupt_and_resume_is_bit_identical(k, bit_generator):
    bounds = [(-5, 5)] * 4
    full = minimize(nan_sphere, bounds, seed=np.random.Generator(bit_generator(3)), **RESUME_KW)
    solver = GreyWolfSolver(
        nan_sphere, bounds, seed=np.random.Generator(bit_generator(3)), **RESUME_KW
    )
    for _ in range(k):
        solver.step()
    state = roundtrip(solver.get_state())
    assert state["nit"] == k
    resumed = minimize(nan_sphere, bounds, state=state, **RESUME_KW)
    assert_array_equal(resumed.x, full.x)
    assert resumed.fun == full.fun
    assert resumed.nfev == full.nfev and resumed.nit == full.nit
    assert_array_equal(resumed.history, full.history)
    assert_array_equal(resumed.population, full.population)
    assert_array_equal(resumed.fitness, full.fitness)


def test_checkpoint_hook_states_all_resume_exactly():
    bounds = [(-5, 5)] * 3
    states = []
    full = minimize(nan_sphere, bounds, seed=17, checkpoint=states.append, **RESUME_KW)
    assert [s["nit"] for s in states] == list(range(1, 26))
    for state in states[::6]:
        resumed = minimize(nan_sphere, bounds, seed=17, state=roundtrip(state), **RESUME_KW)
        assert_array_equal(resumed.x, full.x)
        assert_array_equal(resumed.history, full.history)
        assert resumed.nfev == full.nfev


def test_resume_after_callback_stop_continues_the_run():
    bounds = [(-5, 5)] * 3
    states = []
    full = minimize(sphere, bounds, seed=2, **RESUME_KW)
    stopped = minimize(
        sphere,
        bounds,
        seed=2,
        checkpoint=states.append,
        callback=lambda r: r.nit == 10,
        **RESUME_KW,
    )
    assert stopped.nit == 10
    resumed = minimize(sphere, bounds, state=roundtrip(states[-1]), **RESUME_KW)
    assert_array_equal(resumed.x, full.x)
    assert_array_equal(resumed.history, full.history)


def test_resume_per_row_objective():
    fun = lambda x: float(np.sum(np.abs(x)))  # noqa: E731
    kw = dict(method="gwo", n_agents=5, max_iter=9, seed=0)
    full = minimize(fun, [(-2, 2)] * 2, **kw)
    solver = GreyWolfSolver(fun, [(-2, 2)] * 2, **kw)
    solver.step()
    resumed = minimize(fun, [(-2, 2)] * 2, state=roundtrip(solver.get_state()), **kw)
    assert_array_equal(resumed.x, full.x)


def test_state_is_plain_json_types():
    solver = GreyWolfSolver(nan_sphere, [(-5, 5)] * 2, n_agents=4, max_iter=3, seed=1, batch=True)
    solver.step()
    state = solver.get_state()
    assert roundtrip(state) == state
    assert state["method"] == "egwo" and state["emphasis"] == [1.1, 1.0, 0.9]
    assert state["bounds"] == [[-5.0, 5.0], [-5.0, 5.0]] and state["seed"] == 1
    assert isinstance(state["rng"]["state"]["state"], int)


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"n_agents": 8}, "n_agents"),
        ({"max_iter": 30}, "max_iter"),
        ({"method": "gwo"}, "method"),
        ({"emphasis": (1.2, 1.0, 0.8)}, "emphasis"),
        ({"seed": 5}, "seed"),
        ({"bounds": [(-5, 5)] * 2 + [(-5, 6)]}, "bounds"),
    ],
)
def test_resume_with_contradicting_arguments_is_refused(change, name):
    state = roundtrip(GreyWolfSolver(sphere, [(-5, 5)] * 3, seed=4, **RESUME_KW).get_state())
    kw = dict(RESUME_KW, bounds=[(-5, 5)] * 3, seed=4) | change
    with pytest.raises(ParameterError, match=name):
        minimize(sphere, state=state, **kw)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda s: s.update(format="other"), "format"),
        (lambda s: s.update(version=99), "version"),
        (lambda s: s.pop("leaders"), "leaders"),
        (lambda s: s.update(population=s["population"][:-1]), "population"),
        (lambda s: s.update(history=[1.0]), "inconsistent"),
        (lambda s: s["rng"].update(bit_generator="Nope"), "bit generator"),
        (lambda s: s.update(n_agents=2), "n_agents"),
    ],
)
def test_malformed_state_is_refused(edit, match):
    state = roundtrip(GreyWolfSolver(sphere, [(-5, 5)] * 3, seed=4, **RESUME_KW).get_state())
    edit(state)
    with pytest.raises(ParameterError, match=match):
        GreyWolfSolver.from_state(sphere, state, batch=True)


def test_exception_in_objective_leaves_a_resumable_state():
    bounds = [(-5, 5)] * 3
    full = minimize(sphere, bounds, seed=6, **RESUME_KW)
    calls = {"n": 0}

    def flaky(X):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt  # e.g. Ctrl-C during the 4th iteration
        return sphere(X)

    solver = GreyWolfSolver(flaky, bounds, seed=6, **RESUME_KW)
    with pytest.raises(KeyboardInterrupt):
        solver.solve()
    assert solver.nit == 3
    resumed = minimize(sphere, bounds, state=roundtrip(solver.get_state()), **RESUME_KW)
    assert_array_equal(resumed.x, full.x)
    assert_array_equal(resumed.history, full.history)


def test_step_after_the_end_is_refused():
    solver = GreyWolfSolver(sphere, [(-1, 1)], n_agents=3, max_iter=1, seed=0, batch=True)
    solver.step()
    assert solver.finished
    with pytest.raises(RuntimeError, match="finished"):
        solver.step()


# --------------------------------------------------------------------------- arguments


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"bounds": [(1.0, 1.0)]}, "bounds"),
        ({"bounds": [(2.0, 1.0), (0, 1)]}, "bounds"),
        ({"bounds": [(0, np.inf)]}, "bounds"),
        ({"bounds": [(np.nan, 1.0)]}, "bounds"),
        ({"bounds": [0.0, 1.0]}, "bounds"),
        ({"bounds": [(0, 1, 2)]}, "bounds"),
        ({"bounds": []}, "bounds"),
        ({"bounds": "0,1"}, "bounds"),
        ({"bounds": Bounds([0.0, 0.0], [1.0, 0.0])}, "bounds"),
        ({"n_agents": 2}, "n_agents"),
        ({"n_agents": 20.0}, "n_agents"),
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": True}, "max_iter"),
        ({"method": "pso"}, "method"),
        ({"method": "GWO"}, "method"),
        ({"method": "gwo", "emphasis": (1.1, 1.0, 0.9)}, "emphasis"),
        ({"emphasis": (1.0, 1.0)}, "emphasis"),
        ({"emphasis": (1.0, np.nan, 1.0)}, "emphasis"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"seed": np.random.RandomState(0)}, "seed"),
        ({"batch": "yes"}, "batch"),
    ],
)
def test_bad_arguments_raise_valueerror_naming_the_argument(kwargs, name):
    args = {"bounds": [(-1, 1)] * 2, "n_agents": 5, "max_iter": 3, "batch": True} | kwargs
    with pytest.raises(ValueError, match=rf"^{name} ") as info:
        minimize(sphere, **args)
    assert "got" in str(info.value)


def test_unknown_method_lists_the_allowed_ones():
    with pytest.raises(ValueError, match="egwo, gwo; got 'gwoo'.*did you mean"):
        minimize(sphere, [(-1, 1)], method="gwoo", batch=True)


def test_non_callable_objective_is_a_typeerror():
    with pytest.raises(TypeError, match="fun"):
        minimize(None, [(-1, 1)])


@pytest.mark.parametrize(
    ("fun", "batch", "match"),
    [
        (lambda X: np.sum(X, axis=1, keepdims=True), True, r"shape \(5,\).*got shape \(5, 1\)"),
        (lambda X: np.sum(X), True, r"shape \(5,\)"),
        (lambda X: ["a"] * len(X), True, "real numbers"),
        (lambda x: x, False, "one real number"),
        (lambda x: "a", False, "one real number"),
    ],
)
def test_objective_with_wrong_output_is_reported(fun, batch, match):
    with pytest.raises(ValueError, match=match):
        minimize(fun, [(-1, 1)] * 2, n_agents=5, max_iter=2, seed=0, batch=batch)


def test_emphasis_not_summing_to_three_warns():
    with pytest.warns(UserWarning, match="not 3"):
        minimize(sphere, [(-1, 1)], n_agents=3, max_iter=2, seed=0, emphasis=(1, 1, 2), batch=True)
