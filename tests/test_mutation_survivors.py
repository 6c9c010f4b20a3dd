"""Tests for the mutations that survived the suite (issue 22, item 8).

Each test fails with the mutation named in its docstring applied to the source and passes
without it (checked by hand when the test was written; see the CHANGELOG). The one-sided
branch and bound belongs to another issue and is not here.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import OptimizeResult

from armsmc.control.scenario import PAPER, preset
from armsmc.errors import ParameterError

SHIPPED = Path(__file__).resolve().parents[1] / "src" / "armsmc" / "arms"

# --------------------------------------------------------------------------- the polish

BOX = [(1.0, 500.0), (-5.0, 5.0)]


def _quadratic(seen: list):
    """J = (x1 − 250)² / 100 + 3 (x2 − 2)² and its gradient, recording every point."""
    c = np.array([0.01, 3.0])
    x0 = np.array([250.0, 2.0])

    def fun_grad(x):
        seen.append(np.array(x, float))
        return float(np.sum(c * (x - x0) ** 2)), 2 * c * (x - x0)

    return fun_grad


def test_polish_never_evaluates_outside_the_box(monkeypatch):
    """Mutation: ``x = lo + u * width`` (no clip of the local method's point to [0, 1]).
    Whatever point the local method proposes, the objective is evaluated inside the box."""
    from armsmc.tuning import polish as P

    def wild(f, u0, **kw):  # a local method that steps outside its bounds
        for u in (u0, u0 - 2.0, u0 + 2.0, np.array([1.0 + 1e-9, -1e-9])):
            f(np.asarray(u, float))
        return OptimizeResult(message="stub")

    monkeypatch.setattr(P, "sp_minimize", wild)
    seen: list = []
    r = P.polish(_quadratic(seen), [10.0, 0.0], BOX, budget=100, cost=1)
    lo, hi = np.array(BOX).T
    assert len(seen) == 4
    for x in seen:
        assert np.all(x >= lo) and np.all(x <= hi), x
    assert np.all(r.x >= lo) and np.all(r.x <= hi)


def test_polish_gradient_follows_the_chain_rule_of_the_box_scaling(monkeypatch):
    """Mutation: the gradient in the scaled coordinates ``u`` multiplied by ``1/width``
    instead of ``width``. The gradient handed to L-BFGS-B is the derivative of the value it
    is handed, in ``u`` (central differences)."""
    from armsmc.tuning import polish as P

    got = {}

    def probe(f, u0, **kw):
        got["J"], got["g"] = f(u0)
        h = 1e-6
        got["fd"] = np.array(
            [(f(u0 + h * e)[0] - f(u0 - h * e)[0]) / (2 * h) for e in np.eye(len(u0))]
        )
        return OptimizeResult(message="stub")

    monkeypatch.setattr(P, "sp_minimize", probe)
    P.polish(_quadratic([]), [100.0, -1.0], BOX, budget=100, cost=1)
    assert_allclose(got["g"], got["fd"], rtol=1e-6)


def test_polish_reaches_the_minimum_of_a_badly_scaled_quadratic():
    """The real L-BFGS-B on the box-scaled problem (widths 499 and 10) finds the minimum."""
    from armsmc.tuning.polish import polish

    seen: list = []
    r = polish(_quadratic(seen), [10.0, -4.0], BOX, budget=60, cost=1)
    assert_allclose(r.x, [250.0, 2.0], rtol=1e-5, atol=1e-6)
    lo, hi = np.array(BOX).T
    assert all(np.all(x >= lo) and np.all(x <= hi) for x in seen)


# --------------------------------------------------------------------------- the step


def test_divergence_latch_checks_the_torque_of_every_rk4_stage():
    """Mutation: only the first stage's torque (``for k in (k1,)``) is checked. The reference
    ``sqrt(|t − 0.0005|)`` has a NaN derivative at the middle of the first step: the torque
    of stages 2 and 3 is NaN while stage 1's and 4's are finite; the torque limit clips the
    NaN to a finite torque, so only the stage checks can latch the step."""
    from armsmc.control.laws import LawSpec, closed_loop
    from armsmc.sim.codegen import StateLayout, step_function

    scn = PAPER.replace(reference=("sqrt(abs(t - 0.0005))", "0"), torque_limit=(50.0, 50.0))
    spec = LawSpec.for_scenario(scn, "nsmc")
    assert not spec.nominal_plant
    g = preset("nsmc-egwo").law_vector()
    arm = scn.arm.as_vector()
    cfg = [scn.phi, 50.0, 50.0]
    x0 = [0.1, 0.0, 0.0, 0.0]
    cl = closed_loop(spec)
    tau_raw = ca.Function("tau", [cl.x, cl.t, cl.p, cl.arm, cl.cfg], [cl.tau_raw])
    for t, finite in ((0.0, True), (0.0005, False), (0.001, True)):
        tau = np.array(tau_raw(x0, t, g, arm, cfg), float).ravel()
        assert np.all(np.isfinite(tau)) == finite, (t, tau)
    lay = StateLayout(2)
    X = np.zeros(lay.size)
    X[:4] = x0
    Xn = np.array(step_function(spec)(X, g, arm, arm, cfg, [1e-3, 1e6], [0.0, 0.0, 0.0]), float)
    assert Xn[lay.flag, 0] == 1.0 and Xn[lay.t_div, 0] == pytest.approx(1e-3)
    assert_allclose(Xn[:4, 0], x0)  # frozen


@pytest.mark.parametrize("backend", ["c", "vm"])
def test_nominal_library_refuses_a_limit_on_the_last_joint_alone(backend):
    """Mutation: the guard of the specialised (nominal-plant) library loops over the limits
    of joints 1 … n−1 only (``i < AS_NJ`` in the driver; ``cfg[1:n]`` in the VM). A torque
    limit on the last joint alone must give NaN, never a run of the wrong model."""
    from armsmc.sim import codegen
    from armsmc.sim.simulate import _inputs, library

    scn = PAPER.replace(horizon=0.05)
    if backend == "c" and codegen.compiler() is None:
        pytest.skip("no C compiler")
    lib = library(scn, "nsmc", backend=backend)
    assert lib.key.spec.nominal_plant and lib.backend == backend
    x0, p, arm, plant, cfg, sc, U = _inputs(scn, preset("nsmc-egwo"), None)
    assert np.isfinite(lib.call("armsmc_rollout", x0, p, arm, plant, cfg, sc, U)[0]).all()
    for lim in ([math.inf, 40.0], [40.0, math.inf]):
        out = lib.call("armsmc_rollout", x0, p, arm, plant, [cfg[0], *lim], sc, U)
        assert np.isnan(out[0]).all() and np.isnan(out[4]).all(), lim


# --------------------------------------------------------------------------- arms


def _arm_toml(tmp_path: Path, name: str, edit) -> str:
    text = (SHIPPED / "planar-rigid-2.toml").read_text(encoding="utf-8")
    text = text.replace('name = "planar-rigid-2"', f'name = "{name}"')
    path = tmp_path / f"{name}.toml"
    path.write_text(edit(text), encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("joint", [1, 2])
def test_velocity_limit_report_names_joints_from_one(joint, tmp_path, capsys):
    """Mutation: ``velocity_limit_exceeded`` lists 0-based joints (``i`` for ``i + 1``)."""
    from armsmc.control.scenario import default_scenario
    from armsmc.sim.simulate import simulate

    def edit(text):
        head, sep, rest = text.partition(f'name = "q{joint}"\n')
        return head + sep + "velocity_limit = 0.001\n" + rest

    key = _arm_toml(tmp_path, f"vlim{joint}", edit)
    scn = default_scenario(key).replace(horizon=0.2)
    res = simulate(scn, preset("pd"), backend="vm")
    m = res.summary()
    assert m["velocity_limit"] == [0.001 if j == joint else None for j in (1, 2)]
    assert m["velocity_limit_exceeded"] == [joint]
    assert m["peak_velocity"][joint - 1] > 0.001


def test_coulomb_friction_alone_is_friction(tmp_path):
    """Mutation: ``has_friction`` looks at the viscous coefficients only."""
    from armsmc.models.arm import has_friction, load_arm

    key = _arm_toml(tmp_path, "coulomb-only", lambda t: t.replace("viscous = 0.1", "viscous = 0.0"))
    arm = load_arm(key)
    assert has_friction(key) and arm.description.has_friction
    assert arm.friction_function() is not None
    assert_allclose(arm.friction([1.0, -1.0]), [0.2 * np.tanh(100.0), -0.2 * np.tanh(100.0)])
    assert not has_friction(
        _arm_toml(
            tmp_path,
            "frictionless",
            lambda t: t.replace("coulomb = 0.2", "coulomb = 0.0").replace(
                "viscous = 0.1", "viscous = 0.0"
            ),
        )  # fmt: skip
    )


def test_derivation_crosscheck_perturbs_the_parameters(monkeypatch):
    """Mutation: ``compare`` evaluates every sample at the nominal parameters. A derivation
    that ignores its parameter input (here: the Lagrangian's, frozen at the nominal values)
    agrees there, and must be caught at the perturbed ones."""
    from armsmc.models import crosscheck
    from armsmc.models.arm import describe
    from armsmc.models.description import ArmDescription

    desc = describe("planar-rigid-2")
    good = desc.lagrangian_functions()
    nominal = [desc.parameters[k] for k in desc.param_names]
    x, par = ca.SX.sym("x", 2 * desc.n), ca.SX.sym("par", len(nominal))
    frozen = tuple(ca.Function(f.name(), [x, par], [f(x, nominal)]) for f in good)
    assert crosscheck.compare("planar-rigid-2", samples=6)["agree"]
    monkeypatch.setattr(ArmDescription, "lagrangian_functions", lambda self: frozen)
    rep = crosscheck.compare("planar-rigid-2", samples=6)
    assert not rep["agree"]
    assert max(rep["max_rel_diff"]["lagrangian"].values()) > 1e-3


def test_singular_mass_matrix_is_found_on_the_smallest_eigenvalue(tmp_path):
    """Mutation: the check of each block ``B[k:, k:]`` tests its largest eigenvalue. Two
    coincident joints about the same axis, the first one's link massless: ``B`` is
    singular (``[[I, I], [I, I]]``) while its last block ``[I]`` is not."""
    from armsmc.models.arm_file import read_arm_toml

    def edit(text):
        text = text.replace('mass = "m1"', "mass = 0.0")
        text = text.replace(
            "inertia = { ixx = 0.08343333333333333, iyy = 0.08343333333333333, izz = 0.0002 }",
            "inertia = { ixx = 0.0, iyy = 0.0, izz = 0.0 }",
            1,
        )
        text = text.replace("xyz = [0.0, 0.0, 1.0]", "xyz = [0.0, 0.0, 0.0]")
        return text.replace("m1 = 1.0\n", "")

    path = _arm_toml(tmp_path, "coincident", edit)
    with pytest.raises(ParameterError, match="joint 'q1': the mass matrix is singular at q = 0"):
        read_arm_toml(path)
