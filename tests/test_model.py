"""The derived model: closed-form facts, an independent derivation, an independent
rigid-body computation, energy conservation, the Appendix A check and the export."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from numpy.testing import assert_allclose

from armsmc.cli.main import main
from armsmc.errors import ParameterError
from armsmc.models import paper as model
from armsmc.models.symcas import matrix_to_casadi, to_casadi
from armsmc.params import ArmParams

RNG = np.random.default_rng(20261212)


def random_point(rng=RNG):
    q = rng.uniform(-np.pi, np.pi, 2)
    dq = rng.uniform(-5, 5, 2)
    par = dict(
        M1=rng.uniform(0.2, 5),
        M2=rng.uniform(0.2, 5),
        L1=rng.uniform(0.2, 2),
        L2=rng.uniform(0.2, 2),
        g=rng.uniform(0, 20),
    )
    return q, dq, par


def numeric(m: model.ArmModel):
    s = m.syms
    args = [s[n] for n in model.STATE_NAMES + model.PARAM_NAMES]
    f = sp.lambdify(args, [m.B, m.C, m.G], "numpy")

    def ev(q, dq, par):
        B, C, G = f(*q, *dq, *(par[n] for n in model.PARAM_NAMES))
        return np.array(B, float), np.array(C, float), np.array(G, float).ravel()

    return ev


@pytest.fixture(scope="module")
def m():
    return model.derive()


def test_mechanics_derivation_agrees(m):
    """sympy.physics.mechanics.LagrangesMethod, set up independently, gives B and Cq̇ + G."""
    from sympy.physics import mechanics as me

    s = m.syms
    M1, M2, L1, L2, g = (s[n] for n in model.PARAM_NAMES)
    th1, th2 = me.dynamicsymbols("th1 th2")
    dth1, dth2 = me.dynamicsymbols("th1 th2", 1)
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    A = N.orientnew("A", "Axis", [-th1, N.z])  # clockwise angle from the vertical
    Bf = A.orientnew("B", "Axis", [-th2, N.z])
    P1 = O.locatenew("P1", L1 * A.y)
    P2 = P1.locatenew("P2", L2 * Bf.y)
    P1.v2pt_theory(O, N, A)
    P2.v2pt_theory(P1, N, Bf)
    p1 = me.Particle("p1", P1, M1)
    p2 = me.Particle("p2", P2, M2)
    p1.potential_energy = M1 * g * P1.pos_from(O).dot(N.y)
    p2.potential_energy = M2 * g * P2.pos_from(O).dot(N.y)
    Lag = me.Lagrangian(N, p1, p2)
    lm = me.LagrangesMethod(Lag, [th1, th2])
    lm.form_lagranges_equations()
    sub = {dth1: s["dq1"], dth2: s["dq2"]}
    sub2 = {th1: s["q1"], th2: s["q2"]}
    Mm = sp.simplify(lm.mass_matrix.subs(sub).subs(sub2))
    forcing = sp.simplify(lm.forcing.subs(sub).subs(sub2))  # = -(C q̇ + G)
    assert sp.simplify(Mm - m.B) == sp.zeros(2, 2)
    assert sp.simplify(forcing + m.Cqdot + m.G) == sp.zeros(2, 1)


def independent_inverse_dynamics(q, dq, ddq, par):
    """τ from d'Alembert's principle on the two point masses (no Lagrangian, no SymPy)."""
    M1, M2, L1, L2, g = (par[n] for n in model.PARAM_NAMES)
    q1, q2 = q
    a12 = q1 + q2
    # positions p = (L sin, L cos); Jacobians ∂p/∂q and accelerations a = J q̈ + J̇ q̇
    J1 = np.array([[L1 * np.cos(q1), 0.0], [-L1 * np.sin(q1), 0.0]])
    J2 = J1 + np.array(
        [[L2 * np.cos(a12), L2 * np.cos(a12)], [-L2 * np.sin(a12), -L2 * np.sin(a12)]]
    )
    w1, w12 = dq[0], dq[0] + dq[1]
    acc1 = J1 @ ddq + np.array([-L1 * np.sin(q1) * w1**2, -L1 * np.cos(q1) * w1**2])
    acc2 = J2 @ ddq + np.array(
        [
            -L1 * np.sin(q1) * w1**2 - L2 * np.sin(a12) * w12**2,
            -L1 * np.cos(q1) * w1**2 - L2 * np.cos(a12) * w12**2,
        ]
    )
    grav = np.array([0.0, g])
    return J1.T @ (M1 * (acc1 + grav)) + J2.T @ (M2 * (acc2 + grav))


def test_exported_json_agrees_with_independent_rigid_body_computation(repo_root):
    """symbolic/arm2dof.json, parsed back, gives the torques of a d'Alembert computation."""
    data = model.load_json(repo_root / "symbolic" / "arm2dof.json")
    s = model.symbols()
    args = [s[n] for n in model.STATE_NAMES + model.PARAM_NAMES]
    f = sp.lambdify(args, [data["B"], data["Cqdot"], data["G"]], "numpy")
    for _ in range(200):
        q, dq, par = random_point()
        ddq = RNG.uniform(-10, 10, 2)
        B, Cq, G = (np.array(x, float) for x in f(*q, *dq, *(par[n] for n in model.PARAM_NAMES)))
        tau = B @ ddq + Cq.ravel() + G.ravel()
        assert_allclose(tau, independent_inverse_dynamics(q, dq, ddq, par), rtol=1e-10, atol=1e-9)


