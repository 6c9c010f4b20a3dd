"""``armsmc simulate`` and ``armsmc codegen`` from the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armsmc.cli.main import main
from armsmc.sim.generated import check_generated
from armsmc.sim.simulate import CSV_COLUMNS


def test_simulate_json_prints_the_objective(capsys):
    assert main(["simulate", "--preset", "pd", "--horizon", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["controller"] == "pd" and out["diverged"] is False
    assert out["J"] > 0 and len(out["ise"]) == 2


def test_simulate_writes_csv_and_plot(tmp_path, capsys):
    csv, png = tmp_path / "traj.csv", tmp_path / "traj.png"
    args = ["simulate", "--preset", "nsmc-egwo", "--horizon", "0.2", "--out", str(csv),
            "--plot", str(png)]  # fmt: skip
    assert main(args) == 0
    head = csv.read_text().splitlines()
    assert head[0] == ",".join(CSV_COLUMNS) and len(head) == 202
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 7], data[:, 1] - data[:, 5], atol=1e-12)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_diverged_run_says_why(capsys):
    assert main(["simulate", "--preset", "nsmc", "--horizon", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "J = inf" in out and "stiff" in out and "--dt" in out


def test_gains_and_controller_options(capsys):
    assert main(["simulate", "--controller", "smc", "--gains", "lam1=2,lam2=2,Ks=20",
                 "--horizon", "0.5", "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["gains"] == {"lam1": 2, "lam2": 2, "Ks": 20}  # SMC's own names (s = ė + λ e)


def test_gains_file_replays(tmp_path, capsys):
    f = tmp_path / "result.json"
    f.write_text(json.dumps({"controller": "nsmc", "gains": {"kp1": 100, "kd1": 10, "kp2": 100,
                 "kd2": 10, "Ks": 5, "gamma": 0, "mu": 1}}))  # fmt: skip
    assert main(["simulate", "--gains-file", str(f), "--horizon", "0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gains"]["kp1"] == 100


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--preset", "nsmc-foo"], "preset"),
        (["--controller", "lqr"], "controller"),
        (["--reaching", "fast"], "reaching"),
        (["--switching", "sgn"], "switching"),
        (["--dt", "0"], "dt"),
        (["--dt", "-1e-3"], "dt"),
        (["--horizon", "nan"], "horizon"),
        (["--phi", "0"], "phi"),
        (["--noise-std", "-2"], "noise_std"),
        (["--gains", "mu=0.5"], "mu"),
        (["--gains", "kp1=abc"], "kp1"),
        (["--gains", "kq1=3"], "kq1"),
        (["--controller", "smc", "--gains", "kp1=3"], "kp1"),
        (["--dt", "0.0003"], "whole number"),
        (["--gains-file", "/nonexistent/result.json"], "gains-file"),
        (["--backend", "gpu"], "backend"),
        (["--noise-seed", "x"], "seed"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle, capsys):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert needle in err[0]


def test_generated_sources_are_fresh(repo_root):
    assert check_generated(repo_root / "generated") == []


def test_codegen_check_detects_stale(tmp_path):
    assert main(["codegen", "--check", "--out", str(tmp_path)]) == 1
