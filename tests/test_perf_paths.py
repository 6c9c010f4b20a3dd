"""The fast paths of the rollout: the nominal-plant specialisation, the blocked fold, the
shared ``pow`` and the buffer calls, each against the general path and against the
independent NumPy reference (``benchmarks/numpy_reference.py``)."""

from __future__ import annotations

import math
import re
import sys

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.control import laws
from armsmc.control.laws import LawSpec
from armsmc.control.scenario import PAPER, Gains, preset
from armsmc.errors import ParameterError
from armsmc.params import ArmParams
from armsmc.sim import codegen
from armsmc.sim.codegen import BuildKey, build_functions, generate_source, load
from armsmc.sim.simulate import library, rollout, rollout_batch, simulate

from .conftest import ROOT

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from benchmarks import numpy_reference as nr  # noqa: E402

RNG = np.random.default_rng(2024)
MISMATCH = ArmParams(M1=1.3, M2=0.8, L1=1.1, L2=0.9)


def _ref_gains(g: Gains) -> dict:
    if g.controller == "smc":
        return {"lam1": g.lam1, "lam2": g.lam2, "Ks": g.Ks}
    if g.controller == "pd":
        return {k: getattr(g, k) for k in ("kp1", "kd1", "kp2", "kd2")}
    return g.as_dict()


def _numpy_J(scn, g: Gains) -> float:
    plant = None if scn.plant is None else scn.plant.as_dict()
    r = nr.simulate(g.controller, _ref_gains(g), reaching=scn.reaching, switching=scn.switching,
                    phi=scn.phi, dt=scn.dt, T=scn.horizon, plant=plant,
                    disturbance=scn.disturbance(), torque_limit=scn.torque_limit,
                    record=False)  # fmt: skip
    return r["J"]


# ------------------------------------------------------------------- choosing the path


def test_specialisation_is_chosen_only_for_the_nominal_plant_without_limit():
    assert LawSpec.for_rollout(PAPER, "nsmc").nominal_plant
    assert LawSpec.for_rollout(PAPER, "ctlqr").nominal_plant
    assert not LawSpec.for_rollout(PAPER, "pd").nominal_plant  # nothing cancels in PD
    assert not LawSpec.for_rollout(PAPER.replace(plant=MISMATCH), "nsmc").nominal_plant
    assert not LawSpec.for_rollout(PAPER.replace(torque_limit=(80, 40)), "nsmc").nominal_plant
    # A plant given explicitly but equal to the nominal model is the nominal plant.
    assert LawSpec.for_rollout(PAPER.replace(plant=ArmParams()), "nsmc").nominal_plant
    # The audit's structure is never the specialised one.
    assert not LawSpec.for_scenario(PAPER, "nsmc").nominal_plant
    with pytest.raises(ParameterError, match="nominal_plant"):
        LawSpec("pd", nominal_plant=True)


@pytest.mark.parametrize(
    "spec",
    [LawSpec("sliding", "decoupled", "sign"), LawSpec("sliding", "decoupled", "tanh"),
     LawSpec("sliding", "torque", "sat"), LawSpec("sliding", "paper", "sign"), LawSpec("ct")],
    ids=lambda s: s.tag,
)  # fmt: skip
def test_specialised_closed_loop_equals_general_one_only_for_the_nominal_plant(spec):
    """ẋ of the specialised loop = ẋ of the general loop at random states when plant = arm
    and no limit; with another plant they differ (so the choice of path matters)."""
    nom = laws.closed_loop(laws.replace(spec, nominal_plant=True))
    gen = laws.closed_loop(spec)

    def fn(cl):
        return ca.Function("f", [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d], [cl.xdot])

    f_nom, f_gen = fn(nom), fn(gen)
    arm = np.array(ArmParams().as_vector())
    cfg = np.array([0.2, math.inf, math.inf])
    worst_mismatch = 0.0
    for _ in range(100):
        x = RNG.uniform(-3, 3, 4)
        t = RNG.uniform(0, 10)
        p = np.array([RNG.uniform(1, 500), RNG.uniform(1, 50), RNG.uniform(1, 500),
                      RNG.uniform(1, 50), RNG.uniform(0.1, 50), RNG.uniform(0, 1000),
                      RNG.uniform(1, 5)])  # fmt: skip
        p = p[: spec.law_object.n_params(2)]  # computed torque takes kp, kd only
        d = RNG.normal(size=2)
        a = np.array(f_nom(x, t, p, arm, arm, cfg, d), float).ravel()
        b = np.array(f_gen(x, t, p, arm, arm, cfg, d), float).ravel()
        assert_allclose(a, b, rtol=1e-9, atol=1e-9 * (1 + np.abs(b).max()))
        pl = np.array(MISMATCH.as_vector())
        c = np.array(f_gen(x, t, p, arm, pl, cfg, d), float).ravel()
        worst_mismatch = max(worst_mismatch, np.abs(a - c).max())
    assert worst_mismatch > 1e-2


# ------------------------------------------------------------- rollouts of both paths


