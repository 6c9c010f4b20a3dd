"""Described arms (shipped arms, arm files) through the pipeline.

The compiled closed loop of a URDF arm is checked against an independent NumPy + Pinocchio
simulation (``benchmarks/pinocchio_reference.py``: Pinocchio's own URDF parser, ``rnea`` in
the law, ``aba`` in the plant), with a plant that differs from the model, the arm's torque
limits and joint friction. The settings, the scenario files and the commands are checked
for what a user gives them.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from armsmc.cli import main
from armsmc.control.laws import LawSpec, nominal_applies
from armsmc.control.scenario import default_scenario
from armsmc.control.scenario_file import load_scenario
from armsmc.errors import ParameterError
from armsmc.models.arm import arm_key, describe, load_arm
from armsmc.params import ArmParams

ROOT = Path(__file__).resolve().parents[1]


def _reference_module():
    spec = importlib.util.spec_from_file_location(
        "pinocchio_reference", ROOT / "benchmarks" / "pinocchio_reference.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["pinocchio_reference"] = mod
    spec.loader.exec_module(mod)
    return mod


def _default_reference(n):
    """``q_di = 0.5 sin((i + 1) t)``: the default scenario's reference, by hand."""
    w = np.arange(2, n + 2, dtype=float)
    return (
        lambda t: 0.5 * np.sin(w * t),
        lambda t: 0.5 * w * np.cos(w * t),
        lambda t: -0.5 * w * w * np.sin(w * t),
    )


FRICTION_URDF = """<?xml version="1.0"?>
<robot name="fric3">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.02 0 0.2" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.03" iyy="0.04" izz="0.02" ixy="0.001" ixz="0.002" iyz="-0.001"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.25 0.01 0" rpy="0 0 0"/><mass value="1.5"/>
    <inertia ixx="0.005" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.1 0 0.02" rpy="0 0.4 0"/><mass value="0.8"/>
    <inertia ixx="0.002" iyy="0.004" izz="0.004" ixy="0.0002" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="40" velocity="4"/><dynamics damping="0.3" friction="0.5"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.4" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="30" velocity="4"/><dynamics damping="0.2" friction="0.4"/></joint>
  <joint name="j3" type="continuous"><parent link="b"/><child link="c"/>
    <origin xyz="0.5 0 0" rpy="0 0 0.3"/><axis xyz="0 0.6 0.8"/>
    <limit effort="8" velocity="5"/><dynamics damping="0.05" friction="0.1"/></joint>
</robot>
"""  # noqa: E501


def _against_pinocchio(arm: str, path: str, *, T: float, rtol: float, viscous=None, coulomb=None):
    pytest.importorskip("pinocchio")
    ref = _reference_module()
    from armsmc.experiments.arm_bench import heavy_plant
    from armsmc.sim.simulate import simulate

    scn = heavy_plant(default_scenario(arm).replace(horizon=T))
    sim = simulate(scn, scn.gains, backend="c")
    n = scn.n
    out = ref.simulate(
        ref.load(path),
        ref.load(path, tip_mass_scale=1.1),
        scn.gains.as_dict(),
        _default_reference(n),
        torque_limit=scn.effective_torque_limit,
        viscous=viscous,
        coulomb=coulomb,
        q0=scn.q0,
        dq0=scn.dq0,
        dt=scn.dt,
        T=T,
    )
    assert not sim.diverged and not out["diverged"]
    assert sim.J == pytest.approx(out["J"], rel=rtol)
    xf = np.concatenate([sim.q[-1], sim.dq[-1]])
    np.testing.assert_allclose(xf, out["x_final"][: 2 * n], rtol=rtol, atol=rtol)
    # the plant really differs from the model, and the torque limit really bites or not
    assert scn.plant_params != scn.arm and not nominal_applies(scn)
    return sim, out


def test_ur5_closed_loop_equals_a_pinocchio_simulation():
    path = str(files("armsmc") / "arms" / "ur5.urdf")
    sim, _ = _against_pinocchio("ur5", path, T=0.5, rtol=1e-8)
    assert sim.scenario.effective_torque_limit == (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)


