"""Control laws: the derivation of τ_eq (ṡ in closed form), the reaching variants, and the
compiled rollout against the VM, CVODES and an independent NumPy implementation."""

from __future__ import annotations

import math
import sys

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.control import laws, sliding
from armsmc.control.scenario import PAPER, Gains, preset
from armsmc.errors import ExpressionError, ParameterError
from armsmc.params import ArmParams
from armsmc.sim.simulate import rollout, simulate

from .conftest import ROOT

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from benchmarks import numpy_reference as nr  # noqa: E402

RNG = np.random.default_rng(7)


def sdot_function(spec: laws.LawSpec) -> ca.Function:
    """ṡ = ∂s/∂x ẋ + ∂s/∂t along the closed loop (exact, CasADi derivatives)."""
    cl = laws.closed_loop(spec)
    sdot = ca.mtimes(ca.jacobian(cl.s, cl.x), cl.xdot) + ca.jacobian(cl.s, cl.t)
    return ca.Function("sdot", [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d], [cl.s, sdot])


def random_gains():
    return np.array([RNG.uniform(1, 500), RNG.uniform(1, 50), RNG.uniform(1, 500),
                     RNG.uniform(1, 50), RNG.uniform(0.1, 50), RNG.uniform(0, 1000),
                     RNG.uniform(1, 5)])  # fmt: skip


@pytest.mark.parametrize("switching", ["sign", "sat", "tanh"])
def test_decoupled_closed_loop_gives_sdot_minus_Ks_w(switching):
    f = sdot_function(laws.LawSpec("sliding", "decoupled", switching))
    arm = np.array(ArmParams().as_vector())
    phi = 0.3
    cfg = np.array([phi, math.inf, math.inf])
    for _ in range(200):
        x = RNG.uniform(-3, 3, 4)
        t = RNG.uniform(0, 10)
        p = random_gains()
        d = RNG.normal(size=2)
        s, sd = (np.array(v, float).ravel() for v in f(x, t, p, arm, arm, cfg, d))
        w = {"sign": np.sign(s), "sat": np.clip(s / phi, -1, 1), "tanh": np.tanh(s / phi)}[
            switching
        ]
        Kv = p[[1, 3]]
        assert_allclose(sd, -p[4] * w + Kv * d, rtol=1e-9, atol=1e-9 * (1 + np.abs(s).max()))


@pytest.mark.parametrize("reaching", ["paper", "torque"])
def test_torque_and_paper_reaching_closed_form(reaching):
    """``paper``: ṡ = +K_s K_v B⁻¹ sign(s); ``torque``: ṡ = −K_s K_v B⁻¹ w(s). Neither makes
    sᵀṡ sign-definite in general (B⁻¹ is not diagonal); the audit decides along a run."""
    from armsmc.models.paper import derive

    f = sdot_function(laws.LawSpec("sliding", reaching, "sign"))
    arm = np.array(ArmParams().as_vector())
    cfg = np.array([0.05, math.inf, math.inf])
    m = derive()
    import sympy as sp

    fB = sp.lambdify(
        [m.syms["q2"]], m.B.subs({m.syms[k]: v for k, v in ArmParams().as_dict().items()})
    )
    sign = 1.0 if reaching == "paper" else -1.0
    for _ in range(100):
        x = RNG.uniform(-3, 3, 4)
        p = random_gains()
        s, sd = (np.array(v, float).ravel() for v in f(x, 0.3, p, arm, arm, cfg, np.zeros(2)))
        Binv = np.linalg.inv(np.array(fB(x[1]), float))
        expect = sign * p[4] * p[[1, 3]] * (Binv @ np.sign(s))
        assert_allclose(sd, expect, rtol=1e-8, atol=1e-8)


def test_paper_reaching_drives_s_away_from_the_paper_start():
    f = sdot_function(laws.LawSpec("sliding", "paper", "sign"))
    arm = np.array(ArmParams().as_vector())
    x0 = np.array([*PAPER.q0, *PAPER.dq0])
    for name in ("smc", "pdsmc", "nsmc-gwo", "nsmc-egwo"):
        p = np.array(preset(name).law_vector())
        s, sd = (
            np.array(v, float).ravel() for v in f(x0, 0.0, p, arm, arm, [0.05, 1e9, 1e9], [0, 0])
        )
        assert s @ sd > 0, name
        dec = sdot_function(laws.LawSpec("sliding", "decoupled", "sign"))
        s2, sd2 = (
            np.array(v, float).ravel() for v in dec(x0, 0.0, p, arm, arm, [0.05, 1e9, 1e9], [0, 0])
        )
        assert s2 @ sd2 < 0, name


def test_deliberately_wrong_equivalent_control_is_caught(monkeypatch):
    """The ṡ test can fail: drop the φ'(e) ė term from τ_eq and ṡ ≠ −K_s w(s)."""
    monkeypatch.setattr(sliding, "dphi_de", lambda e, p: 0 * e)
    f = sdot_function(laws.LawSpec("sliding", "decoupled", "tanh"))
    arm = np.array(ArmParams().as_vector())
    x = np.array([0.5, -0.4, 1.0, 0.2])
    p = np.array([200, 30, 200, 30, 10, 800, 2.0])
    s, sd = (np.array(v, float).ravel() for v in f(x, 0.1, p, arm, arm, [0.05, 1e9, 1e9], [0, 0]))
    assert np.max(np.abs(sd + p[4] * np.tanh(s / 0.05))) > 1.0


def _ref_gains(g: Gains):
    if g.controller == "smc":
        return {"lam1": g.lam1, "lam2": g.lam2, "Ks": g.Ks}
    if g.controller == "pd":
        return {k: getattr(g, k) for k in ("kp1", "kd1", "kp2", "kd2")}
    return g.as_dict()


