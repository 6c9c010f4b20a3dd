"""What a first-time user does: the Quickstart in a clean clone, missing extras, scenario
flags on the command line, replaying any result file that holds gains, strict options."""

from __future__ import annotations

import sys

import pytest

from armsmc.cli.main import main


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- the dask extra


def test_campaign_dask_without_extra_is_one_line_and_creates_nothing(tmp_path, capsys, monkeypatch):
    # Simulate an installation without the dask extra: importing it fails.
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setitem(sys.modules, "dask", None)
    code, out, err = _run(
        ["campaign", "--executor", "dask", "--runs", "1", "--iterations", "1", "--wolves", "3",
         "--mc", "0", "--horizon", "0.1", "--out-dir", str(tmp_path / "camp"), "--name", "x"],
        capsys,
    )  # fmt: skip
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "pip install" in lines[0] and ".[dask]" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "camp").exists()


# --------------------------------------------------------------------------- outputs


def _keys(obj) -> set[str]:
    if isinstance(obj, dict):
        return set(obj) | {k for v in obj.values() for k in _keys(v)}
    if isinstance(obj, list):
        return {k for v in obj for k in _keys(v)}
    return set()


def test_quickstart_leaves_a_clean_clone_clean(repo_root, tmp_path):
    """The Quickstart's first command (quick form) in a fresh clone: `git status` stays
    clean, the report lands in runs/, and its results.json holds no wall-clock times."""
    import json
    import os
    import shutil
    import subprocess

    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(repo_root), str(clone)], check=True)
    env = {**os.environ, "PYTHONPATH": str(clone / "src"), "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", "armsmc.cli.main", "reproduce", "--quick", "--quiet"],
        cwd=clone, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    status = subprocess.run(
        ["git", "status", "--porcelain"], cwd=clone, capture_output=True, text=True, check=True
    ).stdout
    assert status == "", status
    out = clone / "runs" / "paper-quick"
    assert (out / "README.md").is_file() and (out / "timings.json").is_file()
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert not _keys(results) & {"timings", "wall_time"}


def test_default_outputs_go_under_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(["audit", "--preset", "pd", "--horizon", "0.2", "--name", "a"], capsys)
    assert code == 0, err
    assert (tmp_path / "runs" / "audit" / "a.json").is_file()
    code, out, err = _run(
        ["tune", "--wolves", "3", "--iterations", "1", "--seed", "0", "--horizon", "0.2",
         "--quiet"], capsys,
    )  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "runs" / "tune-result.json").is_file()
    code, out, err = _run(
        ["campaign", "--runs", "1", "--optimizers", "egwo", "--wolves", "3", "--iterations", "1",
         "--mc", "0", "--horizon", "0.2", "--workers", "1", "--quiet"], capsys,
    )  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "runs" / "campaign" / "paper-modified-horizon-1" / "summary.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


