"""Optional terms of the tuning objective: control effort, chattering, a saturation limit."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from armsmc.cli.main import main
from armsmc.control.scenario import PAPER, preset
from armsmc.errors import ParameterError
from armsmc.sim.simulate import simulate
from armsmc.tuning.tune import TuneSettings, cost_terms, tune

SCN = PAPER.replace(horizon=0.5)
X = np.array(preset("nsmc-egwo").law_vector())


def test_objective_is_j_plus_weighted_effort_and_chattering():
    s = TuneSettings(effort_weight=1e-3, chattering_weight=1e-2)
    c = cost_terms(SCN, X, s)
    sim = simulate(SCN, preset("nsmc-egwo"))
    tau, t = sim.tau, sim.t
    effort = sum(np.trapezoid(tau[:, j] ** 2, t) for j in range(2))  # independent formula
    chat = sum(np.abs(np.diff(tau[:, j])).sum() for j in range(2)) / (t[-1] - t[0])
    assert c["J"] == sim.J
    assert c["effort_total"] == pytest.approx(effort, rel=1e-12)
    assert c["chattering_total"] == pytest.approx(chat, rel=1e-12)
    assert c["objective"] == pytest.approx(sim.J + 1e-3 * effort + 1e-2 * chat, rel=1e-12)
    assert c["peak_torque"] == pytest.approx(np.abs(tau).max(axis=0).tolist())


def test_saturation_limit_rejects_candidates_on_the_limit():
    scn = SCN.replace(torque_limit=(30.0, 30.0))
    free = cost_terms(scn, X, TuneSettings())
    assert free["saturation"] > 0.5  # Table 1's gains push far past 30 N m
    assert math.isfinite(free["objective"])
    capped = cost_terms(scn, X, TuneSettings(max_saturation=0.1))
    assert capped["objective"] == math.inf
    r = tune(scn, TuneSettings(wolves=5, iterations=3, seed=2, max_saturation=0.5),
             executor="serial")  # fmt: skip
    assert r.costs["saturation"] <= 0.5 or r.J == math.inf


def test_weights_change_what_is_tuned_and_are_recorded(tmp_path, capsys):
    out = tmp_path / "r.json"
    base = ["tune", "--horizon", "0.5", "--wolves", "5", "--iterations", "3", "--seed", "4",
            "--executor", "serial", "--json", "--out", str(out)]  # fmt: skip
    assert main(base) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*base, "--effort-weight", "0.01"]) == 0
    costly = json.loads(capsys.readouterr().out)
    assert "costs" not in plain["optimizer"] or plain["optimizer"].get("costs") is None
    assert plain["J"] == plain["costs"]["J"]  # no weights: the objective is the tracking J
    c = costly["costs"]
    assert costly["J"] == pytest.approx(c["J"] + 0.01 * c["effort_total"], rel=1e-12)
    assert c["effort_total"] <= plain["costs"]["effort_total"] * 1.5


def test_cost_options_are_checked(capsys):
    with pytest.raises(ParameterError, match="polish"):
        TuneSettings(polish=True, effort_weight=1.0)
    with pytest.raises(ParameterError, match="effort_weight"):
        TuneSettings(effort_weight=-1.0)
    with pytest.raises(ParameterError, match="max_saturation"):
        TuneSettings(max_saturation=1.5)
    assert main(["tune", "--horizon", "0.2", "--max-saturation", "0.1"]) == 2
    assert "torque-limit" in capsys.readouterr().err
