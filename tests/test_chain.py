"""Serial rigid-body chains (:mod:`armsmc.models.chain`) against independent references.

References: the SymPy Euler–Lagrange ``planar-N`` models (n = 1 … 6; n = 5, 6 are
``slow`` on a cold cache, as in ``test_planar_models``); a 3-joint spatial arm with full
rigid bodies, rotated joint frames and a prismatic joint built here in
``sympy.physics.mechanics`` (Kane's method); and, on a random 7-joint chain, the
properties every correct model has: ``B`` symmetric positive definite, ``q̇ᵀ(Ḃ − 2C)q̇ = 0``,
``RNEA = B q̈ + bias`` (RNEA and CRBA are separate computations) and the energy balance
``Δ(T + V) = ∫ q̇ᵀτ dt`` along an integration.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from armsmc.errors import ParameterError
from armsmc.models import chain as ch
from armsmc.models.arm import load_arm


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q @ np.diag(np.sign(np.diag(R)))
    return Q if np.linalg.det(Q) > 0 else -Q


def _random_inertia(rng: np.random.Generator) -> np.ndarray:
    """A full (non-diagonal) inertia tensor of a real body: principal moments from
    random positive second moments, so the triangle inequality holds strictly."""
    s = rng.uniform(0.01, 0.2, 3)
    moments = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    R = _random_rotation(rng)
    return R @ np.diag(moments) @ R.T


def _random_spatial_chain(n: int, rng: np.random.Generator, prismatic=(2,)) -> ch.Chain:
    joints, links = [], []
    for i in range(n):
        kind = "prismatic" if i in prismatic else "revolute"
        joints.append(
            ch.Joint(
                kind,
                tuple(rng.normal(size=3)),
                tuple(rng.uniform(-0.4, 0.4, 3)),
                tuple(rng.uniform(-np.pi, np.pi, 3)),
                name=f"j{i + 1}",
            )
        )
        links.append(
            ch.Link(
                float(rng.uniform(0.5, 3.0)),
                tuple(rng.uniform(-0.2, 0.2, 3)),
                _random_inertia(rng).tolist(),
                name=f"l{i + 1}",
            )
        )
    return ch.Chain(tuple(joints), tuple(links), tuple(rng.uniform(-3, 3, 2)) + (-9.81,))


# --------------------------------------------------------------------------- (a) planar-N


def _planar_pair(n: int, rng: np.random.Generator):
    M, L, g = rng.uniform(0.3, 3.0, n), rng.uniform(0.2, 1.5, n), float(rng.uniform(1.0, 12.0))
    values = {f"M{k + 1}": M[k] for k in range(n)}
    values.update({f"L{k + 1}": L[k] for k in range(n)}, g=g)
    return ch.casadi_functions(ch.planar_chain(n, M, L, g)), load_arm(
        f"planar-{n}"
    ).with_parameters(**values)


def _check_planar(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(3):
        (fB, fCq, fG), arm = _planar_pair(n, rng)
        for _ in range(4):
            q, dq = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)
            x = np.r_[q, dq]
            B = np.array(fB(x))
            np.testing.assert_allclose(B, arm.mass_matrix(q), rtol=1e-10, atol=1e-12)
            G = np.array(fG(x)).ravel()
            np.testing.assert_allclose(G, arm.gravity(q), rtol=1e-10, atol=1e-10)
            bias = np.array(fCq(x)).ravel() + G
            np.testing.assert_allclose(bias, arm.bias(q, dq), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("n", (1, 2, 3, 4))
def test_planar_chain_matches_the_sympy_planar_model(n):
    _check_planar(n)


@pytest.mark.slow
@pytest.mark.parametrize("n", (5, 6))
def test_planar_chain_matches_the_sympy_planar_model_slow(n):
    _check_planar(n)


def test_planar_chain_sign_convention():
    """Upright is an equilibrium and a tilt to +q falls further (G < 0), as in planar."""
    fB, fCq, fG = ch.casadi_functions(ch.planar_chain(1, [2.0], [0.5], 9.0))
    assert float(fG([0.0, 0.0])) == pytest.approx(0.0, abs=1e-15)
    assert float(fG([0.1, 0.0])) == pytest.approx(-2.0 * 9.0 * 0.5 * np.sin(0.1), rel=1e-14)


# --------------------------------------------------------------------------- (b) spatial arm


def _spatial3(rng: np.random.Generator) -> ch.Chain:
    """Three joints: a revolute about a rotated axis, a revolute, a prismatic; every
    origin with an offset and an rpy rotation, every link a full rigid body."""
    return _random_spatial_chain(3, rng, prismatic=(1,))


def _vec(frame, comps):
    """The vector with components ``comps`` in ``frame``."""
    x, y, z = (sp.Float(c) for c in comps)
    return x * frame.x + y * frame.y + z * frame.z


def _kane_reference(chain: ch.Chain):
    """``M(q) u̇ = f(q, u)`` of the chain with no joint forces, by Kane's method in
    ``sympy.physics.mechanics`` (frames by its body-fixed rotations, not this module's)."""
    import sympy.physics.mechanics as me

    n = chain.n
    q = me.dynamicsymbols(f"q1:{n + 1}")
    u = me.dynamicsymbols(f"u1:{n + 1}")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    parent_frame, parent_pt = N, O
    bodies, loads = [], []
    gvec = _vec(N, chain.gravity)
    for i, (joint, link) in enumerate(zip(chain.joints, chain.links, strict=True)):
        J = me.ReferenceFrame(f"J{i}")
        roll, pitch, yaw = (sp.Float(a) for a in joint.origin_rpy)
        J.orient_body_fixed(parent_frame, (yaw, pitch, roll), "zyx")
        Jo = parent_pt.locatenew(
            f"Jo{i}",
            _vec(parent_frame, joint.origin_xyz),
        )
        ax = _vec(J, joint.axis)
        Jo.v2pt_theory(parent_pt, N, parent_frame)  # fixed in the parent link
        if joint.kind == "revolute":
            Lf = me.ReferenceFrame(f"L{i}")
            Lf.orient_axis(J, ax, q[i])
            Lo = Jo
        else:
            Lf = J
            Lo = Jo.locatenew(f"Lo{i}", q[i] * ax)
            Lo.set_vel(J, q[i].diff(me.dynamicsymbols._t) * ax)
            Lo.v1pt_theory(Jo, N, J)
        com = Lo.locatenew(f"C{i}", _vec(Lf, link.com))
        com.v2pt_theory(Lo, N, Lf)
        I = link.inertia
        dyad = me.inertia(
            Lf, *(sp.Float(I[k][k]) for k in range(3)), sp.Float(I[0][1]), sp.Float(I[1][2]),
            sp.Float(I[2][0]),
        )  # fmt: skip
        mass = sp.Float(link.mass)
        bodies.append(me.RigidBody(f"B{i}", com, Lf, mass, (dyad, com)))
        loads.append((com, mass * gvec))
        parent_frame, parent_pt = Lf, Lo
    kd = [q[i].diff(me.dynamicsymbols._t) - u[i] for i in range(n)]
    km = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=kd)
    km.kanes_equations(bodies, loads)
    Mm = km.mass_matrix
    f = km.forcing
    return sp.lambdify([q, u], Mm, cse=True), sp.lambdify([q, u], f, cse=True)