@pytest.mark.parametrize(
    "argv, committed",
    [
        (["reproduce", "--check"], "reports/paper"),
        (["campaign", "--check", "--name", "paper-30"], "reports/campaign/paper-30"),
    ],
)
def test_check_still_checks_the_committed_reports(argv, committed, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing committed here: the check must look and fail
    code, out, err = _run(argv, capsys)
    assert code == 1
    assert committed in err


# --------------------------------------------------------------------------- scenario flags


def _scenario(argv):
    from armsmc.cli.main import build_parser
    from armsmc.cli.scenario import scenario_from_args

    return scenario_from_args(build_parser().parse_args(argv))[0]


def test_arm_plant_reference_and_initial_state_flags():
    from armsmc.control.scenario import PAPER

    scn = _scenario(["simulate", "--arm-param", "M2=2.5,L1=1.5"])
    assert (scn.arm.M2, scn.arm.L1, scn.arm.M1) == (2.5, 1.5, 1.0)
    assert scn.plant is None  # the plant is the nominal model
    scn = _scenario(["simulate", "--plant-param", "M2=2.5"])
    assert scn.arm == PAPER.arm
    assert scn.plant.M2 == 2.5 and scn.plant.L1 == PAPER.arm.L1
    scn = _scenario(["simulate", "--arm-param", "M1=2", "--plant-param", "L2=1.2"])
    assert (scn.plant.M1, scn.plant.L2) == (2.0, 1.2)  # the plant starts from the new arm
    scn = _scenario(["simulate", "--reference", "sin(t); 0.5*cos(t)"])
    assert scn.reference == ("sin(t)", "0.5*cos(t)")
    scn = _scenario(["simulate", "--q0", "pi/2,0", "--dq0", "0,1"])
    assert scn.q0 == pytest.approx((1.5707963267948966, 0.0)) and scn.dq0 == (0.0, 1.0)
    assert _scenario(["simulate", "--torque-limit", "50,80"]).torque_limit == (50.0, 80.0)
    assert _scenario(["simulate", "--torque-limit", "50"]).torque_limit == (50.0, 50.0)


def test_scenario_flags_equal_the_same_toml(tmp_path):
    from armsmc.control.scenario_file import load_scenario

    toml = tmp_path / "s.toml"
    toml.write_text(
        "horizon = 2.0\ntorque_limit = [50.0, 80.0]\n[arm]\nM2 = 2.5\nL1 = 1.5\n"
        '[plant]\nM2 = 3.0\nL1 = 1.5\n[reference]\nqd1 = "sin(t)"\nqd2 = "0.5*cos(t)"\n'
        "[initial]\nq = [1.0, -1.0]\ndq = [0.0, 0.5]\n"
    )
    flags = _scenario(
        ["simulate", "--horizon", "2", "--torque-limit", "50,80", "--arm-param", "M2=2.5,L1=1.5",
         "--plant-param", "M2=3", "--reference", "sin(t); 0.5*cos(t)", "--q0", "1,-1",
         "--dq0", "0,0.5"]
    )  # fmt: skip
    assert flags == load_scenario(toml)
    assert flags.digest() == load_scenario(toml).digest()


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--arm-param", "m2=2.5"], "did you mean 'M2'"),
        (["--arm-param", "M2"], "--arm-param: expected NAME=VALUE"),
        (["--arm-param", "M2=heavy"], "--arm-param: M2 needs a number"),
        (["--arm-param", "M2=-1"], "--arm-param: arm.M2 must be > 0"),
        (["--plant-param", "M3=1"], "--plant-param: 'M3' is not an arm parameter"),
        (["--reference", "sin(t)"], "--reference needs 2 expressions"),
        (["--reference", "sin(t); foo(t)"], "--reference: reference.qd2"),
        (["--q0", "1"], "--q0 needs 2"),
        (["--dq0", "1,2,3"], "--dq0 needs 2"),
        (["--q0", "1,x"], "--q0: "),
        (["--torque-limit", "50,80,90"], "--torque-limit needs 1 or 2"),
        (["--torque-limit", "fifty"], "--torque-limit: value 1 needs a number"),
        (["--torque-limit", "0"], "--torque-limit: scenario.torque_limit[0] must be > 0"),
    ],
)
def test_bad_scenario_flags_are_one_line(argv, needle, capsys):
    code, out, err = _run(["simulate", "--horizon", "0.1", *argv], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err, err


# --------------------------------------------------------------------------- replaying results


def _simulate_json(argv, capsys):
    import json

    code, out, err = _run(["simulate", *argv, "--json"], capsys)
    assert code == 0, err
    return json.loads(out)


def test_reproduce_results_replay_one_run(repo_root, capsys):
    import json

    path = repo_root / "reports" / "paper" / "results.json"
    recorded = json.loads(path.read_text(encoding="utf-8"))["runs"]
    for run in ("nsmc-egwo-ours", "pd"):
        res = _simulate_json(["--gains-file", f"{path}#{run}"], capsys)
        assert res["controller"] == recorded[run]["controller"]
        assert res["J"] == pytest.approx(recorded[run]["J"], rel=1e-9)
    code, out, err = _run(["simulate", "--gains-file", str(path)], capsys)
    assert code == 2 and "nsmc-egwo-ours" in err and len(err.strip().splitlines()) == 1
    code, out, err = _run(["simulate", "--gains-file", f"{path}#nsmc-egwo-our"], capsys)
    assert code == 2 and "did you mean 'nsmc-egwo-ours'" in err


def test_campaign_summary_replays_its_best_run(repo_root, capsys):
    import json

    path = repo_root / "reports" / "campaign" / "paper-30" / "summary.json"
    groups = json.loads(path.read_text(encoding="utf-8"))["results"]["groups"]
    best = min(g["best_run"]["J"] for g in groups)
    assert _simulate_json(["--gains-file", str(path)], capsys)["J"] == pytest.approx(best, rel=1e-9)
    gwo = next(g for g in groups if g["optimizer"] == "gwo")["best_run"]["J"]
    res = _simulate_json(["--gains-file", f"{path}#gwo"], capsys)
    assert res["J"] == pytest.approx(gwo, rel=1e-9)


def test_campaign_readme_shows_best_gains_in_full(repo_root, capsys):
    import json
    import shlex

    from armsmc.reports.campaign import render_readme

    path = repo_root / "reports" / "campaign" / "paper-30" / "summary.json"
    summary = json.loads(path.read_text(encoding="utf-8"))
    text = render_readme(summary)
    lines = [ln for ln in text.splitlines() if ln.startswith("armsmc simulate")]
    assert len(lines) == len(summary["results"]["groups"])
    for line, g in zip(lines, summary["results"]["groups"], strict=True):
        assert "…" not in line
        argv = shlex.split(line.split("  #")[0])[1:]
        res = _simulate_json(argv[1:], capsys)
        assert res["J"] == pytest.approx(g["best_run"]["J"], rel=1e-9)


# --------------------------------------------------------------------------- strict options


def test_abbreviated_options_are_rejected(capsys):
    from armsmc.cli.main import build_parser

    code, out, err = _run(["simulate", "--hor", "2"], capsys)
    assert code == 2 and "--hor" in err
    parser = build_parser()
    subs = next(a for a in parser._actions if a.dest == "command").choices
    assert not parser.allow_abbrev
    assert all(not p.allow_abbrev for p in subs.values()), [n for n, p in subs.items()
                                                            if p.allow_abbrev]  # fmt: skip


def test_case_insensitive_did_you_mean(tmp_path, capsys):
    code, out, err = _run(["simulate", "--preset", "NSMC-EGWO"], capsys)
    assert code == 2 and "did you mean 'nsmc-egwo'" in err
    toml = tmp_path / "s.toml"
    toml.write_text("[arm]\nm2 = 2.0\n")
    code, out, err = _run(["simulate", "--config", str(toml)], capsys)
    assert code == 2 and "did you mean 'M2'" in err


def test_a_modified_scenario_is_not_called_paper(tmp_path, capsys):
    from armsmc.control.scenario import PAPER

    assert PAPER.digest() == "fadb71dd113bc1d5"  # what the committed results record
    assert _simulate_json(["--horizon", "0.2"], capsys)["scenario"] == "paper (modified: horizon)"
    toml = tmp_path / "s.toml"
    toml.write_text('name = "paper"\nhorizon = 0.2\n')
    assert _simulate_json(["--config", str(toml)], capsys)["scenario"] == (
        "paper (modified: horizon)"
    )
    code, out, err = _run(["simulate", "--config", str(toml)], capsys)
    assert "scenario 'paper (modified: horizon)'" in out
    # The label is not part of the experiment: the digest is that of the same change in Python.
    assert (
        _scenario(["simulate", "--horizon", "0.2"]).digest() == PAPER.replace(horizon=0.2).digest()
    )
    # Options that leave the scenario as it is keep its name (and its digest).
    assert _scenario(["simulate", "--horizon", "10", "--dt", "0.001"]) == PAPER
    assert _scenario(["simulate", "--reaching", "paper"]).name == "paper"


def test_campaign_default_name_of_a_modified_scenario():
    from armsmc.cli.campaign import spec_from_args
    from armsmc.cli.main import build_parser

    args = build_parser().parse_args(["campaign", "--horizon", "0.2", "--runs", "2"])
    assert spec_from_args(args).name == "paper-modified-horizon-2"


def test_audit_table1_refuses_the_new_scenario_flags(capsys):
    code, out, err = _run(["audit", "--table1", "--arm-param", "M2=2"], capsys)
    assert code == 2 and "takes no --arm-param" in err