def test_friction_limits_and_a_continuous_joint_equal_a_pinocchio_simulation(tmp_path):
    path = tmp_path / "fric3.urdf"
    path.write_text(FRICTION_URDF)
    sim, out = _against_pinocchio(
        str(path), str(path), T=0.5, rtol=1e-8, viscous=[0.3, 0.2, 0.05], coulomb=[0.5, 0.4, 0.1]
    )
    # friction makes the nominal specialisation invalid even with plant = model
    scn = default_scenario(str(path))
    assert not nominal_applies(scn) and not LawSpec.for_rollout(scn).nominal_plant
    arm = load_arm(path)
    np.testing.assert_allclose(
        arm.friction([1.0, -2.0, 0.0]),
        [0.3 + 0.5 * math.tanh(100.0), -0.4 - 0.4 * math.tanh(200.0), 0.0],
        rtol=1e-15,
    )


@pytest.mark.slow
def test_panda_closed_loop_equals_a_pinocchio_simulation():
    path = str(files("armsmc") / "arms" / "panda.urdf")
    _against_pinocchio("panda", path, T=0.5, rtol=1e-8)


def test_shipped_arms_load_with_their_parameters():
    for name, n in (("ur5", 6), ("panda", 7), ("planar-rigid-2", 2)):
        arm = load_arm(name)
        assert arm.n == n and arm.name == name
        assert len(arm.joint_names) == n
        d = describe(name)
        assert d.path is None and "/" + "work" not in d.source  # no machine path
        B = arm.mass_matrix(np.zeros(n))
        assert np.all(np.linalg.eigvalsh(B) > 0)
    assert load_arm("ur5").param_names == ("m1", "m2", "m3", "m4", "m5", "m6", "g")
    assert describe("planar-rigid-2").has_friction


def test_arm_params_of_a_described_arm_are_validated():
    a = ArmParams("ur5", m6=0.3)
    assert a.m6 == 0.3 and a.n == 6 and a.names()[-1] == "g"
    assert ArmParams("ur5").m2 == pytest.approx(8.393)
    with pytest.raises(ParameterError, match="mass must be >= 0"):
        ArmParams("ur5", m3=-1.0)
    with pytest.raises(ParameterError, match="did you mean 'm2'"):
        ArmParams("ur5", M2=1.0)
    with pytest.raises(ParameterError, match="g must be >= 0"):
        ArmParams("ur5", g=-9.81)


def test_effective_torque_limit_is_the_smaller_of_the_arm_and_the_scenario():
    scn = default_scenario("ur5")
    assert scn.torque_limit is None
    assert scn.effective_torque_limit == (150.0,) * 3 + (28.0,) * 3
    scn2 = scn.replace(torque_limit=(100.0,) * 6)
    assert scn2.effective_torque_limit == (100.0,) * 3 + (28.0,) * 3
    assert default_scenario("planar-3").effective_torque_limit is None


def test_arm_keys():
    assert arm_key("ur5") == "ur5"
    assert arm_key("a/./b.urdf", tip="t", base="b") == "a/b.urdf?tip=t&base=b"
    assert arm_key(Path("x.toml")) == "x.toml"
    with pytest.raises(ParameterError, match="tip and base apply to URDF arms only"):
        arm_key("x.toml", tip="t")


def test_a_changed_file_is_read_again(tmp_path):
    path = tmp_path / "fric3.urdf"
    path.write_text(FRICTION_URDF)
    before = load_arm(path).parameters["m1"]
    path.write_text(FRICTION_URDF.replace('<mass value="2.0"/>', '<mass value="2.25"/>'))
    assert before == 2.0 and load_arm(path).parameters["m1"] == 2.25


def test_scenario_file_names_an_arm_file_relative_to_itself(tmp_path):
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "fric3.urdf").write_text(FRICTION_URDF)
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        '[arm]\nmodel = "arms/fric3.urdf"\ntip = "c"\nm2 = 1.7\n'
        '[plant]\nm3 = 0.9\n[reference]\nqd = ["0.1*sin(t)", "0", "0"]\n'
    )
    scn = load_scenario(cfg)
    assert scn.arm.model == str(tmp_path / "arms" / "fric3.urdf") + "?tip=c"
    assert scn.arm.m2 == 1.7 and scn.plant.m3 == 0.9 and scn.plant.m2 == 1.7
    assert scn.n == 3 and scn.effective_torque_limit == (40.0, 30.0, 8.0)


