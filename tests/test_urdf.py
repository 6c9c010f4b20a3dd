"""URDF import (:func:`armsmc.models.urdf.read_urdf`) against Pinocchio.

Each URDF is written here; Pinocchio (``pin``, a test dependency) reads the same file
(its parser also merges fixed joints) and, for a tip in the middle of a tree or a base
that is not the root, ``buildReducedModel`` locks the joints off the chain at zero. At
random states ``B`` (``crba``), ``C q̇ + G`` (``rnea(q, q̇, 0)``) and ``G``
(``computeGeneralizedGravity``) agree to 1e-9 relative; the Lagrangian-by-AD functions
agree with RNEA/CRBA to 1e-10. Every refused file has its one-line message checked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armsmc.errors import ArmFileWarning, ConfigError, ParameterError
from armsmc.models.urdf import read_urdf, rpy_of

pin = pytest.importorskip("pinocchio")

#: Largest relative errors seen per test (printed with ``-s``).
WORST: dict[str, float] = {}


def _inertial(m, xyz="0 0 0", rpy="0 0 0", ixx=0.02, iyy=0.03, izz=0.04, ixy=0.001, ixz=-0.002,
              iyz=0.003) -> str:  # fmt: skip
    return (
        f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{m}"/>'
        f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/>'
        "</inertial>"
    )


def _link(name, inertial="") -> str:
    return f'<link name="{name}">{inertial}<visual><geometry><mesh filename="package://x/no.stl"/></geometry></visual></link>'  # noqa: E501


def _joint(name, kind, parent, child, xyz="0 0 0", rpy="0 0 0", axis="0 0 1", extra="") -> str:
    if kind in ("revolute", "prismatic") and "<limit" not in extra:  # urdfdom needs one
        extra += '<limit lower="-3" upper="3" effort="100" velocity="10"/>'
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{extra}</joint>'
    )


def _robot(tmp_path, body: str, name="robot") -> str:
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>\n')
    return str(path)


def _pin_q(model, desc, q: np.ndarray) -> np.ndarray:
    """Our ``q`` as Pinocchio's configuration (continuous joints: ``(cos q, sin q)``)."""
    out = np.zeros(model.nq)
    for i, j in enumerate(desc.joints):
        jm = model.joints[model.getJointId(j.name)]
        if jm.nq == 2:
            out[jm.idx_q : jm.idx_q + 2] = (math.cos(q[i]), math.sin(q[i]))
        else:
            out[jm.idx_q] = q[i]
    return out


def _v_index(model, desc) -> list[int]:
    return [model.joints[model.getJointId(j.name)].idx_v for j in desc.joints]