def test_B_spd_and_skew_symmetry(m):
    s = m.syms
    Bdot = sp.diff(m.B, s["q1"]) * s["dq1"] + sp.diff(m.B, s["q2"]) * s["dq2"]
    S = sp.simplify(Bdot - 2 * m.C)
    assert sp.simplify(S + S.T) == sp.zeros(2, 2)
    ev = numeric(m)
    for _ in range(100):
        q, dq, par = random_point()
        B, _, _ = ev(q, dq, par)
        assert_allclose(B, B.T, rtol=0, atol=0)
        assert np.all(np.linalg.eigvalsh(B) > 0)


def test_energy_conserved_without_torque(m):
    """τ = 0: RK4 at dt = 1e-4 over 2 s keeps T + P constant to 1e-9 relative."""
    ev = numeric(m)
    par = ArmParams().as_dict()
    s = m.syms
    energy = sp.lambdify([s[n] for n in model.STATE_NAMES + model.PARAM_NAMES], m.T + m.P)

    def f(x):
        B, C, G = ev(x[:2], x[2:], par)
        return np.concatenate([x[2:], np.linalg.solve(B, -C @ x[2:] - G)])

    x = np.array([0.3, -0.4, 1.0, -0.5])
    E0 = energy(*x, *par.values())
    dt = 1e-4
    for _ in range(20000):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(energy(*x, *par.values()) - E0) / abs(E0) < 1e-9


def test_appendix_a_reports_exactly_the_wrong_term(m):
    rows = model.compare_appendix_a(m)
    assert [r["term"] for r in rows if not r["matches"]] == ["Cqdot2"]
    bad = next(r for r in rows if r["term"] == "Cqdot2")
    s = m.syms
    # The correct term is +M2 L1 L2 sin q2 q̇1².
    assert (
        sp.simplify(
            sp.sympify(bad["derived"], locals=s)
            - s["M2"] * s["L1"] * s["L2"] * sp.sin(s["q2"]) * s["dq1"] ** 2
        )
        == 0
    )


def test_appendix_comparison_can_fail_and_pass(m):
    """The comparison is a real test: a corrected printout matches, an altered one does not."""
    printed = model.appendix_a()
    printed["Cqdot2"] = derived = model.derived_terms(m)["Cqdot2"]
    assert derived is not None
    assert all(r["matches"] for r in model.compare_appendix_a(m, printed))
    printed["G2"] = printed["G2"] * 2
    assert [r["term"] for r in model.compare_appendix_a(m, printed) if not r["matches"]] == ["G2"]


