"""Numerical faults are reported and ranked last; the run goes on."""

from __future__ import annotations

import math

import numpy as np

from armsmc.control.scenario import PAPER, preset
from armsmc.params import ArmParams
from armsmc.sim.simulate import rollout, rollout_batch, simulate
from armsmc.tuning.optimize import minimize

SHORT = PAPER.replace(horizon=0.2)


def test_nan_from_a_users_expression_is_a_reported_divergence():
    scn = SHORT.replace(reference=("log(t - 1)", "sin(t)"))  # NaN for t < 1
    r = simulate(scn, preset("pd"))
    assert r.diverged and r.J == math.inf and not math.isnan(r.J)
    assert r.diagnosis.startswith("diverged at t = ")
    assert "the reference (q_d of joint 1" in r.diagnosis and "not finite" in r.diagnosis


def test_a_reference_that_blows_up_midway_is_named_in_the_diagnosis():
    scn = SHORT.replace(reference=("sin(t)", "1/(t - 0.1)"))  # infinite at t = 0.1
    r = simulate(scn, preset("pd"))
    assert r.diverged and 0.09 <= r.t_diverged <= 0.11
    assert "d2q_d/dt2 of joint 2" in r.diagnosis and "of joint 1" not in r.diagnosis


def test_a_stiff_divergence_is_not_blamed_on_a_finite_reference():
    r = simulate(SHORT, preset("nsmc"))  # Table 1's NSMC row at dt = 1 ms
    assert r.diverged and "the reference (" not in r.diagnosis and "stiff" in r.diagnosis


def test_near_singular_inertia_from_edge_parameters_never_gives_nan():
    plant = ArmParams(M1=1e-300, M2=1e-300, L1=1e-150, L2=1e-150)
    r = rollout(SHORT.replace(plant=plant), preset("nsmc-egwo"))
    assert not math.isnan(r.J)
    assert r.diverged or math.isfinite(r.J)


def test_blowing_up_candidates_rank_last_and_the_tuning_goes_on():
    X = np.array([
        preset("nsmc-egwo").law_vector(),
        preset("nsmc").law_vector(),           # stiff: diverges at dt = 1 ms
        [200, 30, 200, 30, 10, 800, 0.5],     # mu < 1: rejected, not simulated
        [np.nan, 30, 200, 30, 10, 800, 2.0],  # not a number
        [-5, 30, 200, 30, 10, 0, 1.0],        # negative gain
    ])  # fmt: skip
    J = rollout_batch(SHORT, "nsmc", X)
    assert math.isfinite(J[0]) and np.all(J[1:] == np.inf)
    bounds = [SHORT.bounds_dict[n] for n in ("kp1", "kd1", "kp2", "kd2", "Ks", "gamma", "mu")]
    bounds[5] = (700.0, 1000.0)  # a box full of stiff candidates
    bounds[6] = (4.0, 5.0)
    res = minimize(lambda P: rollout_batch(SHORT, "nsmc", P), bounds, n_agents=6, max_iter=3,
                   seed=0, batch=True)  # fmt: skip
    assert res.nit == 3 and res.nfev == 24
    assert not np.isnan(res.fun)