def _rel(a, b, floor: float = 1e-300) -> float:
    """``max |a − b| / max |b|``; ``floor`` bounds the denominator below (a ``C q̇`` that
    is zero but for round-off, as for one joint, is compared at the scale of ``B``)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), floor))


def compare(desc, model, key: str, *, par=None, states=12, seed=0) -> dict:
    """Max relative errors of B, C q̇ + G and G against Pinocchio at random states."""
    rng = np.random.default_rng(seed)
    B_f, Cq_f, G_f = desc.casadi_functions()
    BL, CL, GL = desc.lagrangian_functions()
    par = [desc.parameters[k] for k in desc.param_names] if par is None else par
    data = model.createData()
    assert model.nv == desc.n
    iv = _v_index(model, desc)
    worst = {"B": 0.0, "bias": 0.0, "G": 0.0, "lagrange": 0.0}
    for _ in range(states):
        q, dq = rng.uniform(-np.pi, np.pi, desc.n), rng.uniform(-2, 2, desc.n)
        x = np.concatenate([q, dq])
        B = B_f(x, par).full()
        Cq, G = Cq_f(x, par).full().ravel(), G_f(x, par).full().ravel()
        qp, v = _pin_q(model, desc, q), np.zeros(model.nv)
        v[iv] = dq
        Bp = pin.crba(model, data, qp)
        Bp = np.triu(Bp) + np.triu(Bp, 1).T
        bias = pin.rnea(model, data, qp, v, np.zeros(model.nv))
        Gp = pin.computeGeneralizedGravity(model, data, qp)
        worst["B"] = max(worst["B"], _rel(B, Bp[np.ix_(iv, iv)]))
        worst["bias"] = max(worst["bias"], _rel(Cq + G, bias[iv]))
        worst["G"] = max(worst["G"], _rel(G, Gp[iv]))
        for ours, lag in ((B, BL(x, par).full()), (Cq, CL(x, par).full()), (G, GL(x, par).full())):
            worst["lagrange"] = max(
                worst["lagrange"], _rel(np.ravel(lag), np.ravel(ours), np.abs(B).max())
            )
    WORST[key] = max(worst["B"], worst["bias"], worst["G"])
    for k in ("B", "bias", "G"):
        assert worst[k] < 1e-9, (key, k, worst)
    assert worst["lagrange"] < 1e-10, (key, worst)
    return worst


def _reduced(path: str, keep: list[str]):
    """Pinocchio's model with every joint not in ``keep`` locked at zero (its neutral
    configuration: 0, and ``(cos 0, sin 0)`` for a continuous joint)."""
    model = pin.buildModelFromUrdf(path)
    lock = [model.getJointId(n) for n in model.names[1:] if n not in keep]
    return pin.buildReducedModel(model, lock, pin.neutral(model))


# --------------------------------------------------------------------------- agreement


def test_rotated_inertial_frames_and_rpy_origins(tmp_path):
    body = "\n".join([
        _link("base"),
        _link("l1", _inertial(1.5, "0.1 0.02 0.2", "0.3 -0.2 0.7")),
        _link("l2", _inertial(0.8, "0.05 0.1 0.3", "1.2 0.4 -0.9", 0.05, 0.04, 0.03)),
        _link("l3", _inertial(0.5, "0 0 0.1", "0 1.5707963267948966 0", 0.01, 0.02, 0.015,
                              0, 0, 0)),
        _joint("j1", "revolute", "base", "l1", "0 0 0.1", "0.1 -0.3 0.2", "0 0 1"),
        _joint("j2", "revolute", "l1", "l2", "0.3 0.1 0", "-0.5 0.2 1.1", "0 1 0"),
        _joint("j3", "revolute", "l2", "l3", "0 0.2 0.4", "0.7 0.6 -0.4", "1 0 0"),
    ])  # fmt: skip
    path = _robot(tmp_path, body)
    desc = read_urdf(path)
    assert desc.name == "robot" and desc.joint_names == ("j1", "j2", "j3")
    assert desc.param_names == ("m1", "m2", "m3", "g")
    compare(desc, pin.buildModelFromUrdf(path), "rotated inertials")


def test_inertial_rotation_is_applied(tmp_path):
    """The same link with and without ``<inertial><origin rpy>``: B differs (and only the
    rotated one matches Pinocchio, checked above)."""
    a = read_urdf(
        _robot(
            tmp_path,
            _link("b")
            + _link(
                "l", _inertial(1, rpy="0 0 0", ixx=0.01, iyy=0.05, izz=0.05, ixy=0, ixz=0, iyz=0)
            )
            + _joint("j", "revolute", "b", "l", axis="0 0 1"),
            "a",
        )
    )  # noqa: E501
    b = read_urdf(
        _robot(
            tmp_path,
            _link("b")
            + _link(
                "l",
                _inertial(
                    1,
                    rpy="0 1.5707963267948966 0",
                    ixx=0.01,
                    iyy=0.05,
                    izz=0.05,
                    ixy=0,
                    ixz=0,
                    iyz=0,
                ),
            )
            + _joint("j", "revolute", "b", "l", axis="0 0 1"),
            "b",
        )
    )  # noqa: E501
    Ba = float(a.casadi_functions()[0]([0, 0], [1, 9.81]))
    Bb = float(b.casadi_functions()[0]([0, 0], [1, 9.81]))
    assert Ba == pytest.approx(0.05) and Bb == pytest.approx(0.01)


def test_fixed_joints_base_middle_and_after_tip(tmp_path):
    body = "\n".join([
        _link("world"),
        _link("base", _inertial(5.0, "0 0 0.05")),
        _link("l1", _inertial(1.2, "0.1 0 0.1", "0.2 0.1 0")),
        _link("bracket", _inertial(0.3, "0.02 0.03 0.01", "0.5 0 0.3", 0.002, 0.003, 0.004,
                                   0, 0, 0)),
        _link("bracket2"),
        _link("l2", _inertial(0.9, "0 0.1 0.2", "0 0.3 0")),
        _link("flange", _inertial(0.2, "0 0 0.02")),
        _link("tool0"),
        _joint("world_base", "fixed", "world", "base", "0.5 0.2 0.1", "0 0 0.3"),
        _joint("j1", "revolute", "base", "l1", "0 0 0.2", "0.1 0.2 0.3", "0 0 1"),
        _joint("fix_mid", "fixed", "l1", "bracket", "0.2 0 0.1", "0.4 -0.2 0.6"),
        _joint("fix_mid2", "fixed", "bracket", "bracket2", "0 0.1 0", "0 0.5 0"),
        _joint("j2", "revolute", "bracket2", "l2", "0.1 0 0.05", "0.3 0 0", "0 1 0"),
        _joint("fix_flange", "fixed", "l2", "flange", "0 0 0.3", "0.2 0.2 0.2"),
        _joint("fix_tool", "fixed", "flange", "tool0", "0 0 0.05", "3.14159 0 0"),
    ])  # fmt: skip
    path = _robot(tmp_path, body)
    desc = read_urdf(path)
    assert desc.joint_names == ("j1", "j2") and desc.joints[1].link.name == "l2"
    assert desc.parameters["m1"] == pytest.approx(1.5) and desc.parameters["m2"] == pytest.approx(
        1.1
    )
    compare(desc, pin.buildModelFromUrdf(path), "fixed joints")
    # the tip at tool0 or at l2 is the same arm
    same = read_urdf(path, tip="l2")
    assert same.to_dict() == desc.to_dict()


def test_prismatic_continuous_and_unaligned_axes(tmp_path):
    body = "\n".join([
        _link("base"),
        _link("l1", _inertial(2.0, "0.1 0.1 0.1", "0.1 0.2 0.3")),
        _link("l2", _inertial(1.0, "0 0.05 0.2", "-0.4 0.2 0.1")),
        _link("l3", _inertial(0.7, "0.03 0 0.1", "0.5 0.5 0.5")),
        _link("l4", _inertial(0.4, "0 0 0.05", "1 0 0")),
        _joint("slide", "prismatic", "base", "l1", "0 0 0.1", "0.2 0 0", "0.6 0 0.8",
               '<limit effort="100" velocity="0.5" lower="-1" upper="1"/>'),
        _joint("spin", "continuous", "l1", "l2", "0.1 0 0.2", "0 0.3 0", "0 0.6 0.8"),
        _joint("tilt", "revolute", "l2", "l3", "0 0.1 0.3", "0.2 0.1 0", "-1 0 0"),
        _joint("lift", "prismatic", "l3", "l4", "0 0 0.2", "0 0 0.4", "0.267261 0.534522 0.801784"),
    ])  # fmt: skip
    path = _robot(tmp_path, body)
    desc = read_urdf(path)
    assert [j.kind for j in desc.joints] == ["prismatic", "revolute", "revolute", "prismatic"]
    assert desc.joints[1].torque_limit is None
    compare(desc, pin.buildModelFromUrdf(path), "prismatic/continuous/axes")


def _tree(tmp_path) -> str:
    body = "\n".join([
        _link("base", _inertial(3.0)),
        _link("l1", _inertial(1.5, "0.1 0 0.2", "0.2 0.1 0")),
        _link("l2", _inertial(1.0, "0 0.1 0.2", "0 0.4 0.1")),
        _link("l3", _inertial(0.6, "0 0 0.1", "0.3 0 0")),
        _link("side", _inertial(0.8, "0.05 0.05 0", "0.5 0.5 0")),
        _link("side2", _inertial(0.3, "0 0 0.1", "0 0 1")),
        _link("side_fixed", _inertial(0.2, "0.1 0 0")),
        _link("beyond", _inertial(0.5, "0.02 0 0.05", "0.1 0.2 0.3")),
        _link("base_branch", _inertial(0.5)),
        _joint("j1", "revolute", "base", "l1", "0 0 0.1", "0 0 0.2", "0 0 1"),
        _joint("jb", "revolute", "base", "base_branch", "0.3 0 0", "0 0 0", "1 0 0"),
        _joint("j2", "revolute", "l1", "l2", "0.2 0 0.3", "0.3 -0.2 0.1", "0 1 0"),
        _joint("side_j", "revolute", "l1", "side", "0 0.2 0.1", "0.4 0.3 -0.2", "1 0 0"),
        _joint("side_j2", "prismatic", "side", "side2", "0 0 0.2", "0.1 0 0", "0 0 1"),
        _joint("side_fix", "fixed", "side2", "side_fixed", "0.1 0.1 0", "0 0.5 0"),
        _joint("j3", "continuous", "l2", "l3", "0 0.1 0.4", "0.1 0.1 0.1", "1 0 0"),
        _joint("after", "revolute", "l3", "beyond", "0.1 0 0.1", "0.2 0 0.7", "0 1 0"),
    ])  # fmt: skip
    return _robot(tmp_path, body, "tree")


def test_tip_in_the_middle_of_a_tree_locks_the_branches(tmp_path):
    path = _tree(tmp_path)
    desc = read_urdf(path, tip="l3")
    assert desc.joint_names == ("j1", "j2", "j3")
    compare(desc, _reduced(path, ["j1", "j2", "j3"]), "tip in a tree")
    desc2 = read_urdf(path, tip="l2")
    assert desc2.joint_names == ("j1", "j2")
    compare(desc2, _reduced(path, ["j1", "j2"]), "tip in a tree (l2)")
    desc3 = read_urdf(path, tip="side2")
    assert desc3.joint_names == ("j1", "side_j", "side_j2")
    compare(desc3, _reduced(path, ["j1", "side_j", "side_j2"]), "tip on the branch")


def test_base_below_the_root(tmp_path):
    """``base=l1``: j1 locked; gravity is (0, 0, -g) in l1's frame, so Pinocchio's reduced
    model gets the world gravity rotated into that frame's pose at q = 0."""
    path = _tree(tmp_path)
    desc = read_urdf(path, tip="l3", base="l1")
    assert desc.joint_names == ("j2", "j3")
    model = _reduced(path, ["j2", "j3"])
    full = pin.buildModelFromUrdf(path)
    data = full.createData()
    pin.forwardKinematics(full, data, pin.neutral(full))
    pin.updateFramePlacements(full, data)
    R = data.oMf[full.getFrameId("l1")].rotation
    model.gravity.linear = R @ np.array([0.0, 0.0, -9.81])
    compare(desc, model, "base below the root")