def test_casadi_translation_matches_sympy(m):
    s = m.syms
    names = model.STATE_NAMES + model.PARAM_NAMES
    X = {n: ca.SX.sym(n) for n in names}
    env = {s[n]: X[n] for n in names}
    fB = ca.Function("B", [X[n] for n in names], [matrix_to_casadi(m.B, env)])
    fCq = ca.Function("Cq", [X[n] for n in names], [matrix_to_casadi(m.Cqdot, env)])
    fG = ca.Function("G", [X[n] for n in names], [matrix_to_casadi(m.G, env)])
    ev = numeric(m)
    for _ in range(200):
        q, dq, par = random_point()
        vals = [*q, *dq, *(par[n] for n in model.PARAM_NAMES)]
        B, C, G = ev(q, dq, par)
        assert_allclose(np.array(fB(*vals)), B, rtol=1e-13, atol=1e-13)
        assert_allclose(np.array(fCq(*vals)).ravel(), C @ dq, rtol=1e-12, atol=1e-12)
        assert_allclose(np.array(fG(*vals)).ravel(), G, rtol=1e-13, atol=1e-13)


def test_translation_rejects_unknown_nodes():
    x = sp.Symbol("x")
    with pytest.raises(ParameterError, match="cannot translate"):
        to_casadi(sp.gamma(x), {x: ca.SX.sym("x")})
    with pytest.raises(ParameterError, match="no CasADi value"):
        to_casadi(sp.sin(x), {})


def test_translation_of_powers_and_functions():
    x = sp.Symbol("x")
    X = ca.SX.sym("x")
    expr = sp.sqrt(x) + x**-1 + x**3 + x ** sp.Rational(3, 2) + sp.tanh(x) + sp.Abs(-x) + sp.exp(x)
    f = ca.Function("f", [X], [to_casadi(expr, {x: X})])
    for v in (0.3, 1.7, 4.0):
        assert float(f(v)) == pytest.approx(float(expr.subs(x, v)), rel=1e-14)


@pytest.mark.parametrize(
    "field,value",
    [("M1", 0.0), ("M2", -1.0), ("L1", math.inf), ("L2", math.nan), ("g", -9.81), ("M1", "heavy")],
)
def test_bad_arm_parameters_name_the_field(field, value):
    with pytest.raises(ParameterError, match=rf"arm\.{field}"):
        ArmParams(**{field: value})


def test_symbolic_files_are_fresh(repo_root):
    assert model.check_symbolic(repo_root / "symbolic") == []


def test_json_format(repo_root):
    data = json.loads((repo_root / "symbolic" / "arm2dof.json").read_text())
    assert set(data["symbols"]) == set(model.STATE_NAMES + model.PARAM_NAMES)
    s = model.symbols()
    allowed = set(s.values())
    for key in ("B", "C"):
        for row in data[key]:
            for entry in row:
                assert sp.sympify(entry, locals=s).free_symbols <= allowed
    for key in ("G", "Cqdot"):
        for entry in data[key]:
            assert sp.sympify(entry, locals=s).free_symbols <= allowed


def test_cli_derive_check_and_json(tmp_path, capsys):
    out = tmp_path / "sym"
    assert main(["derive", "--check", "--out", str(out)]) == 1
    assert main(["derive", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [r["term"] for r in res["mismatches"]] == ["Cqdot2"]
    assert main(["derive", "--check", "--out", str(out)]) == 0
    (out / "arm2dof.md").write_text("edited by hand\n")
    assert main(["derive", "--check", "--out", str(out)]) == 1


def test_cli_bad_input_is_one_line_exit_2(capsys):
    assert main(["derive", "--no-such-option"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--no-such-option" in err[0]


def test_cached_derivation_is_the_derivation(tmp_path, monkeypatch):
    """The cache returns exactly what SymPy derives; a corrupted cache file is ignored."""
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path))
    model.derive.cache_clear()
    try:
        first = model.derive()  # derives and writes the cache
        files = list(tmp_path.glob("model-*.json"))
        assert len(files) == 1
        model.derive.cache_clear()
        cached = model.derive()
        fresh = model.derive_uncached()
        for a, b in ((cached.B, fresh.B), (cached.C, fresh.C), (cached.G, fresh.G)):
            assert a == b  # structurally identical, not just equal after simplification
        assert cached.T == fresh.T and cached.P == fresh.P and first.B == fresh.B
        data = json.loads(files[0].read_text())
        data["model"]["G"][1] = sp.srepr(sp.Integer(0))  # tampered: hash no longer matches
        files[0].write_text(json.dumps(data))
        model.derive.cache_clear()
        assert model.derive().G == fresh.G
    finally:
        model.derive.cache_clear()
