"""Lanes (``sim/lanes.py``) against the scalar loop.

``exact``: equal ``J`` bit for bit, equal divergence flags and times, on the paper's arm,
planar-3, the UR5 and a friction arm (planar-rigid-2), with populations in which some
candidates diverge and whose size is not a multiple of the lane count, on both the AVX2
and the SSE2 step. ``vector`` (libmvec): ``J`` within 1e-12 relative on smooth runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from armsmc.control.registry import FAMILIES
from armsmc.control.scenario import PAPER, Gains, default_scenario
from armsmc.sim import codegen, simulate
from armsmc.sim.lanes import LANES, lanes_source, load_lanes

HORIZON = 0.3


def _scenario(arm: str, **kw):
    scn = PAPER if arm == "paper" else default_scenario(arm)
    return scn.replace(horizon=HORIZON, **kw)


def _population(scn, rows: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    b = np.array([scn.bounds_dict[n] for n in scn.gain_names])
    X = b[:, 0] + (b[:, 1] - b[:, 0]) * rng.random((rows, len(scn.gain_names)))
    X[0] = scn.gains.law_vector()
    return X


def _both(scn, controller, X, mode, isa, threads=1):
    """The scalar batch and the lanes batch of the same library: (ref, lanes) outputs."""
    lib = simulate.library(scn, controller, backend="c")
    x0, _, arm, plant, cfg, sc, U = simulate._inputs(scn, scn.gains, None)  # p: from X
    P = np.asfortranarray(X.T)
    ref = lib.call("armsmc_batch", x0, P, arm, plant, cfg, sc, U, threads=1, lanes="off")
    step = codegen.build_functions(lib.key)["armsmc_step"]
    ll = load_lanes(step, mode, nominal=lib.key.spec.nominal_plant)
    if ll is None:
        pytest.skip("no lanes library could be built")
    out = ll.batch(U.shape[1], x0, P, arm, plant, cfg, sc, np.asfortranarray(U), threads, isa)
    nj = scn.n
    got = [out[:, 0], out[:, 1 + nj], out[:, 2 + nj]]
    want = [ref[0].ravel(), ref[2].ravel(), ref[3].ravel()]
    return want, got


def _stiff(scn, X):
    """Make some rows diverge: large gamma and mu with a small kd (the stiff NSMC)."""
    X = X.copy()
    m = X.shape[1] - 3
    X[1::3, 0:m:2] = 500.0
    X[1::3, 1:m:2] = 0.01  # (kp + gamma mu |e|^(mu-1)) / kd far beyond RK4's limit
    X[1::3, m + 1] = 1000.0
    X[1::3, m + 2] = 5.0
    return X


CASES = [
    ("paper", {}),  # the nominal-plant library of the paper's scenario
    ("paper", {"torque_limit": (50.0, 50.0)}),  # the general closed loop
    ("planar-3", {}),
    ("planar-rigid-2", {}),
    ("ur5", {}),
]


@pytest.mark.parametrize("arm, kw", CASES, ids=[f"{a}{'-limit' if k else ''}" for a, k in CASES])
@pytest.mark.parametrize("isa", [1, 0], ids=["avx2", "sse2"])
def test_exact_lanes_equal_the_scalar_loop_bit_for_bit(arm, kw, isa):
    if isa == 1 and not _avx2():
        pytest.skip("this CPU has no AVX2")
    scn = _scenario(arm, **kw)
    X = _stiff(scn, _population(scn, 2 * LANES + 3))  # not a multiple of the lanes
    want, got = _both(scn, "nsmc", X, "exact", isa)
    assert np.any(want[1] == 0)
    if scn.effective_torque_limit is None:  # a torque limit keeps the stiff rows finite
        assert np.any(want[1] > 0), "some rows should diverge"
    for w, g in zip(want, got, strict=True):
        np.testing.assert_array_equal(g, w)


def test_exact_lanes_on_threads_and_other_laws():
    scn = _scenario("paper", switching="sat", torque_limit=(80.0, 80.0))
    for controller in ("pd", "ctlqr", "nsmc", "stsmc"):
        fam = FAMILIES[controller]  # rows of the law's own vector, in its family's box
        box = np.array([fam.param(k).box for k in fam.law_names(2)])
        X = box[:, 0] + (box[:, 1] - box[:, 0]) * np.random.default_rng(3).random((7, len(box)))
        want, got = _both(scn, controller, X, "exact", -1, threads=2)
        for w, g in zip(want, got, strict=True):
            np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("switching", ["sat", "tanh"])
@pytest.mark.parametrize("arm", ["paper", "ur5"])
def test_vector_lanes_agree_to_1e12_on_smooth_runs(arm, switching):
    if not _avx2():
        pytest.skip("this CPU has no AVX2")
    scn = _scenario(arm, switching=switching)
    if arm == "paper":  # the general closed loop (a torque limit would be a kink, as sign is)
        scn = scn.replace(plant=scn.arm.replace(M2=1.1))
    X = _population(scn, 9, seed=1)
    want, got = _both(scn, "nsmc", X, "vector", 1)
    ok = np.isfinite(want[0])
    np.testing.assert_array_equal(np.isfinite(got[0]), ok)
    np.testing.assert_allclose(got[0][ok], want[0][ok], rtol=1e-12, atol=0)


def test_rollout_batch_uses_exact_lanes_and_gives_the_scalar_values():
    scn = _scenario("paper")
    X = _stiff(scn, _population(scn, 6))
    J = simulate.rollout_batch(scn, "nsmc", X, backend="c")
    J_off = simulate.rollout_batch(scn, "nsmc", X, backend="c", lanes="off")
    np.testing.assert_array_equal(J, J_off)
    one = [simulate.rollout(scn, Gains.from_vector("nsmc", x)).J for x in X]
    np.testing.assert_array_equal(J, np.array(one))


def test_the_source_names_its_mode_and_the_cache_key_differs():
    scn = _scenario("paper")
    lib = simulate.library(scn, "nsmc", backend="c")
    step = codegen.build_functions(lib.key)["armsmc_step"]
    exact, vector = lanes_source(step, mode="exact"), lanes_source(step, mode="vector")
    assert "mode exact" in exact and "mode vector" in vector
    assert "_ZGVdN4vv_pow" in vector and "_ZGV" not in exact
    cc = codegen.compiler()
    assert codegen.library_path(exact, cc) != codegen.library_path(vector, cc)


def _avx2() -> bool:
    scn = _scenario("paper")
    lib = simulate.library(scn, "nsmc", backend="c")
    ll = load_lanes(codegen.build_functions(lib.key)["armsmc_step"], "exact", nominal=True)
    return ll is not None and ll.avx2