def test_random_seven_joint_arm(tmp_path):
    rng = np.random.default_rng(7)
    parts = [_link("base")]
    for i in range(1, 8):
        s = rng.uniform(0.01, 0.1, 3)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        inertia = R @ np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]]) @ R.T
        ine = dict(zip(("ixx", "iyy", "izz"), np.diag(inertia), strict=True))
        ine.update(ixy=inertia[0, 1], ixz=inertia[0, 2], iyz=inertia[1, 2])
        xyz = " ".join(f"{v:.17g}" for v in rng.uniform(-0.2, 0.2, 3))
        rpy = " ".join(f"{v:.17g}" for v in rng.uniform(-3, 3, 3))
        parts.append(
            _link(
                f"l{i}",
                _inertial(
                    f"{rng.uniform(0.5, 3):.17g}",
                    xyz,
                    rpy,
                    **{k: f"{v:.17g}" for k, v in ine.items()},
                ),
            )
        )
        kind = "prismatic" if i == 4 else "revolute"
        axis = " ".join(f"{v:.17g}" for v in rng.normal(size=3) / 1.0)
        parts.append(
            _joint(
                f"j{i}",
                kind,
                "base" if i == 1 else f"l{i - 1}",
                f"l{i}",
                " ".join(f"{v:.17g}" for v in rng.uniform(-0.4, 0.4, 3)),
                " ".join(f"{v:.17g}" for v in rng.uniform(-3, 3, 3)),
                axis,
            )
        )
    path = _robot(tmp_path, "\n".join(parts), "seven")  # fmt: skip
    desc = read_urdf(path)
    assert desc.n == 7
    compare(desc, pin.buildModelFromUrdf(path), "random 7 joints", states=20)


