"""A payload at the tip (issue 28, item 5): its own mass, centre of mass and inertia, its mass
the parameter ``m_payload``, in the plant, the controller's model or both."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from armsmc.cli import main
from armsmc.control.scenario import default_scenario, preset
from armsmc.control.scenario_file import load_scenario, scenario_from_dict
from armsmc.errors import ArmsmcError
from armsmc.experiments.campaign_spec import MonteCarlo
from armsmc.models.arm import arm_key, describe, load_arm
from armsmc.models.crosscheck import compare
from armsmc.models.payload import PARAM, Payload
from armsmc.params import ArmParams
from armsmc.sim.simulate import rollout

DATA = Path(__file__).resolve().parent / "data"
INERTIA = ((0.002, 0.0001, 0.0), (0.0001, 0.003, 0.0), (0.0, 0.0, 0.0025))
RNG = np.random.default_rng(3)


def _states(n: int, k: int = 8):
    for _ in range(k):
        yield RNG.uniform(-np.pi, np.pi, n), RNG.uniform(-2, 2, n)


def _assert_same_dynamics(a, b, rtol=1e-13):
    for q, dq in _states(a.n):
        np.testing.assert_allclose(a.mass_matrix(q), b.mass_matrix(q), rtol=rtol, atol=1e-14)
        np.testing.assert_allclose(a.bias(q, dq), b.bias(q, dq), rtol=rtol, atol=1e-13)


@pytest.mark.parametrize("arm", ["planar-rigid-2", "ur5"])
def test_a_point_payload_at_the_last_links_com_is_that_much_more_mass(arm):
    """A point payload at the centre of mass of the last link (given in the tip's frame)
    gives the dynamics of the last link with the payload's mass added."""
    desc = describe(arm)
    last = desc.joints[-1].link
    T = np.eye(4) if desc.tip_frame is None else np.asarray(desc.tip_frame)
    com_tip = T[:3, :3].T @ (np.asarray(last.com) - T[:3, 3])  # the com, in the tip's frame
    key = arm_key(arm, payload=Payload(0.5, tuple(com_tip)))
    assert load_arm(key).param_names == (*desc.param_names, PARAM)
    heavier = load_arm(arm).with_parameters(**{last.mass: desc.parameters[last.mass] + 0.5})
    _assert_same_dynamics(load_arm(key), heavier)
    none = load_arm(key).with_parameters(**{PARAM: 0.0})  # m_payload = 0: no payload at all
    _assert_same_dynamics(none, load_arm(arm))


def test_a_payload_is_a_fixed_body_on_the_tip_as_a_urdf_writes_it(tmp_path):
    """The same payload written into the URDF as a fixed child of ``tool0`` (whose frame is
    rotated and offset from the last link's): the URDF reader merges it into the last body;
    ``[payload]`` moves its com and inertia from the tip's frame."""
    text = (DATA / "fixed_leaves.urdf").read_text(encoding="utf-8")
    load = (
        '<link name="load"><inertial><origin xyz="0.01 -0.02 0.05"/><mass value="0.7"/>'
        '<inertia ixx="0.002" ixy="0.0001" ixz="0" iyy="0.003" iyz="0" izz="0.0025"/>'
        '</inertial></link><joint name="tool0-load" type="fixed"><parent link="tool0"/>'
        '<child link="load"/></joint></robot>'
    )
    merged = tmp_path / "with_load.urdf"
    merged.write_text(text.replace("</robot>", load), encoding="utf-8")
    a = load_arm(arm_key(DATA / "fixed_leaves.urdf", "tool0",
                         payload=Payload(0.7, (0.01, -0.02, 0.05), INERTIA)))  # fmt: skip
    b = load_arm(str(merged), tip="load")
    extra = {k: v for k, v in b.parameters.items() if k != "m3"}
    a = a.with_parameters(**extra)  # the merged link's mass is b's m3
    _assert_same_dynamics(a.with_parameters(m3=b.parameters["m3"] - 0.7), b, rtol=1e-12)


@pytest.mark.parametrize("arm", ["planar-rigid-2", "ur5"])
def test_the_three_derivations_agree_with_a_payload(arm):
    """Newton–Euler/CRBA and the Lagrangian by AD (the combined body) against SymPy's
    closed form (the payload's energies added on their own)."""
    key = arm_key(arm, payload=Payload(0.8, (0.01, -0.02, 0.05), INERTIA))
    out = compare(key, samples=6)
    assert out["agree"] and out["sympy"], out["max_rel_diff"]


def _scenario_file(tmp_path, applies: str, extra: str = "") -> Path:
    cfg = tmp_path / f"{applies}.toml"
    cfg.write_text(
        'horizon = 0.2\n[arm]\nmodel = "planar-rigid-2"\n'
        f'[payload]\nmass = 0.5\ncom = [0.0, 0.0, 0.5]\napplies_to = "{applies}"\n{extra}',
        encoding="utf-8",
    )
    return cfg


def test_payload_in_the_plant_the_model_or_both(tmp_path):
    scns = {a: load_scenario(_scenario_file(tmp_path, a)) for a in ("both", "plant", "model")}
    both, plant, model = scns["both"], scns["plant"], scns["model"]
    assert both.arm.as_dict()[PARAM] == 0.5 and both.plant is None
    assert plant.arm.as_dict()[PARAM] == 0.0 and plant.plant.as_dict()[PARAM] == 0.5
    assert model.arm.as_dict()[PARAM] == 0.5 and model.plant.as_dict()[PARAM] == 0.0
    # A plant-only point payload at the link's com is the plant's m2 + 0.5: the same run.
    heavier = default_scenario("planar-rigid-2").replace(
        horizon=0.2, plant=ArmParams("planar-rigid-2", m2=1.5)
    )
    g = preset("nsmc", 2)
    assert rollout(plant, g).J == pytest.approx(rollout(heavier, g).J, rel=1e-12)
    # [plant] naming m_payload overrides applies_to; the recorded scenario replays.
    named = load_scenario(_scenario_file(tmp_path, "model", "[plant]\nm_payload = 0.3\n"))
    assert named.plant.as_dict()[PARAM] == 0.3
    again = scenario_from_dict(json.loads(json.dumps(plant.to_dict())))
    assert again.digest() == plant.digest() and again.plant == plant.plant


def test_m_payload_is_a_parameter_everywhere(tmp_path, capsys):
    cfg = _scenario_file(tmp_path, "both")
    assert main(["simulate", "--config", str(cfg), "--plant-param", "m_payload=0.9",
                 "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"].endswith("(modified: plant)")
    scn = load_scenario(cfg)
    mc = MonteCarlo(cases=3, each=((PARAM, 20.0),))
    assert mc.names(scn.arm) == (PARAM,)
    for case in mc.draw(scn.arm):
        p = mc.scenario(scn, case).plant.as_dict()[PARAM]
        assert 0.4 <= p <= 0.6 and p != 0.5
    # (Region files name plant parameters as the arm does; the region check itself runs on
    # the paper's arm only for now: analysis.region_problem.check_supported.)


@pytest.mark.parametrize(
    "payload,arm,needle",
    [
        ("mass = 0.5", "paper", "a payload needs a described arm"),
        ("mass = 0.5", "planar-3", "takes it as a larger tip mass M3"),
        ("com = [0, 0, 1]", "planar-rigid-2", "payload.mass is needed"),
        ("mass = -1", "planar-rigid-2", "payload.mass must be > 0 kg"),
        ("mass = 1\ncom = [0, 1]", "planar-rigid-2", "payload.com must be 3 finite numbers"),
        ("mass = 1\ninertia = [[1, 0, 0], [0, 1, 0], [0, 0, 3]]", "planar-rigid-2",
         "triangle inequality"),
        ("mass = 1\napplies_to = 'tool'", "planar-rigid-2", "payload.applies_to"),
        ("mass = 1\nvolume = 2", "planar-rigid-2", "unknown key payload.volume"),
    ],
)  # fmt: skip
def test_bad_payloads_are_one_line_exit_2(tmp_path, capsys, payload, arm, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f'horizon = 0.1\n[arm]\nmodel = "{arm}"\n[payload]\n{payload}\n', "utf-8")
    assert main(["simulate", "--config", str(cfg), "--preset", "pd"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("armsmc: error: ") and err.count("\n") == 1 and needle in err, err


def test_a_negative_payload_mass_is_refused_and_old_digests_stay():
    key = arm_key("planar-rigid-2", payload=Payload(0.5))
    with pytest.raises(ArmsmcError, match="m_payload must be >= 0"):
        ArmParams(key, m_payload=-0.1)
    with pytest.raises(ArmsmcError, match="has a payload already"):
        arm_key(key, payload=Payload(0.5))
    # Arms without a payload keep their description (and so their libraries' names).
    d = describe("ur5").to_dict()
    assert "payload" not in d and "tip_frame" not in json.dumps(d)
