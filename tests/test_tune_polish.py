"""``armsmc tune --polish``: GWO/EGWO then L-BFGS-B on the exact gradient, in a budget of
rollout equivalents; gains on the edge of the box are named."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from armsmc.cli.main import main
from armsmc.control.scenario import PAPER
from armsmc.tuning.polish import GRAD_COST, polish
from armsmc.tuning.tune import TuneSettings, tune

SCN = PAPER.replace(horizon=0.5)


def test_plain_settings_are_unchanged_by_the_new_options():
    """Without --polish/--budget the settings (and the campaign's hash of them) are today's."""
    s = TuneSettings(wolves=5, iterations=4, seed=1)
    assert set(s.as_dict()) == {"method", "wolves", "iterations", "seed", "emphasis", "bounds"}
    assert s.optimizer_iterations == 4 and s.polish_budget == 0.0


def test_budget_split_and_polish_improve_within_the_budget(tmp_path):
    s = TuneSettings(wolves=6, iterations=9, seed=3, polish=True)  # budget 60
    assert s.total_budget == 60
    assert s.optimizer_iterations == 7 and s.polish_budget == 60 - 6 * 8
    r = tune(SCN, s, executor="serial")
    plain = tune(SCN, TuneSettings(wolves=6, iterations=7, seed=3), executor="serial")
    assert r.polish["J_before"] == plain.J  # the optimizer part is the plain run, bit for bit
    assert r.J <= plain.J
    assert r.rollout_equivalents <= s.total_budget + 1e-9
    assert r.polish["cost"] == r.polish["gradient_evaluations"] * GRAD_COST


def test_resume_after_the_optimizer_finished_polishes_to_the_same_result(tmp_path):
    """A run killed during the polish leaves a checkpoint of the finished optimizer; the
    resumed run polishes again from it, to the identical result."""
    ck = tmp_path / "ck.json"
    s = TuneSettings(wolves=5, iterations=6, seed=2, polish=True)
    a = tune(SCN, s, executor="serial", checkpoint=ck)
    b = tune(SCN, s, executor="serial", checkpoint=ck, resume=True)
    assert b.sessions == 2
    assert a.J == b.J and a.gains == b.gains and a.polish["history"] == b.polish["history"]


def test_polish_respects_a_hard_budget_and_never_returns_worse():
    calls = []

    def fg(x):
        calls.append(x.copy())
        return float(np.sum((x - 0.3) ** 2)), 2 * (x - 0.3)

    r = polish(fg, [0.9, 0.9], [(0, 1), (0, 1)], budget=5 * GRAD_COST + 1)
    assert len(calls) <= 5 and r.cost <= 5 * GRAD_COST + 1
    r2 = polish(fg, [0.9, 0.9], [(0, 1), (0, 1)], budget=1000)
    assert r2.fun == pytest.approx(0.0, abs=1e-12)
    assert r2.x == pytest.approx([0.3, 0.3], abs=1e-6)

    def diverges(x):
        return math.inf, np.full(2, math.nan)

    r3 = polish(diverges, [0.5, 0.5], [(0, 1), (0, 1)], budget=3 * GRAD_COST)
    assert r3.fun == math.inf and not r3.success


def test_cli_names_gains_on_the_box_edge(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["tune", "--horizon", "0.5", "--wolves", "6", "--iterations", "9", "--seed", "1",
               "--polish", "--bounds", "Ks=0.1:0.2,kd1=1:1.5", "--out", str(out),
               "--executor", "serial", "--json"])  # fmt: skip
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    box = data["optimizer"]["bounds"]
    expect = {}
    for k, v in data["gains"].items():
        lo, hi = box[k]
        if v <= lo + 1e-6 * (hi - lo):
            expect[k] = "lower"
        elif v >= hi - 1e-6 * (hi - lo):
            expect[k] = "upper"
    assert data["at_bounds"] == expect and expect  # some gain ends on the edge here
    assert data["rollout_equivalents"] <= 6 * 10
    assert data["polish"]["J_after"] <= data["polish"]["J_before"]


@pytest.mark.parametrize("method", ["de", "de-polish", "cma", "random"])
def test_peers_run_in_the_same_harness_and_budget(method):
    s = TuneSettings(method=method, wolves=6, iterations=4, seed=5)  # budget 30
    a = tune(SCN, s, executor="serial")
    b = tune(SCN, s, executor="serial")
    assert a.J == b.J and a.gains == b.gains and a.nfev == b.nfev  # seeded: identical
    assert a.nfev <= s.total_budget
    if method == "random":
        assert a.nfev == s.total_budget
    assert a.to_dict()["nfev_history"][-1] == a.nfev


def test_peers_refuse_gwo_options():
    from armsmc.errors import ParameterError

    with pytest.raises(ParameterError, match="gwo/egwo"):
        TuneSettings(method="cma", polish=True)
    with pytest.raises(ParameterError, match="gwo/egwo"):
        TuneSettings(method="de", emphasis=(1.1, 1.0, 0.9))


def test_kill_9_during_the_polish_then_resume_equals_the_uninterrupted_run(tmp_path):
    """A real ``kill -9`` of ``armsmc tune --polish`` after the optimizer's last checkpoint
    (so during the polish): the resumed run ends with the uninterrupted run's result."""
    import signal
    import subprocess
    import sys
    import time

    from armsmc.tuning.tune import default_checkpoint

    armsmc = [
        sys.executable,
        "-c",
        "import sys; from armsmc.cli.main import main; sys.exit(main())",
    ]
    args = ["tune", "--horizon", "10", "--wolves", "5", "--budget", "400", "--polish",
            "--seed", "3", "--quiet", "--executor", "serial"]  # fmt: skip
    ref, out = tmp_path / "ref.json", tmp_path / "run.json"
    assert main([*args, "--out", str(ref)]) == 0
    expected = json.loads(ref.read_text())
    n_opt = TuneSettings(wolves=5, budget=400, polish=True).optimizer_iterations
    ck = default_checkpoint(out)
    killed = False
    for _ in range(3):  # the polish lasts a fraction of a second: retry if it was missed
        proc = subprocess.Popen([*armsmc, *args, "--out", str(out)], stderr=subprocess.DEVNULL)
        while proc.poll() is None:
            try:
                if json.loads(ck.read_text())["solver"]["nit"] >= n_opt:
                    proc.send_signal(signal.SIGKILL)
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.001)
        proc.wait(timeout=120)
        if proc.returncode == -signal.SIGKILL and not out.exists():
            killed = True
            break
        out.unlink(missing_ok=True)
    assert killed, "the polished run finished before the kill three times"
    assert main([*args, "--out", str(out), "--resume"]) == 0
    got = json.loads(out.read_text())
    for k in ("gains", "J", "history", "nfev", "polish", "rollout_equivalents"):
        assert got[k] == expected[k], k
    assert got["sessions"] == 2