def test_limits_and_friction_read_like_pinocchio(tmp_path):
    body = "\n".join([
        _link("base"), _link("l1", _inertial(1.0)), _link("l2", _inertial(1.0, "0 0 0.1")),
        _joint("j1", "revolute", "base", "l1", extra='<limit effort="12.5" velocity="2.5" '
               'lower="-1" upper="1"/><dynamics damping="0.3" friction="0.7"/>'),
        _joint("j2", "continuous", "l1", "l2", "0.2 0 0", axis="0 1 0",
               extra='<limit effort="4" velocity="6"/><dynamics damping="0.05"/>'),
    ])  # fmt: skip
    path = _robot(tmp_path, body)
    desc = read_urdf(path)
    model = pin.buildModelFromUrdf(path)
    assert desc.torque_limits == tuple(model.effortLimit) == (12.5, 4.0)
    assert desc.velocity_limits == tuple(model.velocityLimit) == (2.5, 6.0)
    assert [j.viscous for j in desc.joints] == list(model.damping) == [0.3, 0.05]
    assert [j.coulomb for j in desc.joints] == list(model.friction) == [0.7, 0.0]
    assert desc.coulomb_model == "tanh" and desc.coulomb_eps == 0.01
    F = desc.friction_function()
    par = [desc.parameters[k] for k in desc.param_names]
    f = F([0, 0, 0.02, -1.0], par).full().ravel()
    np.testing.assert_allclose(f, [0.3 * 0.02 + 0.7 * math.tanh(2.0), -0.05], rtol=1e-15)


def test_mass_and_gravity_parameters_stay_symbolic(tmp_path):
    """Doubling ``m2`` (mass added at body 2's com) and setting ``g`` = 3.7 agree with
    Pinocchio's model with that inertia changed and that gravity."""
    path = _tree(tmp_path)
    desc = read_urdf(path, tip="l3")
    model = _reduced(path, ["j1", "j2", "j3"])
    k = model.getJointId("j2")
    Y = model.inertias[k]
    model.inertias[k] = pin.Inertia(2 * Y.mass, Y.lever, Y.inertia)  # inertia about the com
    model.gravity.linear = np.array([0.0, 0.0, -3.7])
    par = dict(desc.parameters, m2=2 * desc.parameters["m2"], g=3.7)
    compare(desc, model, "m2 doubled, g = 3.7", par=[par[k] for k in desc.param_names])
    with pytest.raises(AssertionError):  # the nominal values do not match that model
        compare(desc, model, "nominal vs changed")
    del WORST["nominal vs changed"]


def test_intermediate_massless_link_is_fine(tmp_path):
    """A spherical wrist: two massless links between three joints; later links give B
    full rank."""
    body = "\n".join([
        _link("base"), _link("l1", _inertial(2.0, "0 0 0.1")), _link("w1"), _link("w2"),
        _link("l4", _inertial(0.5, "0.05 0.02 0.1", "0.3 0.2 0.1")),
        _joint("j1", "revolute", "base", "l1"),
        _joint("j2", "revolute", "l1", "w1", "0 0 0.3", axis="0 1 0"),
        _joint("j3", "revolute", "w1", "w2", axis="1 0 0"),
        _joint("j4", "revolute", "w2", "l4", axis="0 0 1"),
    ])  # fmt: skip
    path = _robot(tmp_path, body)
    desc = read_urdf(path)
    assert desc.parameters["m2"] == 0.0 and desc.parameters["m3"] == 0.0
    compare(desc, pin.buildModelFromUrdf(path), "massless wrist")