def test_spatial_arm_matches_sympy_mechanics():
    rng = np.random.default_rng(7)
    chain = _spatial3(rng)
    assert [j.kind for j in chain.joints] == ["revolute", "prismatic", "revolute"]
    fM, ff = _kane_reference(chain)
    fB, fCq, fG = ch.casadi_functions(chain)
    for _ in range(5):
        q, dq = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.0, 2.0, 3)
        x = np.r_[q, dq]
        M_ref = np.array(fM(list(q), list(dq)).tolist(), dtype=float)
        f_ref = np.array(ff(list(q), list(dq)).tolist(), dtype=float).ravel()
        np.testing.assert_allclose(np.array(fB(x)), M_ref, rtol=1e-9, atol=1e-12)
        bias = np.array(fCq(x) + fG(x)).ravel()
        np.testing.assert_allclose(-bias, f_ref, rtol=1e-9, atol=1e-10)
        # and the gravity part alone: the forcing at rest
        g_ref = np.array(ff(list(q), [0.0] * 3).tolist(), dtype=float).ravel()
        np.testing.assert_allclose(-np.array(fG(x)).ravel(), g_ref, rtol=1e-9, atol=1e-10)


# --------------------------------------------------------------------------- (c) properties


@pytest.fixture(scope="module")
def seven():
    rng = np.random.default_rng(2024)
    chain = _random_spatial_chain(7, rng, prismatic=(3,))
    n = chain.n
    x = ca.SX.sym("x", 2 * n)
    ddq = ca.SX.sym("ddq", n)
    q, dq = x[:n], x[n:]
    B = ch.mass_matrix(chain, q)
    b = ch.bias(chain, q, dq)
    G = ch.gravity(chain, q)
    Bdot = ca.jtimes(B, q, dq)  # Ḃ = Σ ∂B/∂q_k q̇_k by AD
    # Lagrange with T = ½ q̇ᵀ B q̇: C q̇ = Ḃ q̇ − ½ ∂(q̇ᵀ B q̇)/∂q (B from CRBA, C q̇ from RNEA)
    lagrange = ca.mtimes(Bdot, dq) - 0.5 * ca.gradient(ca.mtimes([dq.T, B, dq]), q)
    f = {
        "B": ca.Function("B", [x], [B]),
        "passivity": ca.Function(
            "p", [x], [ca.mtimes([dq.T, Bdot, dq]), 2 * ca.dot(dq, b - G), ca.mtimes([dq.T, B, dq])]
        ),
        "lagrange": ca.Function("l", [x], [b - G, lagrange]),
        "rnea": ca.Function("r", [x, ddq], [ch.rnea(chain, q, dq, ddq), ca.mtimes(B, ddq) + b]),
    }
    return chain, f, rng


