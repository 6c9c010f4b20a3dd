"""URDF files as users have them (issue 28): the small files of ``tests/data/`` and, when the
``example-robot-data`` package is installed (a test dependency), every serial chain it ships.

Each arm is compared with Pinocchio reading the same file: ``B`` (``crba``) and ``C q̇ + G``
(``rnea(q, q̇, 0)``) at seeded random states, on the joints of our chain, Pinocchio's other
joints held at their neutral configuration (a mimic joint we lock, at its offset) — what
locking them means — to 1e-9 relative.
"""

from __future__ import annotations

import glob
import math
import os
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from armsmc.errors import ArmFileWarning, ConfigError, ParameterError
from armsmc.models.description import check_positions
from armsmc.models.urdf import read_urdf

pin = pytest.importorskip("pinocchio")

DATA = Path(__file__).parent / "data"


def _pin_config(model, desc, q, fixed: dict[str, float]) -> np.ndarray:
    out = pin.neutral(model)
    for name, v in [*zip(desc.joint_names, q, strict=True), *fixed.items()]:
        jm = model.joints[model.getJointId(name)]
        if jm.nq == 2:  # continuous: (cos q, sin q)
            out[jm.idx_q : jm.idx_q + 2] = (math.cos(v), math.sin(v))
        else:
            out[jm.idx_q] = v
    return out


def pinocchio_error(path, desc, fixed: dict[str, float] | None = None, states: int = 6) -> float:
    """Largest relative difference of ``B`` and ``C q̇ + G`` against Pinocchio's model of the
    whole file, with the joints off our chain at neutral and ``fixed`` (name → value)."""
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    B_f, h_f = desc.casadi_functions()[0], desc.bias_function()
    par = [desc.parameters[k] for k in desc.param_names]
    iv = [model.joints[model.getJointId(n)].idx_v for n in desc.joint_names]
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(states):
        q, dq = rng.uniform(-np.pi, np.pi, desc.n), rng.uniform(-2, 2, desc.n)
        x = np.concatenate([q, dq])
        B, h = B_f(x, par).full(), h_f(x, par).full().ravel()
        qp, v = _pin_config(model, desc, q, fixed or {}), np.zeros(model.nv)
        v[iv] = dq
        Bp = pin.crba(model, data, qp)
        Bp = (np.triu(Bp) + np.triu(Bp, 1).T)[np.ix_(iv, iv)]
        hp = pin.rnea(model, data, qp, v, np.zeros(model.nv))[iv]
        scale = np.abs(Bp).max()
        worst = max(worst, np.abs(B - Bp).max() / scale,
                    np.abs(h - hp).max() / max(np.abs(hp).max(), scale))  # fmt: skip
    return worst


def _read(path, **kw):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        desc = read_urdf(path, **kw)
    return desc, [str(x.message) for x in w if issubclass(x.category, ArmFileWarning)]


# --------------------------------------------------------------------------- tests/data


def test_leaves_on_one_moving_chain_need_no_tip():
    """base, ee_link and tool0 are fixed frames of one chain: no --tip, tool0 names it, and
    every choice of tip is the same arm."""
    path = DATA / "fixed_leaves.urdf"
    desc, notes = _read(path)
    assert notes == []
    assert desc.joint_names == ("shoulder", "elbow", "wrist")
    assert desc.title.endswith("base_link to tool0")
    for tip in ("ee_link", "tool0", "l3"):
        other = read_urdf(path, tip=tip)
        assert other.to_dict()["joints"] == desc.to_dict()["joints"]
    assert pinocchio_error(path, desc) < 1e-9


def test_effort_and_velocity_zero_mean_no_limit():
    path = DATA / "effort0.urdf"
    with pytest.warns(ArmFileWarning) as rec:
        desc = read_urdf(path)
    (msg,) = [str(w.message) for w in rec]
    assert msg == (
        f'{path}: <limit effort="0"> read as no effort limit (joints a, c); <limit velocity="0"> '
        "read as no velocity limit (joints a, b); <limit lower upper> with lower >= upper read "
        "as no position limit (joint c)"
    )
    assert "\n" not in msg
    assert desc.torque_limits == (math.inf, 20.0, math.inf)
    assert desc.velocity_limits == (math.inf, math.inf, 1.0)
    assert desc.position_limits == ((-1.0, 1.0), (-0.5, 2.0), (-math.inf, math.inf))
    assert desc.to_dict()["joints"][0]["position_limit"] == [-1.0, 1.0]
    assert pinocchio_error(path, desc) < 1e-9