def test_rpy_of_round_trip():
    from armsmc.models.urdf import _rot

    rng = np.random.default_rng(3)
    cases = [tuple(rng.uniform(-3, 3, 3)) for _ in range(50)]
    cases += [(0.3, math.pi / 2, 0.2), (0.3, -math.pi / 2, -1.0), (0, 0, 0), (math.pi, 0, 0)]
    for rpy in cases:
        R = _rot(rpy)
        np.testing.assert_allclose(_rot(rpy_of(R)), R, atol=1e-14)


# --------------------------------------------------------------------------- refused


def _two(tmp_path, j2: str = "", l2: str | None = None, head: str = "", name="bad") -> str:
    l2 = _link("l2", _inertial(1.0, "0 0 0.1")) if l2 is None else l2
    j2 = j2 or _joint("j2", "revolute", "l1", "l2", "0.2 0 0", axis="0 1 0")
    body = "\n".join([_link("base"), _link("l1", _inertial(1.0)), l2,
                      _joint("j1", "revolute", "base", "l1"), j2])  # fmt: skip
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'{head}<robot name="{name}">\n{body}\n</robot>\n')
    return str(path)


@pytest.mark.parametrize(
    ("j2", "l2", "cls", "match"),
    [
        (_joint("j2", "floating", "l1", "l2"), None, ConfigError,
         r"bad\.urdf: joint 'j2': type 'floating' is not supported \(only revolute, continuous, "
         r"prismatic, fixed\)$"),
        (_joint("j2", "planar", "l1", "l2"), None, ConfigError, r"joint 'j2': type 'planar'"),
        (_joint("j2", "revolut", "l1", "l2"), None, ConfigError,
         r"type 'revolut' is not supported .*\(did you mean 'revolute'\?\)$"),
        (_joint("j2", "revolute", "l1", "l2", extra='<mimic joint="j1" multiplier="2"/>'), None,
         ConfigError, r"joint 'j2': mimics joint 'j1' \(q = 2 q_j1 \+ 0\), which is on the chain "
         r"too; coupled joints are not supported: take a tip above it \(--tip l1\), or delete "
         r"its <mimic> to make it an independent joint$"),
        (_joint("j2", "revolute", "l1", "l2", extra="<mimic/>"), None, ConfigError,
         r"joint 'j2': <mimic joint=...> is missing$"),
        (_joint("j2", "revolute", "l1", "l2", xyz="0 0 abc"), None, ConfigError,
         r"joint 'j2': <origin xyz> must be 3 finite numbers; got '0 0 abc'$"),
        (_joint("j2", "revolute", "l1", "l2", rpy="0 0"), None, ConfigError,
         r"joint 'j2': <origin rpy> must be 3 finite numbers; got '0 0'$"),
        (_joint("j2", "revolute", "l1", "l2", axis="0 0 nan"), None, ConfigError,
         r"joint 'j2': <axis xyz> must be 3 finite numbers"),
        (_joint("j2", "revolute", "l1", "l2", axis="0 0 0"), None, ParameterError,
         r"joint 'j2': <axis xyz> must be non-zero"),
        (_joint("j2", "revolute", "l1", "l2", extra='<limit effort="-1" velocity="1"/>'), None,
         ParameterError, r"joint 'j2': <limit effort> must be > 0 \(leave it out, or write "
         r"effort=\"0\", for no limit\); got -1.0$"),
        (_joint("j2", "revolute", "l1", "l2", extra='<limit effort="1" velocity="-2"/>'), None,
         ParameterError, r"joint 'j2': <limit velocity> must be > 0"),
        (_joint("j2", "revolute", "l1", "l2", extra='<dynamics damping="-0.1"/>'), None,
         ParameterError, r"joint 'j2': <dynamics damping> must be >= 0; got -0.1$"),
        (_joint("j2", "revolute", "l1", "l2", extra='<dynamics friction="x"/>'), None,
         ConfigError, r"joint 'j2': <dynamics friction> must be 1 finite number; got 'x'$"),
        (_joint("j2", "revolute", "l1", "l22"), None, ConfigError,
         r"joint 'j2': <child link='l22'> is not a link of the file \(did you mean 'l2'\?\)$"),
        ('<joint name="j2" type="revolute"><parent link="l1"/></joint>', None, ConfigError,
         r"joint 'j2': <child link=...> is missing$"),
        (_joint("j2", "revolute", "l1", "l1"), None, ConfigError,
         r"joint 'j2': a loop \(link 'l1' is its own parent\)$"),
        (_joint("j2", "revolute", "base", "l1"), None, ConfigError,
         r"joint 'j2': link 'l1' has two parents \(joints 'j1' and 'j2'\)$"),
        (_joint("j2", "revolute", "l1", "l2"),
         _link("l2", _inertial(1.0, ixx=0.01, iyy=0.01, izz=-0.5, ixy=0, ixz=0, iyz=0)),
         ParameterError, r"bad\.urdf: the mass matrix is not positive definite at q = \(0, 0\) "
         r"\(eigenvalue -0\.\d+, largest .*\): link 'l2' has a negative principal moment of "
         r"inertia \(principal moments -0\.5, 0\.01, 0\.01\)$"),
        (_joint("j2", "revolute", "l1", "l2"), _link("l2", _inertial(-1.0)), ParameterError,
         r"link 'l2': <inertial>: <mass value> must be >= 0; got -1.0$"),
        (_joint("j2", "revolute", "l1", "l2"), _link("l2", _inertial("1,5")), ConfigError,
         r"link 'l2': <inertial>: <mass value> must be 1 finite number; got '1,5'$"),
        (_joint("j2", "revolute", "l1", "l2"),
         _link("l2", "<inertial><mass value='1'/></inertial>"), ConfigError,
         r"link 'l2': <inertial> has no <inertia>$"),
        (_joint("j2", "revolute", "l1", "l2", "0.2 0 0", axis="0 1 0"), _link("l2"),
         ParameterError, r"bad\.urdf: joint 'j2': the mass matrix is singular at q = 0 \(the "
         r"joint moves no mass or inertia; link 'l2' has no <inertial> and nothing rides on "
         r"it\); end the arm above it \(--tip l1\)$"),
        (_joint("j2", "revolute", "l1", "l2", "0.2 0 0", axis="0 0 1"),
         _link("l2", _inertial(1.0, ixx=0, iyy=0, izz=0, ixy=0, ixz=0, iyz=0)),
         ParameterError, r"joint 'j2': the mass matrix is singular at q = 0 \(the joint moves "
         r"no mass or inertia\); end the arm above it \(--tip l1\)$"),
    ],
)  # fmt: skip
def test_refused_elements(tmp_path, j2, l2, cls, match):
    path = _two(tmp_path, j2, l2)
    with pytest.raises(cls, match=match) as info:
        read_urdf(path)
    assert "\n" not in str(info.value)