def test_seven_joint_mass_matrix_is_symmetric_positive_definite(seven):
    chain, f, rng = seven
    for _ in range(10):
        B = np.array(f["B"](rng.uniform(-np.pi, np.pi, 14)))
        np.testing.assert_allclose(B, B.T, rtol=0, atol=1e-13 * np.abs(B).max())
        assert np.linalg.eigvalsh(B).min() > 0


def test_seven_joint_passivity(seven):
    """``q̇ᵀ Ḃ q̇ = 2 q̇ᵀ (C q̇)`` with ``Ḃ`` by AD and ``C q̇ = bias − G``."""
    chain, f, rng = seven
    for _ in range(10):
        x = np.r_[rng.uniform(-np.pi, np.pi, 7), rng.uniform(-3, 3, 7)]
        lhs, rhs, scale = (float(v) for v in f["passivity"](x))
        assert abs(lhs) > 1e-3 * scale  # not trivially zero
        assert lhs == pytest.approx(rhs, rel=1e-10, abs=1e-12 * scale)


def test_seven_joint_coriolis_is_the_lagrangian_of_the_mass_matrix(seven):
    """``C q̇`` (RNEA) equals ``Ḃ q̇ − ½ ∂(q̇ᵀ B q̇)/∂q`` with ``B`` from CRBA and AD: this
    sees also the power-neutral terms (gyroscopic ``ω × Iω``) the passivity check cannot."""
    chain, f, rng = seven
    for _ in range(10):
        x = np.r_[rng.uniform(-np.pi, np.pi, 7), rng.uniform(-3, 3, 7)]
        cq, ref = (np.array(v).ravel() for v in f["lagrange"](x))
        np.testing.assert_allclose(cq, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_seven_joint_rnea_equals_crba_plus_bias(seven):
    chain, f, rng = seven
    for _ in range(10):
        x = np.r_[rng.uniform(-np.pi, np.pi, 7), rng.uniform(-3, 3, 7)]
        a = rng.uniform(-5, 5, 7)
        tau, ref = (np.array(v).ravel() for v in f["rnea"](x, a))
        np.testing.assert_allclose(tau, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_seven_joint_energy_balance(seven):
    """With a constant torque ``τ`` the work is ``τᵀ (q(T) − q(0))``, so along an RK4
    integration ``Δ(T + V) = τᵀ Δq`` (RK4 error at dt = 1 ms is far below the tolerance)."""
    chain, _, rng = seven
    n = chain.n
    x = ca.SX.sym("x", 2 * n)
    tau = ca.SX.sym("tau", n)
    q, dq = x[:n], x[n:]
    acc = ca.solve(ch.mass_matrix(chain, q), tau - ch.bias(chain, q, dq))
    f = ca.Function("f", [x, tau], [ca.vertcat(dq, acc)])
    E = ca.Function("E", [x], [ch.kinetic_energy(chain, q, dq) + ch.potential_energy(chain, q)])
    h = 1e-3
    k1 = f(x, tau)
    k2 = f(x + h / 2 * k1, tau)
    k3 = f(x + h / 2 * k2, tau)
    k4 = f(x + h * k3, tau)
    step = ca.Function("step", [x, tau], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    x0 = np.r_[rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 1, n)]
    u = rng.uniform(-3, 3, n)
    xs = ca.DM(x0)
    for _ in range(300):
        xs = step(xs, u)
    xs = np.array(xs).ravel()
    dE = float(E(xs)) - float(E(x0))
    work = float(u @ (xs[:n] - x0[:n]))
    assert abs(work) > 1e-2  # the torque did work
    assert dE == pytest.approx(work, rel=1e-6, abs=1e-8)
    # and the kinetic energy from link velocities is ½ q̇ᵀ B q̇
    Bv = np.array(ca.Function("B", [x], [ch.mass_matrix(chain, q)])(xs))
    T = float(ca.Function("T", [x], [ch.kinetic_energy(chain, q, dq)])(xs))
    assert T == pytest.approx(0.5 * xs[n:] @ Bv @ xs[n:], rel=1e-12)


def test_symbolic_parameters_stay_symbolic():
    """A mass and a length given as SX: the functions take them as a second input and
    agree with the numeric chain."""
    m2, l1 = ca.SX.sym("m2"), ca.SX.sym("l1")
    sym = ch.planar_chain(2, [1.5, m2], [l1, 0.7], 9.81)
    num = ch.planar_chain(2, [1.5, 2.5], [0.4, 0.7], 9.81)
    fs = ch.casadi_functions(sym, ca.vertcat(m2, l1))
    fn = ch.casadi_functions(num)
    x = [0.3, -1.1, 0.8, 2.0]
    for a, b in zip(fs, fn, strict=True):
        np.testing.assert_allclose(np.array(a(x, [2.5, 0.4])), np.array(b(x)), rtol=1e-14)


# --------------------------------------------------------------------------- (d) validation


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: ch.Joint("revolute", (0, 0, 0), name="j3"), ("j3", "axis", "non-zero")),
        (lambda: ch.Joint("ball", (0, 0, 1), name="j1"), ("j1", "kind")),
        (lambda: ch.Joint("revolute", (0, 1), name="j2"), ("j2", "axis", "3 numbers")),
        (
            lambda: ch.Joint("revolute", (0, 0, 1), (0, 0, float("nan")), name="j2"),
            ("j2", "origin_xyz[2]", "finite"),
        ),  # fmt: skip
        (lambda: ch.Link(-1.0, name="l2"), ("l2", "mass", ">= 0")),
        (lambda: ch.Link(0.0, (0, 0, 0), np.eye(3), name="l4"), ("l4", "mass 0")),
        (
            lambda: ch.Link(1.0, (0, 0, 0), np.diag([1.0, -0.1, 1.0]), name="l5"),
            ("l5", "inertia", "positive semi-definite"),
        ),  # fmt: skip
        (
            lambda: ch.Link(1.0, (0, 0, 0), np.diag([0.1, 0.1, 1.0]), name="l6"),
            ("l6", "triangle"),
        ),  # fmt: skip
        (
            lambda: ch.Link(1.0, (0, 0, 0), [[1, 0.2, 0], [0, 1, 0], [0, 0, 1]], name="l7"),
            ("l7", "symmetric"),
        ),  # fmt: skip
        (lambda: ch.Link(1.0, (0, 0, 0), [[1, 0], [0, 1]], name="l8"), ("l8", "3x3")),
        (lambda: ch.Link(1.0, (0, 0), name="l9"), ("l9", "com")),
        (lambda: ch.Chain((ch.Joint(),), ()), ("chain", "1 joints need 1 links")),
        (lambda: ch.Chain((), ()), ("chain", "at least one joint")),
        (lambda: ch.Chain((ch.Joint(),), (ch.Link(1.0),), (0, -9.81)), ("gravity", "3 numbers")),
        (lambda: ch.Chain((ch.Joint(), "x"), (ch.Link(1.0), ch.Link(1.0))), ("joints[1]",)),
        (lambda: ch.planar_chain(3, [1, 1], [1, 1, 1]), ("planar", "3 masses")),
    ],
)
def test_validation_errors_name_the_element(make, words):
    with pytest.raises(ParameterError) as err:
        make()
    for w in words:
        assert w in str(err.value)


def test_axis_is_normalised_and_good_inputs_pass():
    j = ch.Joint("prismatic", (0, 3, 4))
    assert j.axis == pytest.approx((0.0, 0.6, 0.8))
    # a point mass and a massless link are allowed; so is a flat (rod-like) body
    ch.Link(2.0)
    ch.Link(0.0)
    ch.Link(1.0, (0, 0, 0), np.diag([0.5, 0.5, 0.0]))