@pytest.mark.parametrize(
    "name,reaching,switching",
    [("pd", "decoupled", "sign"), ("smc", "decoupled", "sign"), ("pdsmc", "torque", "sat"),
     ("nsmc-egwo", "decoupled", "sign"), ("nsmc-gwo", "decoupled", "tanh"),
     ("nsmc-egwo", "paper", "sign")],
)  # fmt: skip
def test_compiled_trajectory_matches_independent_numpy(name, reaching, switching):
    g = preset(name)
    scn = PAPER.replace(horizon=1.0, reaching=reaching, switching=switching, phi=0.1)
    res = simulate(scn, g)
    ref = nr.simulate(g.controller, _ref_gains(g), reaching=reaching, switching=switching,
                      phi=0.1, T=1.0)  # fmt: skip
    assert_allclose(res.x, ref["x"], rtol=1e-9, atol=1e-9)
    assert_allclose(res.tau, ref["tau"], rtol=1e-9, atol=1e-7)
    assert res.J == pytest.approx(ref["J"], rel=1e-10)


def test_mismatch_noise_and_torque_limit_match_numpy():
    g = preset("nsmc-egwo")
    plant = ArmParams(M1=1.3, M2=0.8, L1=1.1, L2=0.9)
    scn = PAPER.replace(horizon=0.5, plant=plant, noise_std=2.0, seed=3, torque_limit=(80, 40))
    res = simulate(scn, g)
    ref = nr.simulate("nsmc", g.as_dict(), T=0.5, plant=plant.as_dict(),
                      disturbance=scn.disturbance(), torque_limit=(80, 40))  # fmt: skip
    assert_allclose(res.x, ref["x"], rtol=1e-9, atol=1e-9)
    assert np.nanmax(np.abs(res.tau), axis=0) == pytest.approx([80, 40])


@pytest.mark.parametrize("name", ["nsmc-egwo", "pd", "ctlqr"])
def test_c_and_vm_agree(name):
    scn = PAPER.replace(horizon=0.5, switching="tanh", noise_std=1.0)
    c = simulate(scn, preset(name), backend="c")
    vm = simulate(scn, preset(name), backend="vm")
    assert (c.backend, vm.backend) == ("c", "vm")
    assert_allclose(c.x, vm.x, rtol=1e-10, atol=1e-12)
    assert c.J == pytest.approx(vm.J, rel=1e-10)


def test_rk4_tanh_agrees_with_cvodes():
    scn = PAPER.replace(horizon=1.0, switching="tanh", phi=0.2)
    g = preset("nsmc-egwo")
    res = simulate(scn, g)
    cl = laws.closed_loop(laws.LawSpec.for_scenario(scn, "nsmc"))
    par = ca.vertcat(cl.p, cl.arm, cl.plant, cl.cfg, cl.d)
    grid = np.linspace(0, 1.0, 11)
    integ = ca.integrator(
        "ref", "cvodes", {"x": cl.x, "t": cl.t, "p": par, "ode": cl.xdot}, 0.0, grid[1:],
        {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 200000},
    )  # fmt: skip
    arm = ArmParams().as_vector()
    pv = np.concatenate([g.law_vector(), arm, arm, [0.2, math.inf, math.inf], [0, 0]])
    xs = np.array(integ(x0=res.x[0], p=pv)["xf"]).T
    idx = (grid[1:] / scn.dt).round().astype(int)
    assert_allclose(res.x[idx], xs, rtol=1e-6, atol=1e-6)


def test_table1_nsmc_row_diverges_at_1ms_and_not_at_small_dt():
    g = preset("nsmc")
    r = simulate(PAPER.replace(horizon=0.5), g)
    assert r.diverged and r.J == math.inf and not math.isnan(r.J)
    assert 0 < r.t_diverged < 0.01
    assert "stiff" in r.diagnosis and "--dt" in r.diagnosis
    assert np.isnan(r.q[-1]).all()
    small = rollout(PAPER.replace(horizon=0.5, dt=1e-4), g)
    assert not small.diverged and math.isfinite(small.J)


def test_seeded_noise_is_bit_identical_and_seed_matters():
    scn = PAPER.replace(horizon=0.5, noise_std=2.0, seed=11)
    a = rollout(scn, preset("nsmc-egwo"))
    b = rollout(scn, preset("nsmc-egwo"))
    c = rollout(scn.replace(seed=12), preset("nsmc-egwo"))
    assert a.J == b.J
    assert a.J != c.J


@pytest.mark.parametrize(
    "text",
    ["__import__('os').system('true')", "t.real", "lambda t: t", "[t for t in x]", "x + t",
     "sin(t, t)", "open('f')", "t if t else 1", "2**t", "t**1000", "(" * 60 + "t" + ")" * 60,
     "1" * 600, "sin(t)[0]", "t; t", ""],
)  # fmt: skip
def test_reference_expressions_are_data(text):
    with pytest.raises((ExpressionError, ParameterError)):
        PAPER.replace(reference=(text, "sin(t)"))


def test_reference_expression_derivatives():
    scn = PAPER.replace(reference=("0.5*cos(2*t) + t**2", "exp(-t)"), horizon=0.1)
    r = simulate(scn, preset("pd"))
    t = r.t
    assert_allclose(r.qd[:, 0], 0.5 * np.cos(2 * t) + t**2, rtol=1e-14, atol=1e-14)
    assert_allclose(r.dqd[:, 0], -np.sin(2 * t) + 2 * t, rtol=1e-13, atol=1e-13)
    assert_allclose(r.dqd[:, 1], -np.exp(-t), rtol=1e-13)


def test_mu_below_one_is_rejected():
    with pytest.raises(ParameterError, match="mu must be >= 1"):
        Gains("nsmc", mu=0.9)