def test_doctype_and_entities_are_refused(tmp_path):
    head = '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x "1">]>\n'
    with pytest.raises(ConfigError, match=r"bad\.urdf: line 2: <!DOCTYPE>/<!ENTITY> "
                       r"declarations are not allowed in a URDF$"):  # fmt: skip
        read_urdf(_two(tmp_path, head=head))
    ext = '<?xml version="1.0"?>\n<!DOCTYPE robot SYSTEM "http://example.invalid/r.dtd">\n'
    with pytest.raises(ConfigError, match=r"<!DOCTYPE>/<!ENTITY> declarations"):
        read_urdf(_two(tmp_path, head=ext))


def test_malformed_xml_and_other_roots(tmp_path):
    p = tmp_path / "x.urdf"
    p.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ConfigError, match=r"x\.urdf: not well-formed XML: mismatched tag: "):
        read_urdf(p)
    p.write_text("<sdf/>")
    with pytest.raises(ConfigError, match=r"x\.urdf: the root element is <sdf>, not <robot>$"):
        read_urdf(p)
    with pytest.raises(ConfigError, match=r"missing\.urdf: cannot read: No such file"):
        read_urdf(tmp_path / "missing.urdf")


def test_tip_and_base_errors(tmp_path):
    path = _tree(tmp_path)
    with pytest.raises(
        ConfigError,
        match=r"tree\.urdf: robot 'tree' has several leaves below "
        r"'base' on different moving chains \(base_branch, beyond, side_fixed\); choose one "
        r"as the tip "
        r"\(--tip LINK, or tip= of load_arm\)$",
    ):
        read_urdf(path)  # fmt: skip
    with pytest.raises(ConfigError, match=r"tree\.urdf: tip 'l4' is not a link of robot 'tree'; "
                       r"links: base, base_branch, beyond, l1, l2, "
                       r"l3, side, side2, side_fixed$"):  # fmt: skip
        read_urdf(path, tip="l4")
    with pytest.raises(ConfigError, match=r"tip 'side_fixd' is not a link of robot 'tree' "
                       r"\(did you mean 'side_fixed'\?\); links: "):  # fmt: skip
        read_urdf(path, tip="side_fixd")
    with pytest.raises(ConfigError, match=r"base 'bse' is not a link of robot 'tree' \(did you "
                       r"mean 'base'\?\)"):  # fmt: skip
        read_urdf(path, tip="l3", base="bse")
    with pytest.raises(ConfigError, match=r"tree\.urdf: tip 'l1' is not below base 'l2'$"):
        read_urdf(path, tip="l1", base="l2")
    with pytest.raises(ConfigError, match=r"no moving joint between base 'l2' and tip 'l2'$"):
        read_urdf(path, tip="l2", base="l2")


