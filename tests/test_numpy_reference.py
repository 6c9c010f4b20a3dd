"""Tests of the independent NumPy reference simulation (benchmarks/numpy_reference.py)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import numpy_reference as nr  # noqa: E402

ARM = dict(nr.DEFAULT_ARM)
ODD_ARM = {"M1": 1.3, "M2": 0.7, "L1": 0.9, "L2": 1.4, "g": 9.81}


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-2 * np.pi, 2 * np.pi, (n, 2)), rng.normal(0.0, 3.0, (n, 2))


# ------------------------------------------------------------------------------- model


@pytest.mark.parametrize("p", [ARM, ODD_ARM])
def test_inertia_symmetric_positive_definite(p):
    for q, _ in zip(*_random_states(50), strict=True):
        B = nr.inertia(q, p)
        assert np.array_equal(B, B.T)
        assert np.all(np.linalg.eigvalsh(B) > 0)


@pytest.mark.parametrize("p", [ARM, ODD_ARM])
def test_bdot_minus_2c_skew_symmetric(p):
    eps = 1e-6
    for q, dq in zip(*_random_states(50, seed=1), strict=True):
        Bdot = nr.inertia_dot(q, dq, p)
        # the analytic B' agrees with a central difference of B along q'
        Bdot_fd = (nr.inertia(q + eps * dq, p) - nr.inertia(q - eps * dq, p)) / (2 * eps)
        np.testing.assert_allclose(Bdot, Bdot_fd, atol=1e-7)
        N = Bdot - 2.0 * nr.coriolis(q, dq, p)
        np.testing.assert_allclose(N, -N.T, atol=1e-12)


def _kinetic_cartesian(q, dq, p):
    """T = 1/2 M1 |v1|^2 + 1/2 M2 |v2|^2 from the tip positions (independent of B)."""
    M1, M2, L1, L2 = p["M1"], p["M2"], p["L1"], p["L2"]
    vx1 = L1 * np.cos(q[0]) * dq[0]
    vy1 = -L1 * np.sin(q[0]) * dq[0]
    vx2 = vx1 + L2 * np.cos(q[0] + q[1]) * (dq[0] + dq[1])
    vy2 = vy1 - L2 * np.sin(q[0] + q[1]) * (dq[0] + dq[1])
    return 0.5 * M1 * (vx1**2 + vy1**2) + 0.5 * M2 * (vx2**2 + vy2**2)


def _potential_cartesian(q, p):
    M1, M2, L1, L2, g = p["M1"], p["M2"], p["L1"], p["L2"], p["g"]
    y1 = L1 * np.cos(q[0])
    y2 = y1 + L2 * np.cos(q[0] + q[1])
    return M1 * g * y1 + M2 * g * y2


def _grad(fun, v, eps=1e-6):
    out = np.zeros(2)
    for i in range(2):
        dv = np.zeros(2)
        dv[i] = eps
        out[i] = (fun(v + dv) - fun(v - dv)) / (2 * eps)
    return out


@pytest.mark.parametrize("p", [ARM, ODD_ARM])
def test_model_matches_euler_lagrange_numerically(p):
    """B q' = dT/dq', C q' = B' q' - dT/dq and G = dP/dq, all by finite differences of the
    Cartesian T and P: checks B, C (incl. the corrected +h q1'^2 entry) and G."""
    for q, dq in zip(*_random_states(30, seed=2), strict=True):
        B = nr.inertia(q, p)
        np.testing.assert_allclose(
            B @ dq, _grad(lambda v, q=q: _kinetic_cartesian(q, v, p), dq), atol=1e-6
        )
        dT_dq = _grad(lambda v, dq=dq: _kinetic_cartesian(v, dq, p), q)
        Cdq_el = nr.inertia_dot(q, dq, p) @ dq - dT_dq
        np.testing.assert_allclose(nr.coriolis(q, dq, p) @ dq, Cdq_el, atol=1e-6)
        np.testing.assert_allclose(
            nr.gravity(q, p), _grad(lambda v: _potential_cartesian(v, p), q), atol=1e-6
        )
        h = p["M2"] * p["L1"] * p["L2"] * np.sin(q[1])
        expected = [-h * (2 * dq[0] * dq[1] + dq[1] ** 2), h * dq[0] ** 2]
        np.testing.assert_allclose(nr.coriolis(q, dq, p) @ dq, expected, atol=1e-12)


def test_energy_conserved_without_torque():
    """tau = 0: T + P is conserved by RK4 at dt = 1e-4 over 2 s (|dE| <= 1e-9 |E0|).
    (The paper's q0 = (pi, -pi) is an equilibrium, so start elsewhere.)"""
    r = nr.simulate("none", {}, dt=1e-4, T=2.0, q0=(2.5, 1.0), dq0=(3.0, -4.0), arm=ODD_ARM)
    assert not r["diverged"]
    assert np.all(r["tau"] == 0.0)
    E = np.array([nr.energy(x[:2], x[2:], ODD_ARM) for x in r["x"]])
    assert np.max(np.abs(E - E[0])) <= 1e-9 * max(1.0, abs(E[0]))
    assert np.ptp(r["x"][:, 0]) > 1.0  # the arm really moved


# ------------------------------------------------------------------------ closed loop

NSMC_MILD = {"kp1": 20.0, "kd1": 5.0, "kp2": 30.0, "kd2": 4.0, "Ks": 50.0}
NSMC_MILD |= {"gamma": 2.0, "mu": 1.5}
SMC_MILD = {"lam1": 2.0, "lam2": 3.0, "Ks": 20.0}


def _sdot_fd(r, dt):
    s = r["s"]
    return (s[2:] - s[:-2]) / (2 * dt), s[1:-1]


@pytest.mark.parametrize(
    "controller, gains",
    [("smc", SMC_MILD), ("nsmc", NSMC_MILD), ("pdsmc", nr.PRESETS["pdsmc"][1])],
)
def test_decoupled_tanh_sliding_dynamics(controller, gains):
    """Nominal decoupled loop: s' = -K_s tanh(s/phi) (+ K_v d for a constant d)."""
    dt, T, phi = 1e-4, 0.5, 0.5
    N = round(T / dt)
    d = np.array([0.7, -1.1])
    Ke, Kv, *_ = nr.surface_gains(controller, gains)
    Ks = gains["Ks"]
    for dist in (None, np.tile(d, (N, 1))):
        r = nr.simulate(controller, gains, switching="tanh", phi=phi, dt=dt, T=T, disturbance=dist)
        assert not r["diverged"]
        sdot, s = _sdot_fd(r, dt)
        expected = -Ks * np.tanh(s / phi) + (0.0 if dist is None else Kv * d)
        np.testing.assert_allclose(sdot, expected, atol=1e-3 * Ks)
    assert np.min(np.abs(r["s"][-1])) < np.max(np.abs(r["s"][0]))


def test_torque_reaching_sliding_dynamics():
    """'torque' reaching: s' = K_v B^-1 tau_s = -K_s K_v B^-1 w(s) on the nominal loop."""
    dt, T, phi = 1e-4, 0.3, 0.5
    Ke, Kv, *_ = nr.surface_gains("nsmc", NSMC_MILD)
    r = nr.simulate("nsmc", NSMC_MILD, reaching="torque", switching="tanh", phi=phi, dt=dt, T=T)
    sdot, s = _sdot_fd(r, dt)
    for k in range(0, len(s), 97):
        B = nr.inertia(r["x"][k + 1, :2], ARM)
        expected = -NSMC_MILD["Ks"] * Kv * np.linalg.solve(B, np.tanh(s[k] / phi))
        np.testing.assert_allclose(sdot[k], expected, atol=5e-3 * NSMC_MILD["Ks"])


@pytest.mark.parametrize("preset", ["smc", "pdsmc", "nsmc-egwo"])
def test_paper_reaching_drives_s_away(preset):
    """'paper' reaching (tau_s = +K_s sign s): s^T s' > 0 at t = 0; 'decoupled': < 0."""
    controller, gains = nr.PRESETS[preset]
    dt = 1e-6
    for reaching, sign in (("paper", 1.0), ("decoupled", -1.0)):
        r = nr.simulate(controller, gains, reaching=reaching, dt=dt, T=3 * dt)
        s = r["s"]
        sdot0 = (-3 * s[0] + 4 * s[1] - s[2]) / (2 * dt)  # second-order one-sided
        assert sign * float(s[0] @ sdot0) > 0


def test_table1_nsmc_diverges_at_1ms():
    controller, gains = nr.PRESETS["nsmc"]  # kp 200, kd 30, Ks 10, gamma 800, mu 5
    r = nr.simulate(controller, gains, dt=1e-3, T=10.0)
    assert r["diverged"]
    assert 0.0 < r["t_diverged"] <= 0.1  # it blows up within a few steps (t = 0.002 s)
    assert r["J"] == math.inf and not math.isnan(r["J"])
    assert np.all(np.isinf(r["ise"]))
    k = round(r["t_diverged"] / 1e-3)
    assert np.all(np.isnan(r["x"][k + 1 :]))
    r2 = nr.simulate(controller, gains, dt=1e-3, T=10.0, record=False)
    assert r2["diverged"] and r2["t_diverged"] == r["t_diverged"] and r2["J"] == math.inf


def test_table1_nsmc_stable_at_small_dt():
    """gamma mu |e|^(mu-1) / kd ~ 1.3e4 /s at e = pi: RK4 at dt = 1e-5 is stable."""
    controller, gains = nr.PRESETS["nsmc"]
    r = nr.simulate(controller, gains, dt=1e-5, T=0.05, record=False)
    assert not r["diverged"] and math.isnan(r["t_diverged"])
    assert math.isfinite(r["J"])


def test_bound_triggers_divergence():
    r = nr.simulate("none", {}, q0=(1.0, 0.0), T=1.0, bound=1.5)
    assert r["diverged"] and r["J"] == math.inf
    assert np.max(np.abs(r["x"][round(r["t_diverged"] / 1e-3), :])) > 1.5


def test_record_false_matches_record_true_and_pd_torque():
    controller, gains = nr.PRESETS["pd"]
    a = nr.simulate(controller, gains, T=0.5)
    b = nr.simulate(controller, gains, T=0.5, record=False)
    assert a["J"] == b["J"] and b["x"] is None
    assert a["t"].shape == (501,) and a["x"].shape == (501, 4) and a["z"].shape == (501, 2)
    np.testing.assert_allclose(a["J"], np.sqrt(a["z"][-1]).sum())
    # tau at each sample is -kp e - kd e' at that sample
    qd, dqd, _ = nr.paper_reference()
    k = 123
    t = a["t"][k]
    e = a["x"][k, :2] - qd(t)
    de = a["x"][k, 2:] - dqd(t)
    np.testing.assert_allclose(a["tau"][k], -200 * e - 30 * de)
    assert np.all(np.isnan(a["s"]))


def test_torque_limit_saturates():
    controller, gains = nr.PRESETS["pdsmc"]
    free = nr.simulate(controller, gains, T=0.2)
    lim = 0.5 * np.max(np.abs(free["tau"]), axis=0)
    r = nr.simulate(controller, gains, T=0.2, torque_limit=lim)
    assert np.all(np.abs(r["tau"]) <= lim)
    np.testing.assert_allclose(np.max(np.abs(r["tau"]), axis=0), lim)
    assert r["J"] != free["J"]


def test_model_mismatch_changes_result():
    controller, gains = nr.PRESETS["nsmc-egwo"]
    a = nr.simulate(controller, gains, T=0.5, record=False)
    b = nr.simulate(controller, gains, T=0.5, record=False, plant=ODD_ARM)
    assert math.isfinite(b["J"]) and a["J"] != b["J"]


def test_invalid_inputs_rejected():
    g = dict(nr.PRESETS["nsmc"][1], mu=0.5)
    with pytest.raises(ValueError, match="mu"):
        nr.simulate("nsmc", g, T=0.01)
    with pytest.raises(ValueError):
        nr.simulate("pdsmc", nr.PRESETS["pdsmc"][1], reaching="nope", T=0.01)
    with pytest.raises(ValueError):
        nr.simulate("pdsmc", nr.PRESETS["pdsmc"][1], disturbance=np.zeros((3, 2)), T=0.01)
