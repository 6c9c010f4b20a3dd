"""The pipeline on arms other than the paper's: planar-N closed loops against an independent
NumPy reference, the layout of the named vectors, the audit and tuning on a 3-joint arm,
per-controller tuning vectors, and the input errors of per-joint values."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from armsmc.cli import main  # noqa: E402
from armsmc.control.registry import controller as registry  # noqa: E402
from armsmc.control.scenario import PAPER, Gains, default_scenario, gain_names, preset  # noqa: E402
from armsmc.control.scenario_file import load_scenario  # noqa: E402
from armsmc.errors import ParameterError  # noqa: E402
from armsmc.params import ArmParams  # noqa: E402
from armsmc.sim.simulate import csv_columns, rollout, rollout_batch, simulate  # noqa: E402
from benchmarks import numpy_reference as nr  # noqa: E402
from benchmarks import planar_reference as pr  # noqa: E402

EXAMPLE = ROOT / "examples" / "planar-3.toml"


def _sine_reference(amps, freqs):
    A, W = np.asarray(amps, float), np.asarray(freqs, float)
    return (
        lambda t: A * np.sin(W * t),
        lambda t: A * W * np.cos(W * t),
        lambda t: -A * W * W * np.sin(W * t),
    )


def _per_joint(arm: ArmParams):
    d = arm.as_dict()
    n = arm.n
    return [d[f"M{i}"] for i in range(1, n + 1)], [d[f"L{i}"] for i in range(1, n + 1)], d["g"]


def test_planar_reference_is_the_hand_written_paper_model():
    """The kinematic NumPy model (any n) against the hand-written 2-DOF formulas: two
    independent references agree before either is used on the compiled code."""
    rng = np.random.default_rng(3)
    p = {"M1": 1.3, "M2": 0.7, "L1": 0.9, "L2": 1.4, "g": 9.81}
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-4, 4, 2)
        M, L = [p["M1"], p["M2"]], [p["L1"], p["L2"]]
        np.testing.assert_allclose(pr.inertia(q, M, L), nr.inertia(q, p), rtol=1e-13, atol=1e-13)
        want = nr.coriolis(q, dq, p) @ dq + nr.gravity(q, p)
        np.testing.assert_allclose(pr.bias(q, dq, M, L, p["g"]), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("model", "plant", "reaching", "switching"),
    [
        ("planar-1", None, "decoupled", "sign"),
        ("planar-3", None, "decoupled", "tanh"),
        ("planar-3", {"M3": 0.7, "L2": 1.2}, "torque", "sat"),
        ("planar-4", {"M1": 1.4}, "decoupled", "sign"),
    ],
)
def test_compiled_rollout_equals_numpy_reference(model, plant, reaching, switching):
    n = int(model.split("-")[1])
    amps, freqs = [0.4 + 0.1 * i for i in range(n)], [2.0 + i for i in range(n)]
    ref_txt = tuple(f"{a!r}*sin({w!r}*t)" for a, w in zip(amps, freqs, strict=True))
    gains = Gains(
        "nsmc",
        n=n,
        **{f"kp{i}": 40.0 + 7 * i for i in range(1, n + 1)},
        **{f"kd{i}": 4.0 + i for i in range(1, n + 1)},
        Ks=15.0,
        gamma=3.0,
        mu=1.4,
    )
    base = default_scenario(model)
    scn = base.replace(
        horizon=0.5,
        reference=ref_txt,
        q0=tuple(0.1 * (-1) ** i for i in range(n)),
        reaching=reaching,
        switching=switching,
        phi=0.3,
        plant=None if plant is None else base.arm.replace(**plant),
        gains=gains,
    )
    M, L, g = _per_joint(scn.arm)
    Mp, Lp, gp = _per_joint(scn.plant_params)
    want = pr.simulate(
        gains.as_dict(), _sine_reference(amps, freqs), reaching=reaching, switching=switching,
        phi=0.3, M=M, L=L, g=g, plant=(Mp, Lp, gp), q0=scn.q0, dq0=scn.dq0, T=0.5,
    )  # fmt: skip
    assert not want["diverged"]
    for specialise in (True, False):
        got = rollout(scn, gains, specialise=specialise)
        assert got.J == pytest.approx(want["J"], rel=1e-11)
        np.testing.assert_allclose(got.ise, want["ise"], rtol=1e-10)


def test_layout_moves_the_right_gains():
    """Every joint gets its own kp, kd: with distinct gains per joint the recorded surface
    and the PD torque are those of each joint's own gains (a permuted position in the
    layout would pair a joint with another's gains and fail)."""
    scn = default_scenario("planar-3").replace(horizon=0.3)
    kp, kd = [11.0, 23.0, 37.0], [2.0, 3.0, 5.0]
    named = {f"kp{i + 1}": kp[i] for i in range(3)} | {f"kd{i + 1}": kd[i] for i in range(3)}
    g = Gains("nsmc", n=3, **named, Ks=5.0, gamma=2.0, mu=1.5)
    r = simulate(scn, g)
    e, de = r.e, r.de
    s = np.array(kp) * e + np.array(kd) * de + 2.0 * np.sign(e) * np.abs(e) ** 1.5
    np.testing.assert_allclose(r.s, s, rtol=1e-9, atol=1e-12)
    pd = Gains("pd", n=3, **named)
    r = simulate(scn, pd)
    np.testing.assert_allclose(r.tau, -np.array(kp) * r.e - np.array(kd) * r.de, rtol=1e-12)
    # and swapping two joints' names swaps what each joint gets
    swapped = Gains("pd", n=3, **(named | {"kp1": kp[1], "kp2": kp[0]}))
    r2 = simulate(scn, swapped)
    np.testing.assert_allclose(r2.tau[:, 2], -kp[2] * r2.e[:, 2] - kd[2] * r2.de[:, 2], rtol=1e-12)
    assert not np.allclose(r2.tau[:, 0], r.tau[:, 0])