def test_commands_on_a_urdf_file(tmp_path, capsys):
    path = tmp_path / "fric3.urdf"
    path.write_text(FRICTION_URDF)
    out = tmp_path / "tune.json"
    common = ["--arm", str(path), "--horizon", "0.5"]
    assert main(["simulate", *common, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert len(res["peak_torque"]) == 3 and res["velocity_limit"] == [4.0, 4.0, 5.0]
    assert main(["tune", *common, "--wolves", "4", "--iterations", "3", "--seed", "1",
                 "--out", str(out)]) == 0  # fmt: skip
    capsys.readouterr()
    tuned = json.loads(out.read_text())
    assert tuned["scenario"]["arm"]["model"] == str(path)
    # the tuned gains replay on the arm they were tuned on, from the result file alone
    assert main(["simulate", "--gains-file", str(out), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["J"] == pytest.approx(tuned["J"], rel=1e-12)
    rc = main(["audit", "--gains-file", str(out), "--out-dir", str(tmp_path / "audit")])
    assert rc in (0, 1)
    assert (tmp_path / "audit").is_dir()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "--arm", "nope.urdf"], "cannot read arm file nope.urdf"),
        (["simulate", "--arm", "ur6"], "did you mean 'ur5'"),
        (["simulate", "--tip", "x"], "--tip and --base need --arm FILE.urdf"),
        (["simulate", "--arm", "planar-2", "--tip", "x"], "tip and base apply to URDF arms only"),
        (["simulate", "--arm", "ur5", "--plant-param", "m7=1"], "m7"),
        (["simulate", "--arm", "ur5", "--arm-param", "m2=-1"], "mass must be >= 0"),
    ],
)
def test_bad_arm_options_are_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_paper_toml_is_the_papers_arm():
    """The paper's arm written as an arm file gives the paper's SymPy model (RNEA/CRBA of
    point masses on massless links against Appendix A's derivation)."""
    path = files("armsmc") / "arms" / "paper.toml"
    as_file, paper = load_arm(str(path)), load_arm("paper")
    assert as_file.param_names == paper.param_names and as_file.joint_names == ("q1", "q2")
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)])
        par = rng.uniform(0.5, 2.0, 5)
        for f, g in zip(as_file.casadi_functions(), paper.casadi_functions(), strict=True):
            np.testing.assert_allclose(np.array(f(x, par)), np.array(g(x, par)), rtol=1e-12,
                                       atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_shipped_urdf_terms_equal_pinocchio(name):
    """``B``, ``C q̇ + G``, ``G`` of each shipped URDF against Pinocchio's ``crba``, ``rnea``
    and ``computeGeneralizedGravity`` on the same file, at nominal and at perturbed masses."""
    pin = pytest.importorskip("pinocchio")
    path = str(files("armsmc") / "arms" / f"{name}.urdf")
    desc = describe(name)
    rng = np.random.default_rng(5)
    worst = 0.0
    for k in range(12):
        model = pin.buildModelFromUrdf(path)
        scale = np.ones(desc.n) if k % 2 == 0 else rng.uniform(0.7, 1.3, desc.n)
        for j in range(1, model.njoints):
            I = model.inertias[j]
            model.inertias[j] = pin.Inertia(scale[j - 1] * I.mass, np.array(I.lever),
                                            np.array(I.inertia))  # fmt: skip
        data = model.createData()
        par = [desc.parameters[f"m{i + 1}"] * scale[i] for i in range(desc.n)] + [9.81]
        q, dq = rng.uniform(-np.pi, np.pi, desc.n), rng.uniform(-2, 2, desc.n)
        x = np.concatenate([q, dq])
        fB, fCq, fG = desc.casadi_functions()
        B, Cq, G = (np.array(f(x, par)) for f in (fB, fCq, fG))
        Bp = pin.crba(model, data, q)
        Bp = np.triu(Bp) + np.triu(Bp, 1).T
        h = pin.rnea(model, data, q, dq, np.zeros(desc.n))
        Gp = pin.computeGeneralizedGravity(model, data, q)
        for ours, theirs in ((B, Bp), (Cq.ravel() + G.ravel(), h), (G.ravel(), Gp)):
            worst = max(worst, float(np.abs(ours - theirs).max() / np.abs(theirs).max()))
    assert worst < 1e-9, worst


def test_campaign_on_an_arm_file_perturbs_the_named_parameters(tmp_path, capsys):
    from armsmc.experiments.campaign_spec import MonteCarlo

    mc = MonteCarlo(cases=4, perturb=10.0, each=(("m2", 30.0),))
    cases = mc.draw(ArmParams("planar-rigid-2"))
    assert all(set(c["factors"]) == {"m2"} for c in cases)
    assert max(abs(c["factors"]["m2"] - 1) for c in cases) > 0.1  # beyond the 10 % default
    assert MonteCarlo(cases=4).as_dict() == {"cases": 4, "sigma": 2.0, "perturb": 10.0, "seed": 0}
    argv = ["campaign", "--arm", "planar-rigid-2", "--runs", "2", "--wolves", "4",
            "--iterations", "2", "--mc", "2", "--horizon", "0.5", "--workers", "1",
            "--out-dir", str(tmp_path), "--name", "pr2", "--mc-perturb", "m2=30%"]  # fmt: skip
    assert main(argv) == 0
    readme = (tmp_path / "pr2" / "README.md").read_text()
    assert "Arm `planar-rigid-2`: m1 = 1, m2 = 1, g = 9.81." in readme
    assert "--mc-perturb m2=30%" in readme and "m2 is × (1 + u), u ~ U(±30 %)" in readme
    assert main(["campaign", "--check", "--out-dir", str(tmp_path), "--name", "pr2"]) == 0
    capsys.readouterr()
    assert main([*argv[:-2], "--mc-perturb", "M2=3"]) == 2
    assert "M2 is not a parameter of the arm" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("name", "needle"), [("q1", "is reserved"), ("dq2", "is reserved"), ("t", "is reserved"),
                         ("lambda", "not an identifier")]
)  # fmt: skip
def test_parameter_names_that_would_clash_are_refused(tmp_path, name, needle):
    path = tmp_path / "arm.toml"
    path.write_text(
        f"[parameters]\n{name} = 1.0\n[[joint]]\naxis = [0, 1, 0]\n[joint.link]\n"
        f'mass = "{name}"\ncom = [0, 0, 0.5]\n'
        "inertia = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.001]]\n"
    )
    with pytest.raises(ParameterError, match=needle):
        load_arm(path)