@pytest.mark.parametrize(
    "name,reaching,switching",
    [("nsmc-egwo", "decoupled", "sign"), ("nsmc-gwo", "decoupled", "tanh"),
     ("pdsmc", "torque", "sat"), ("smc", "paper", "sign"), ("nsmc-egwo", "decoupled", "sat")],
)  # fmt: skip
def test_specialised_and_general_rollouts_agree_with_numpy(name, reaching, switching):
    scn = PAPER.replace(horizon=0.5, reaching=reaching, switching=switching, phi=0.1)
    g = preset(name)
    fast = rollout(scn, g)
    slow = rollout(scn, g, specialise=False)
    assert library(scn, g.controller).key.spec.nominal_plant
    assert not library(scn, g.controller, specialise=False).key.spec.nominal_plant
    assert fast.J == pytest.approx(slow.J, rel=1e-9)
    assert fast.J == pytest.approx(_numpy_J(scn, g), rel=1e-9)


def test_specialised_and_general_agree_for_computed_torque():
    scn = PAPER.replace(horizon=0.5, noise_std=2.0, seed=5)
    g = preset("ctlqr")
    fast, slow = rollout(scn, g), rollout(scn, g, specialise=False)
    assert fast.J == pytest.approx(slow.J, rel=1e-9)
    a, b = simulate(scn, g), simulate(scn, g, specialise=False)
    assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-10)
    assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-8)


def test_tuning_batch_of_the_specialised_path_matches_numpy_row_by_row():
    scn = PAPER.replace(horizon=0.3, noise_std=2.0, seed=9)
    lo = np.array([1, 1, 1, 1, 0.1, 0, 1.0])
    hi = np.array([500, 50, 500, 50, 50, 1000, 5.0])
    X = lo + (hi - lo) * RNG.random((6, 7))
    J = rollout_batch(scn, "nsmc", X, threads=2)
    J1 = rollout_batch(scn, "nsmc", X, threads=1)
    assert np.array_equal(J, J1)  # threads change the schedule, not the arithmetic
    for row, j in zip(X, J, strict=True):
        ref = _numpy_J(scn, Gains.from_vector("nsmc", row))
        if math.isinf(ref):
            assert math.isinf(j)
        else:
            assert j == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize(
    "change", [{"plant": MISMATCH}, {"torque_limit": (80.0, 40.0)}], ids=["plant", "limit"]
)
def test_general_path_is_used_and_matches_numpy_when_the_plant_differs(change):
    scn = PAPER.replace(horizon=0.5, noise_std=2.0, seed=3, **change)
    g = preset("nsmc-egwo")
    assert not library(scn, "nsmc").key.spec.nominal_plant
    assert rollout(scn, g).J == pytest.approx(_numpy_J(scn, g), rel=1e-9)
    X = np.array([g.law_vector(), preset("nsmc-gwo").law_vector()])
    Jb = rollout_batch(scn, "nsmc", X)
    assert Jb[0] == pytest.approx(_numpy_J(scn, g), rel=1e-9)
    # The specialised loop would be wrong here: the answer really depends on the plant.
    assert rollout(PAPER.replace(horizon=0.5, noise_std=2.0, seed=3), g).J != pytest.approx(
        rollout(scn, g).J, rel=1e-6
    )


def test_specialised_library_refuses_a_plant_it_was_not_built_for():
    """Called directly with another plant or a torque limit, the specialised library's
    outputs are NaN (checked once per call), never a silently wrong number."""
    scn = PAPER.replace(horizon=0.05)
    lib = library(scn, "nsmc")
    assert lib.key.spec.nominal_plant
    from armsmc.sim.simulate import _inputs

    x0, p, arm, plant, cfg, sc, U = _inputs(scn, preset("nsmc-egwo"), None)
    ok = lib.call("armsmc_rollout", x0, p, arm, plant, cfg, sc, U)
    assert np.isfinite(ok[0]).all()
    bad_plant = lib.call("armsmc_rollout", x0, p, arm, MISMATCH.as_vector(), cfg, sc, U)
    bad_limit = lib.call("armsmc_rollout", x0, p, arm, plant, [cfg[0], 80.0, 40.0], sc, U)
    for out in (bad_plant, bad_limit):
        assert np.isnan(out[0]).all() and np.isnan(out[4]).all()
    traj = lib.call("armsmc_traj", x0, p, arm, MISMATCH.as_vector(), cfg, sc, U)[0]
    assert np.isnan(traj).all()


# ------------------------------------------------------------ fold, pow, buffer calls


@pytest.mark.parametrize("horizon", [0.007, 0.123])
def test_rollout_and_trajectory_compute_the_same_bits(horizon):
    """The driver's rollout and its trajectory run the same step: the final states are bit
    for bit equal, and J matches the NumPy reference."""
    scn = PAPER.replace(horizon=horizon, noise_std=1.0, seed=2)
    g = preset("nsmc-egwo")
    lib = library(scn, "nsmc")
    from armsmc.sim.simulate import _inputs

    ins = _inputs(scn, g, None)
    xN = lib.call("armsmc_rollout", *ins)[4].ravel()
    traj = lib.call("armsmc_traj", *ins)[0]
    assert np.array_equal(xN, traj[0:4, -1])
    assert rollout(scn, g).J == pytest.approx(_numpy_J(scn, g), rel=1e-9)