def test_gain_and_csv_names_are_sized_from_the_arm():
    assert gain_names(3) == ("kp1", "kd1", "kp2", "kd2", "kp3", "kd3", "Ks", "gamma", "mu")
    assert csv_columns(3)[:7] == ("t", "q1", "q2", "q3", "dq1", "dq2", "dq3")
    assert len(csv_columns(3)) == 1 + 6 * 3
    assert default_scenario("planar-5").gains.n == 5
    assert PAPER.gain_names == gain_names(2) and PAPER.to_dict()["arm"] == PAPER.arm.as_dict()


def test_audit_on_three_joints(tmp_path, capsys):
    out = ["--arm", "planar-3", "--horizon", "2", "--json", "--out-dir", str(tmp_path)]
    assert main(["audit", *out]) == 0
    good = json.loads(capsys.readouterr().out)
    assert good["verdict"] == "pass"
    main(["audit", *out, "--reaching", "paper"])
    bad = json.loads(capsys.readouterr().out)
    assert bad["verdict"] == "fail"


def test_small_tuning_improves_j_on_three_joints(tmp_path, capsys):
    out = str(tmp_path / "r.json")
    args = ["tune", "--config", str(EXAMPLE), "--horizon", "1", "--wolves", "6",
            "--iterations", "4", "--seed", "1", "--out", out, "--json"]  # fmt: skip
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["J"] < res["initial_J"]
    assert set(res["gains"]) == set(gain_names(3))
    # the result replays on the scenario it was tuned on
    assert main(["simulate", "--gains-file", out, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["J"] == pytest.approx(res["J"], rel=1e-12)


def test_example_file_runs_through_simulate(capsys):
    assert main(["simulate", "--config", str(EXAMPLE), "--horizon", "1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["ise"]) == 3 and math.isfinite(d["J"])
    assert load_scenario(EXAMPLE).arm.model == "planar-3"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--arm", "planar-9"], "unknown arm 'planar-9'"),
        (["--arm", "planar-3", "--q0", "1,2"], "--q0 needs 3"),
        (["--arm", "planar-3", "--reference", "sin(t); t"], "--reference needs 3"),
        (["--arm", "planar-3", "--torque-limit", "1,2"], "--torque-limit needs 1 or 3"),
        (["--arm", "planar-3", "--preset", "nsmc-egwo"], "2-joint arm"),
        (["--arm", "planar-3", "--arm-param", "M4=1"], "M4"),
        (["--arm", "planar-2", "--config", str(EXAMPLE)], "disagrees"),
    ],
)
def test_per_joint_input_errors_are_one_line(argv, needle, capsys):
    assert main(["simulate", *argv, "--horizon", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ('[arm]\nmodel = "planar-3"\n[reference]\nqd = ["sin(t)", "t"]\n', "reference.qd"),
        ('[arm]\nmodel = "planar-3"\n[initial]\nq = [0, 0]\n', "initial.q"),
        ('[arm]\nmodel = "planar-3"\n[gains]\nkp4 = 1\n', "kp4"),
        ('[arm]\nmodel = "planar-3"\n[bounds]\nkp4 = [1, 2]\n', "kp4"),
        ('[arm]\nmodel = "planar-7"\n', "planar-7"),
        ('[arm]\nmodel = "planar-3"\n[plant]\nmodel = "planar-2"\n', "plant.model"),
    ],
)
def test_toml_per_joint_errors_name_the_key(tmp_path, body, needle, capsys):
    f = tmp_path / "s.toml"
    f.write_text(body)
    assert main(["simulate", "--config", str(f), "--horizon", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_reference_as_keys_or_list_is_the_same_scenario(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('[arm]\nmodel = "planar-2"\n[reference]\nqd = ["sin(t)", "0.5*t"]\n')
    b.write_text('[arm]\nmodel = "planar-2"\n[reference]\nqd1 = "sin(t)"\nqd2 = "0.5*t"\n')
    assert load_scenario(a) == load_scenario(b)
    assert load_scenario(a).arm.model == "planar-2" and load_scenario(a).n == 2


# --------------------------------------------------------------------------- controllers


@pytest.mark.parametrize("name", ["pd", "smc", "pdsmc", "ctlqr"])
def test_rollout_batch_takes_a_controllers_own_vector(name):
    scn = PAPER.replace(horizon=0.3)
    reg = registry(name)
    lo, hi = np.array(list(reg.default_box(2).values())).T
    X = lo + np.random.default_rng(0).random((4, len(lo))) * (hi - lo)
    X[0, 0] = -1.0  # outside what the law accepts: inf, not an error
    J = rollout_batch(scn, name, X)
    assert J[0] == math.inf
    for row, j in zip(X[1:], J[1:], strict=True):
        assert j == rollout(scn, reg.from_tuning(row, 2)).J


def test_own_vectors_map_to_the_compiled_gains():
    g = registry("smc").from_tuning([0.5, 0.7, 0.9, 12.0], 3)
    assert g.as_dict() == {"lam1": 0.5, "lam2": 0.7, "lam3": 0.9, "Ks": 12.0}
    # SMC's s = ė + λ e is the sliding law's vector with kp = λ, kd = 1, γ = 0, μ = 1
    assert g.law_vector() == [0.5, 1.0, 0.7, 1.0, 0.9, 1.0, 12.0, 0.0, 1.0]
    assert registry("smc").tuning_vector(g) == [0.5, 0.7, 0.9, 12.0]
    assert registry("pd").tuning_names(3) == ("kp1", "kd1", "kp2", "kd2", "kp3", "kd3")
    assert registry("ctlqr").from_tuning([1e4, 1.0], 2) == preset("ctlqr")
    with pytest.raises(ParameterError, match="3 entries"):
        registry("pdsmc").from_tuning([1.0, 2.0], 1)
    assert set(registry("nsmc").presets(2)) == {"nsmc", "nsmc-gwo", "nsmc-egwo"}
    assert registry("nsmc").presets(2)["nsmc-egwo"] == preset("nsmc-egwo")
    assert set(registry("pd").presets(3)) == {"pd"} and registry("pd").presets(3)["pd"].n == 3
    from armsmc.control import sliding

    assert registry("pdsmc").law is sliding.LAW


@pytest.mark.parametrize("name", ["pd", "smc", "ctlqr"])
def test_tune_controller_improves_and_replays(name, tmp_path, capsys):
    out = tmp_path / "r.json"
    args = ["tune", "--controller", name, "--horizon", "1", "--wolves", "6", "--iterations",
            "4", "--seed", "2", "--out", str(out), "--json"]  # fmt: skip
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["controller"] == name and res["J"] <= res["initial_J"]
    assert main(["simulate", "--gains-file", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["J"] == pytest.approx(res["J"], rel=1e-12)


def test_tune_controller_box_names_are_its_own(capsys):
    assert main(["tune", "--controller", "pd", "--bounds", "Ks=1:2", "--horizon", "0.1"]) == 2
    assert "not a tuning parameter of pd" in capsys.readouterr().err
    assert main(["tune", "--controller", "pd", "--polish", "--horizon", "0.1"]) == 2
    assert "NSMC" in capsys.readouterr().err


def test_bench_arm_measures_one_arm(tmp_path, capsys):
    assert (
        main(["bench", "--arm", "planar-2", "--quick", "--out-dir", str(tmp_path), "--json"]) == 0
    )
    d = json.loads(capsys.readouterr().out)
    (row,) = d["arms"]
    assert row["arm"] == "planar-2" and row["joints"] == 2
    assert row["codegen"]["source_bytes"] > 0 and row["codegen"]["compile_s"] > 0
    for k in ("c_nominal", "c_general", "vm_nominal"):
        assert row["rollout"][k]["ms"] > 0 and math.isfinite(row["rollout"][k]["J"])
    assert row["tuning"]["J"] <= row["tuning"]["initial_J"]
    assert (tmp_path / "arms.json").is_file() and "planar-2" in (tmp_path / "README.md").read_text()
    for bad in ("paper", "planar-9"):
        assert main(["bench", "--arm", bad, "--quick"]) == 2
        assert "--arm" in capsys.readouterr().err


def test_campaign_on_a_planar_arm_replays_and_checks(tmp_path, capsys):
    args = ["campaign", "--arm", "planar-3", "--horizon", "0.5", "--runs", "1", "--optimizers",
            "egwo", "--wolves", "4", "--iterations", "2", "--mc", "2", "--mc-perturb", "10",
            "--name", "p2", "--out-dir", str(tmp_path), "--json"]  # fmt: skip
    assert main(args) == 0
    capsys.readouterr()
    assert main(["campaign", "--check", "--name", "p2", "--out-dir", str(tmp_path)]) == 0
    readme = (tmp_path / "p2" / "README.md").read_text(encoding="utf-8")
    assert "--arm planar-3 --horizon 0.5" in readme
    summary = json.loads((tmp_path / "p2" / "summary.json").read_text(encoding="utf-8"))
    (case,) = summary["results"]["mc_cases"][:1]
    assert set(case["factors"]) == {"M1", "M2", "M3", "L1", "L2", "L3"}
    capsys.readouterr()
    assert main(["simulate", "--gains-file", str(tmp_path / "p2" / "summary.json"), "--json"]) == 0
    best = json.loads(capsys.readouterr().out)["J"]
    assert best == pytest.approx(min(g["best_run"]["J"] for g in summary["results"]["groups"]))


def test_compare_overlays_runs_of_three_joints(tmp_path, capsys):
    run = tmp_path / "a.json"
    base = ["simulate", "--arm", "planar-3", "--horizon", "0.3"]
    assert main([*base, "--save-run", str(run)]) == 0
    png = tmp_path / "cmp.png"
    assert main([*base, "--preset", "pd", "--compare", str(run), "--plot", str(png)]) == 0
    assert png.stat().st_size > 0