def test_the_readme_arm_file_loads(tmp_path):
    """The TOML arm file shown in README 'Real arms' is a valid arm."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("An arm TOML file says the same things by hand")
    block = text[start:].split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "my-arm.toml"
    path.write_text(block)
    arm = load_arm(path)
    assert arm.n == 1 and arm.param_names == ("m2", "g") and arm.torque_limits == (50.0,)
    assert arm.mass_matrix([0.3])[0, 0] == pytest.approx(0.001 + 0.01)  # izz + armature
    assert arm.friction([1.0])[0] == pytest.approx(0.1 + 0.2 * math.tanh(100.0))


def test_a_changed_file_changes_the_model_functions(tmp_path):
    """The CasADi functions the laws use are keyed by the description's digest: an arm file
    edited within one process is not served from the functions of its earlier text."""
    from armsmc.control.base import arm_functions

    path = tmp_path / "fric3.urdf"
    path.write_text(FRICTION_URDF)
    x, par = np.full(6, 0.3), [2.0, 1.5, 0.8, 9.81]
    before = np.array(arm_functions(str(path)).B(x, par))
    path.write_text(FRICTION_URDF.replace('<origin xyz="0.5 0 0"', '<origin xyz="0.7 0 0"'))
    after = np.array(arm_functions(str(path)).B(x, par))
    assert not np.allclose(before, after)
    np.testing.assert_allclose(after, load_arm(path).mass_matrix(x[:3]), rtol=1e-14)