def test_step_shares_one_pow_per_joint_and_stage():
    """The RK4 step evaluates |e|^(μ−1) once per joint and stage (8 ``pow`` calls), for
    ``s`` and for φ'(e) together; the specialised step has no model trigonometry left."""
    for spec, n_trig in ((LawSpec("sliding"), None), (LawSpec("sliding", nominal_plant=True), 12)):
        src = generate_source(BuildKey(spec))
        body = re.search(r"/\* armsmc_step:.*?\n(static int .*?\n})", src, re.S).group(1)
        assert len(re.findall(r"\bpow\(", body)) == 8
        if n_trig is not None:  # reference only: sin and cos at t_k, t_k + dt/2, t_k + dt
            assert len(re.findall(r"\b(?:sin|cos)\(", body)) == n_trig


def test_compiled_loops_equal_casadi_loops_and_check_shapes():
    """The driver's loops (rollout, trajectory, batch, signals) give the bits of CasADi's own
    ``fold``, ``mapaccum`` and ``map`` over the same step, on the compiled and the VM
    library; inputs of the wrong size are refused."""
    scn = PAPER.replace(horizon=0.05, noise_std=1.0)
    from armsmc.sim.simulate import _inputs

    for backend in ("c", "vm"):
        lib = library(scn, "nsmc", backend=backend)
        ins = _inputs(scn, preset("nsmc-gwo"), None)
        n = scn.n_steps
        fast = lib.call("armsmc_traj", *ins)[0]
        plain = np.array(lib.vm_functions(n, "traj")(*ins), float)
        assert np.array_equal(fast, plain)
        roll = lib.call("armsmc_rollout", *ins)
        plain_roll = lib.vm_functions(n, "rollout").call(list(ins))
        for a, b in zip(roll, plain_roll, strict=True):
            assert np.array_equal(a, np.array(b, float))
        P = np.array([preset(k).law_vector() for k in ("nsmc-gwo", "nsmc-egwo", "pdsmc")]).T
        bat = lib.call("armsmc_batch", ins[0], P, *ins[2:], threads=2)
        plain_bat = lib.vm_functions(n, "batch", 3).call([ins[0], P, *ins[2:]])
        for a, b in zip(bat, plain_bat, strict=True):
            assert np.array_equal(a, np.array(b, float))
        with pytest.raises(ParameterError, match="shape"):
            lib.call("armsmc_traj", *ins[:6], ins[6].T)
        with pytest.raises(ParameterError, match="entries"):
            lib.call("armsmc_traj", ins[0][:3], *ins[1:])
        with pytest.raises(ParameterError, match="inputs"):
            lib.call("armsmc_traj", *ins[:6])


def test_one_library_serves_every_horizon():
    """The step count is an input of the compiled loop: two horizons load one library, and
    the generated source does not mention the horizon."""
    a = library(PAPER.replace(horizon=0.05), "nsmc")
    b = library(PAPER.replace(horizon=2.0), "nsmc")
    assert a is b
    assert "n_steps" not in generate_source(a.key)


def test_buffer_calls_from_several_threads_give_the_serial_results():
    """Each thread has its own buffer (and work memory): concurrent calls do not mix."""
    from concurrent.futures import ThreadPoolExecutor

    scn = PAPER.replace(horizon=0.2)
    X = np.array([preset(n).law_vector() for n in ("nsmc-egwo", "nsmc-gwo", "pdsmc")])
    rows = [X[i : i + 1] * [1 + 0.01 * k, 1, 1, 1, 1, 1, 1] for k in range(4) for i in range(3)]
    serial = [rollout_batch(scn, "nsmc", r, threads=1) for r in rows]
    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(lambda r: rollout_batch(scn, "nsmc", r, threads=1), rows))
    for a, b in zip(serial, parallel, strict=True):
        assert np.array_equal(a, b)
    assert len({float(a[0]) for a in serial}) == len(rows)


def test_vm_and_c_agree_on_the_specialised_path():
    scn = PAPER.replace(horizon=0.3, switching="tanh", noise_std=1.0)
    g = preset("nsmc-egwo")
    c, vm = rollout(scn, g, backend="c"), rollout(scn, g, backend="vm")
    assert c.J == pytest.approx(vm.J, rel=1e-12)


def test_build_functions_of_both_paths_have_the_same_interface():
    a = build_functions(BuildKey(LawSpec("sliding")))
    b = build_functions(BuildKey(LawSpec("sliding", nominal_plant=True)))
    for name in a:
        assert a[name].name_in() == b[name].name_in()
        assert [a[name].size_in(i) for i in range(a[name].n_in())] == [
            b[name].size_in(i) for i in range(b[name].n_in())
        ]
    assert isinstance(load(BuildKey(LawSpec("ct", nominal_plant=True)), "c"), codegen.Library)