def test_check_positions_names_the_joint():
    desc = read_urdf(DATA / "fixed_leaves.urdf")
    t = np.linspace(0, 2, 201)
    ref = np.stack([0.5 * np.sin(t), 3.0 * np.sin(2 * t), 10 * t], axis=1)
    assert check_positions(desc, [0.0, 0.0, 0.0], ref[:, [0, 0, 2]]) == []
    lines = desc.check_positions([3.2, 0.0, 7.0], ref, t)
    assert lines == [
        "joint 'shoulder' (1): the start q0 = 3.2 lies outside its position limits [-3.1, 3.1] rad",
        "joint 'elbow' (2): the reference leaves its position limits [-2.5, 2.5] rad (from "
        "-2.27 to 3, first at t = 0.5 s)",
    ]
    with pytest.raises(ParameterError, match=r"check_positions: q0 needs 3 entries; got 2$"):
        check_positions(desc, [0.0, 0.0], None)


def test_mimic_joints():
    """finger2 mimics finger1: with finger1 off the chain (locked at 0) finger2 is locked at
    its offset (one note); wrist_follow mimics shoulder, on the same chain: refused, naming
    the ways out."""
    path = DATA / "mimic.urdf"
    with pytest.raises(ConfigError, match=r"several leaves below 'base' on different moving "
                       r"chains \(follower, left_finger, right_finger\)"):  # fmt: skip
        read_urdf(path)
    left, notes = _read(path, tip="left_finger")
    assert left.joint_names == ("shoulder", "elbow", "finger1") and notes == []
    assert pinocchio_error(path, left) < 1e-9
    right, notes = _read(path, tip="right_finger")
    assert right.joint_names == ("shoulder", "elbow")
    assert notes == [f"{path}: joint 'finger2' mimics 'finger1', a joint off the chain (locked "
                     "at 0), so it is locked at its offset 0.01"]  # fmt: skip
    assert pinocchio_error(path, right, {"finger2": 0.01}) < 1e-9
    with pytest.raises(ConfigError, match=r"mimic\.urdf: joint 'wrist_follow': mimics joint "
                       r"'shoulder' \(q = -0\.5 q_shoulder \+ 0\), which is on the chain too; "
                       r"coupled joints are not supported: take a tip above it \(--tip l2\), "
                       r"or delete its <mimic> to make it an independent joint$"):  # fmt: skip
        read_urdf(path, tip="follower")


def test_round_off_inertias_are_silent_real_defects_warn_once():
    path = DATA / "roundoff.urdf"
    desc, notes = _read(path)
    assert notes == [
        f"{path}: inertias that are not a real body's, accepted since the arm's mass matrix "
        "stays positive definite: link 'l2' has principal moments 0.01, 0.01, 0.05 that break "
        "the triangle inequality I1 + I2 >= I3; link 'foot' has mass 0 with a non-zero inertia "
        "(principal moments 5.3e-07, 5.7e-07, 8.4e-07)"
    ]
    assert desc.inertia_check == "mass-matrix"
    assert pinocchio_error(path, desc) < 1e-9
    # a changed mass is still checked (>= 0), the inertias are not refused again
    desc.check_values({**desc.parameters, "m2": 2.0})
    with pytest.raises(ParameterError, match=r"link l2: mass must be >= 0"):
        desc.check_values({**desc.parameters, "m2": -1.0})
    # round-off (l1, body) and the base's own inertia are not named
    assert all(f"link '{ln}'" not in notes[0] for ln in ("l1", "body", "base"))


def test_a_round_off_chain_has_the_same_digest_as_before():
    """Descriptions without position limits or inertia relaxations keep their digests (the
    keys of the committed symbolic/ files and of the caches)."""
    from armsmc.models.arm import describe

    d = describe("planar-rigid-2").to_dict()
    assert "inertia_check" not in d and all("position_limit" not in j for j in d["joints"])


# --------------------------------------------------------------------------- example-robot-data


def _erd_root() -> str | None:
    for base in sys.path:
        hits = glob.glob(os.path.join(base, "cmeel.prefix/share/example-robot-data/robots"))
        if hits:
            return hits[0]
    return None


ERD = _erd_root()
needs_erd = pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")