def test_loop_and_several_roots(tmp_path):
    body = "\n".join(
        [
            _link("base"),
            _link("a", _inertial(1)),
            _link("b", _inertial(1)),
            _joint("ja", "revolute", "b", "a"),
            _joint("jb", "revolute", "a", "b"),
        ]
    )
    with pytest.raises(ConfigError, match=r"loop\.urdf: joint '(ja|jb)': a loop \(link '(a|b)' "
                       r"is its own ancestor\)$"):  # fmt: skip
        read_urdf(_robot(tmp_path, body, "loop"))
    body = "\n".join([_link("base"), _link("a", _inertial(1)), _link("stray"),
                      _joint("ja", "revolute", "base", "a")])  # fmt: skip
    with pytest.raises(ConfigError, match=r"roots\.urdf: several root links \(base, stray\); "
                       r"the joints must join all links into one tree$"):  # fmt: skip
        read_urdf(_robot(tmp_path, body, "roots"))


def test_robot_name_must_be_a_file_name(tmp_path):
    body = _link("base") + _link("a", _inertial(1)) + _joint("ja", "revolute", "base", "a")
    p = tmp_path / "r.urdf"
    p.write_text(f'<robot name="../evil">{body}</robot>')
    with pytest.raises(ConfigError, match=r"r\.urdf: <robot name> must be 1 to 64 letters"):
        read_urdf(p)


def test_meshes_are_never_read(tmp_path, monkeypatch):
    """A URDF whose visuals name meshes reads without opening anything but the file."""
    import builtins

    path = _two(tmp_path)
    opened = []
    real = builtins.open

    def spy(file, *a, **k):
        opened.append(str(file))
        return real(file, *a, **k)

    monkeypatch.setattr(builtins, "open", spy)
    read_urdf(path)
    assert opened == [path]


def test_worst_errors_are_small():
    """Runs last in this file: the worst relative error of every comparison above."""
    if WORST:
        print("\nmax relative error vs pinocchio:", {k: f"{v:.1e}" for k, v in WORST.items()})
        assert max(WORST.values()) < 1e-9


def test_xacro_and_duplicate_elements(tmp_path):
    p = tmp_path / "x.urdf"
    p.write_text('<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                 '<xacro:property name="l" value="1"/><link name="a"/></robot>')  # fmt: skip
    with pytest.raises(ConfigError, match=r"x\.urdf: an unexpanded xacro file; expand it first"):
        read_urdf(p)
    p.write_text(f'<robot name="x">{_link("a", _inertial(1) + _inertial(2))}</robot>')
    with pytest.raises(ConfigError, match=r"x\.urdf: link 'a' has more than one <inertial>$"):
        read_urdf(p)
    p.write_text('<robot name="x"><link name="a"/><link name="a"/></robot>')
    with pytest.raises(ConfigError, match=r"x\.urdf: link 'a' is defined twice$"):
        read_urdf(p)
    body = _link("b") + _link("a", _inertial(1)) + _joint("j", "revolute", "b", "a")
    p.write_text(f'<robot name="x">{body}{body[body.index("<joint") :]}</robot>')
    with pytest.raises(ConfigError, match=r"x\.urdf: joint 'j' is defined twice$"):
        read_urdf(p)


def test_links_off_the_chain_are_checked_too(tmp_path):
    """A malformed inertial on a link above the base is still one line."""
    body = "\n".join([_link("world", _inertial("x")), _link("base"), _link("a", _inertial(1)),
                      _joint("wb", "fixed", "world", "base"),
                      _joint("ja", "revolute", "base", "a")])  # fmt: skip
    with pytest.raises(ConfigError, match=r"link 'world': <inertial>: <mass value> must be 1 "):
        read_urdf(_robot(tmp_path, body, "off"), base="base")


def test_joints_off_the_chain_are_locked_whatever_they_say(tmp_path):
    """A mimic finger with effort 0 (as exporters write) off the chain is locked at zero,
    not refused; on the chain the same joint is refused."""
    body = "\n".join([
        _link("base"), _link("l1", _inertial(1.0, "0 0 0.1")),
        _link("f1", _inertial(0.1, "0 0.02 0")), _link("f2", _inertial(0.1, "0 -0.02 0")),
        _joint("j1", "revolute", "base", "l1"),
        _joint("fj1", "prismatic", "l1", "f1", "0 0 0.2", axis="0 1 0",
               extra='<limit effort="0" velocity="0" lower="0" upper="0.04"/>'),
        _joint("fj2", "prismatic", "l1", "f2", "0 0 0.2", axis="0 -1 0",
               extra='<limit effort="0" velocity="0" lower="0" upper="0.04"/>'
                     '<mimic joint="fj1"/><dynamics damping="-1"/>'),
    ])  # fmt: skip
    path = _robot(tmp_path, body, "gripper")
    desc = read_urdf(path, tip="l1")
    assert desc.joint_names == ("j1",) and desc.parameters["m1"] == pytest.approx(1.2)
    compare(desc, _reduced(path, ["j1"]), "locked mimic fingers")
    # on the chain: fj2 mimics fj1, which is locked off the chain, so fj2 is locked too (at
    # its offset 0), with a note; fj1's effort="0" and velocity="0" mean no limit (a note)
    with pytest.warns(
        ArmFileWarning,
        match=r"gripper\.urdf: joint 'fj2' mimics 'fj1', a joint "
        r"off the chain \(locked at 0\), so it is locked at its offset 0$",
    ):
        desc2 = read_urdf(path, tip="f2")
    assert desc2.joint_names == ("j1",)
    compare(desc2, _reduced(path, ["j1"]), "mimic on the chain, locked")
    with pytest.warns(
        ArmFileWarning,
        match=r'<limit effort="0"> read as no effort limit '
        r'\(joint fj1\); <limit velocity="0"> read as no velocity limit',
    ):
        desc3 = read_urdf(path, tip="f1")
    assert desc3.torque_limits == (100.0, math.inf)
    assert desc3.velocity_limits == (10.0, math.inf)
    assert desc3.joints[1].position_limit == (0.0, 0.04)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('<robot name="x"/>', r"x\.urdf: robot 'x' has no <link>$"),
        ('<robot name="x"><link/></robot>', r"x\.urdf: a <link> has no name$"),
        ('<robot name="x"><link name="a"/><link name="b"/><joint type="fixed"><parent '
         'link="a"/><child link="b"/></joint></robot>', r"x\.urdf: a <joint> has no name$"),
        ('<robot name="x"><link name="a"><inertial><inertia ixx="1" iyy="1" izz="1"/>'
         "</inertial></link></robot>", r"x\.urdf: link 'a': <inertial> has no <mass>$"),
        ('<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
         '<parent link="a"/><child link="b"/></joint></robot>',
         r"x\.urdf: no moving joint between base 'a' and tip 'b'$"),
        ('<robot name="x"><link name="a"/><link name="b"/><joint name="j">'
         '<parent link="a"/><child link="b"/></joint></robot>',
         r"x\.urdf: joint 'j': type None is not supported \(only revolute, continuous, "
         r"prismatic, fixed\)$"),
    ],
)  # fmt: skip
def test_refused_files(tmp_path, text, match):
    p = tmp_path / "x.urdf"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        read_urdf(p)


