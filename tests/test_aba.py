"""The articulated-body algorithm (``models.chain.aba``) against CRBA + solve and Pinocchio.

Layers: internal consistency (ABA equals ``B⁻¹ (τ − C q̇ − G)`` of the composite-rigid-body
mass matrix and Newton–Euler bias, on random 3D chains with prismatic joints, general
origins and armature), an independent implementation (Pinocchio's ``aba`` on the shipped
URDF arms, 1e-12), and the plant's choice of method (the one with fewer SX instructions).
"""

from __future__ import annotations

from importlib.resources import files

import casadi as ca
import numpy as np
import pytest

from armsmc.control import base
from armsmc.models import chain as ch
from armsmc.models.arm import describe

from .test_chain import _random_spatial_chain


def _functions(chain: ch.Chain, armature):
    n = chain.n
    x, tau = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n)
    q, dq = x[:n], x[n:]
    B = ch.mass_matrix(chain, q) + ca.diag(ca.DM(armature))
    crba = base.solve_spd(B, tau - ch.bias(chain, q, dq))
    aba = ch.aba(chain, q, dq, tau, list(armature))
    return ca.Function("crba", [x, tau], [crba]), ca.Function("aba", [x, tau], [aba])


@pytest.mark.parametrize("n, prismatic", [(1, ()), (3, (1,)), (5, (0, 3)), (7, (2,))])
def test_aba_equals_crba_and_solve_on_random_chains(n, prismatic):
    rng = np.random.default_rng(26 + n)
    chain = _random_spatial_chain(n, rng, prismatic=prismatic)
    armature = rng.uniform(0.0, 0.5, n)
    f_crba, f_aba = _functions(chain, armature)
    for _ in range(10):
        x, tau = rng.uniform(-2, 2, 2 * n), rng.uniform(-10, 10, n)
        a, b = np.array(f_aba(x, tau)).ravel(), np.array(f_crba(x, tau)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def test_aba_without_armature_is_the_inverse_of_rnea():
    rng = np.random.default_rng(7)
    chain = _random_spatial_chain(4, rng, prismatic=(2,))
    x, tau = ca.SX.sym("x", 8), ca.SX.sym("tau", 4)
    ddq = ch.aba(chain, x[:4], x[4:], tau)
    back = ca.Function("f", [x, tau], [ch.rnea(chain, x[:4], x[4:], ddq)])
    xv, tv = rng.uniform(-1, 1, 8), rng.uniform(-5, 5, 4)
    np.testing.assert_allclose(np.array(back(xv, tv)).ravel(), tv, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_aba_matches_pinocchio_aba(arm):
    pin = pytest.importorskip("pinocchio")
    d = describe(arm)
    model = pin.buildModelFromUrdf(str(files("armsmc") / "arms" / f"{arm}.urdf"))
    rng = np.random.default_rng(1)
    armature = rng.uniform(0.0, 0.2, d.n)
    model.armature = armature
    data = model.createData()
    chain = d.chain(d.parameters)
    _, f_aba = _functions(chain, armature)
    for _ in range(10):
        q, v, tau = rng.uniform(-3, 3, d.n), rng.uniform(-2, 2, d.n), rng.uniform(-20, 20, d.n)
        ours = np.array(f_aba(np.r_[q, v], tau)).ravel()
        theirs = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12 * np.abs(theirs).max())


@pytest.mark.parametrize("arm", ["planar-rigid-2", "ur5", "panda"])
def test_described_arm_forward_dynamics_agree_and_the_plant_takes_the_cheaper(arm):
    d = describe(arm)
    f = base.arm_functions(arm)
    n = d.n
    x, par, tau = ca.SX.sym("x", 2 * n), ca.SX.sym("p", len(d.parameters)), ca.SX.sym("t", n)
    crba = ca.Function("c", [x, par, tau], [base._crba_accel(x, tau, par, arm)])
    rng = np.random.default_rng(3)
    pv = np.array(list(d.parameters.values())) * rng.uniform(0.8, 1.2, len(d.parameters))
    for _ in range(5):
        xv, tv = rng.uniform(-2, 2, 2 * n), rng.uniform(-10, 10, n)
        a = np.array(f.aba(xv, pv, tv)).ravel()
        b = np.array(crba(xv, pv, tv)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-12 * np.abs(b).max())
    counts = base.forward_method_counts(arm)
    assert set(counts) == {"crba", "aba"}
    cheaper = "aba" if counts["aba"] < counts["crba"] else "crba"
    assert base.forward_method(arm) == cheaper


def test_planar_arms_keep_their_closed_form_plant():
    assert base.forward_method_counts("paper").keys() == {"crba"}
    assert base.forward_method("planar-3") == "crba"