def _serial_chain(path: str):
    """The chain from the root to the child of the file's last joint in Pinocchio's order:
    ``(tip, moving joints, mimic joints on it with their offsets)``, or ``None`` when that
    path holds a joint that is not revolute, continuous, prismatic or fixed (or Pinocchio
    cannot read the file)."""
    try:
        model = pin.buildModelFromUrdf(path)
    except (RuntimeError, ValueError):
        return None
    if model.njoints <= 1:
        return None
    root = ET.parse(path).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    parent_of = {j.find("child").get("link"): j for j in root.findall("joint")}
    tip = joints[model.names[-1]].find("child").get("link")
    chain, cur = [], tip
    while cur in parent_of:
        chain.append(parent_of[cur])
        cur = parent_of[cur].find("parent").get("link")
    chain.reverse()
    if any(j.get("type") not in ("revolute", "continuous", "prismatic", "fixed") for j in chain):
        return None
    moving = [j for j in chain if j.get("type") != "fixed"]
    names = {j.get("name") for j in moving}
    locked = {}
    for j in moving:
        m = j.find("mimic")
        if m is not None and m.get("joint") not in names:
            locked[j.get("name")] = float(m.get("offset", 0.0))
    return tip, [j.get("name") for j in moving if j.get("name") not in locked], locked


#: The one serial chain of example-robot-data 6.0.0 that stays refused, and why.
REFUSED = {
    "romeo_description/urdf/romeo_laas_small.urdf": r"joint 'r_gripper_joint': the mass matrix "
    r"is singular at q = 0 .*; end the arm above it \(--tip r_wrist\)$",
}


@needs_erd
def test_example_robot_data_serial_chains_load_and_agree_with_pinocchio():
    files = sorted(glob.glob(os.path.join(ERD, "**", "*.urdf"), recursive=True))
    loaded, refused, chains = [], [], 0
    for f in files:
        rel = os.path.relpath(f, ERD)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # urdfdom prints to stderr for ur3.urdf
            found = _serial_chain(f)
        if found is None:
            continue
        chains += 1
        tip, keep, locked = found
        try:
            desc, _ = _read(f, tip=tip)
        except (ConfigError, ParameterError) as e:
            assert rel in REFUSED, (rel, str(e))
            assert "\n" not in str(e)
            import re

            assert re.search(REFUSED[rel], str(e)), str(e)
            refused.append(rel)
            continue
        assert list(desc.joint_names) == keep, rel
        err = pinocchio_error(f, desc, locked, states=4)
        assert err < 1e-9, (rel, err)
        loaded.append(rel)
    print(f"\nexample-robot-data: {chains} serial chains, {len(loaded)} load, refused: {refused}")
    assert chains >= 57 and len(loaded) >= 53 and sorted(refused) == sorted(REFUSED)


@needs_erd
def test_ur5_robot_urdf_loads_without_a_tip():
    path = os.path.join(ERD, "ur_description/urdf/ur5_robot.urdf")
    desc, notes = _read(path)
    assert notes == [] and desc.n == 6 and desc.title.endswith("world to tool0")
    assert pinocchio_error(path, desc) < 1e-9


def test_simulate_reports_position_limits_and_notes_in_one_line(tmp_path):
    """On the command line: the file's note is one line ``armsmc: note: …`` on stderr, and
    ``simulate`` names each joint whose start, reference or run leaves its range."""
    import json
    import subprocess

    env = {**os.environ, "ARMSMC_CACHE": str(tmp_path / "cache")}
    cmd = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; "
           "sys.exit(main(sys.argv[1:]))", "simulate", "--arm", str(DATA / "effort0.urdf"),
           "--q0", "1.5,0,0", "--reference", "1.2*sin(t); 0.1; 0", "--horizon", "2",
           "--backend", "vm", "--json"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    (note,) = res.stderr.splitlines()
    assert note.startswith("armsmc: note: ") and 'effort="0"' in note
    lines = json.loads(res.stdout)["position_limits"]
    assert lines[:2] == [
        "joint 'a' (1): the start q0 = 1.5 lies outside its position limits [-1, 1] rad",
        "joint 'a' (1): the reference leaves its position limits [-1, 1] rad (from 0 to 1.2, "
        "first at t = 0.986 s)",
    ]
    assert any(x.startswith("joint 'a' (1): the run leaves") for x in lines[2:])