@pytest.mark.parametrize("seed", range(6))
def test_random_trees_match_the_reduced_model(tmp_path, seed):
    """Random trees of 14 links (revolute, continuous, prismatic and fixed joints, rotated
    origins and inertials, massless links), every leaf as the tip: the chain matches
    Pinocchio's model with the other joints locked."""
    rng = np.random.default_rng(100 + seed)

    def s3(lo, hi):
        return " ".join(f"{v:.17g}" for v in rng.uniform(lo, hi, 3))

    parts, parent, kinds = [_link("base")], {}, {}
    for i in range(1, 14):
        k = int(rng.integers(0, i))  # the parent: the base or an earlier link
        p = "base" if k == 0 else f"l{k}"
        kind = str(rng.choice(["revolute", "continuous", "prismatic", "fixed", "fixed"]))
        sm = rng.uniform(0.01, 0.1, 3)
        ine = dict(ixx=sm[1] + sm[2], iyy=sm[0] + sm[2], izz=sm[0] + sm[1], ixy=0, ixz=0, iyz=0)
        inertial = "" if rng.random() < 0.2 else _inertial(
            f"{rng.uniform(0.2, 2):.17g}", s3(-0.1, 0.1), s3(-3, 3), **ine)  # fmt: skip
        parts.append(_link(f"l{i}", inertial))
        parts.append(_joint(f"j{i}", kind, p, f"l{i}", s3(-0.3, 0.3), s3(-3, 3),
                            " ".join(f"{v:.17g}" for v in rng.normal(size=3))))  # fmt: skip
        parent[f"l{i}"], kinds[f"j{i}"] = p, kind
    path = _robot(tmp_path, "\n".join(parts), f"tree{seed}")
    leaves = sorted(set(parent) - set(parent.values()))
    checked, refused = 0, []
    for tip in leaves:
        chain, cur = [], tip
        while cur != "base":
            chain.append(f"j{cur[1:]}")
            cur = parent[cur]
        keep = [j for j in reversed(chain) if kinds[j] != "fixed"]
        try:
            desc = read_urdf(path, tip=tip)
        except (ConfigError, ParameterError) as e:  # no moving joint, or a singular B
            assert "no moving joint" in str(e) or "singular" in str(e), e
            assert not keep or "singular" in str(e)
            if keep:  # Pinocchio's B at q = 0 is singular too
                model = _reduced(path, keep)
                Bp = pin.crba(model, model.createData(), pin.neutral(model))
                Bp = np.triu(Bp) + np.triu(Bp, 1).T
                assert np.linalg.eigvalsh(Bp)[0] <= 1e-12 * np.abs(Bp).max()
                refused.append(tip)
            continue
        assert list(desc.joint_names) == keep
        compare(desc, _reduced(path, keep), f"random tree {seed}, tip {tip}", states=4)
        checked += 1
    assert checked
    print(f"\nrandom tree {seed}: {checked} tips checked, singular B refused at {refused}")
