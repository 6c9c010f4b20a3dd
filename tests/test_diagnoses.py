"""Diagnoses that name what happened (issue 28, item 4): the audit puts a violation on
saturation when a torque sits on its limit, ``simulate`` says how long each joint's torque
sits on its limit, and a refused replay names the fields that differ."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from armsmc import __version__
from armsmc.analysis import conditions
from armsmc.analysis.audit import audit
from armsmc.cli import main
from armsmc.control.scenario import PAPER, preset
from armsmc.reports.audit import report_markdown
from armsmc.sim.metrics import limit_fractions
from armsmc.sim.simulate import simulate

#: The paper's arm from q(0) = (π, −π) with a 2 N m limit: NSMC-EGWO asks for far more at
#: the start, so both torques sit on the limit while V̇ ≥ 0.
LIMITED = PAPER.replace(horizon=0.3, torque_limit=(2.0, 2.0))


def test_a_violation_with_a_torque_on_its_limit_is_saturation_not_law():
    rep = audit(LIMITED, preset("nsmc-egwo"), symbolic=False)
    assert rep.verdict == "fail" and rep.violations
    first = rep.violations[0]
    assert first["t_start"] == 0.0 and first["cause"] == "saturation"
    assert first["saturated_joints"] == [1, 2]
    by = rep.figures["disturbance"]["violation_samples_by_cause"]
    assert by["saturation"] == first["n_samples"] and by["law"] == 0
    # The applied torque does sit on the limit over the whole interval.
    sim = rep.sim
    k = slice(0, first["n_samples"])
    assert np.all(np.any(np.abs(sim.tau[k]) >= 2.0 * (1 - 1e-12), axis=1))
    assert any("saturation: a torque sat on its limit" in r for r in rep.reasons)
    md = report_markdown(rep)
    assert "saturation (on the limit: joint 1, 2)" in md and "saturation 201" not in md
    assert f"saturation {by['saturation']}." in md


def test_without_a_torque_limit_the_causes_are_as_before():
    """No torque limit: no ``saturation`` key (the committed reports do not move)."""
    rep = audit(PAPER.replace(horizon=0.2, reaching="paper"), preset("nsmc-egwo"), symbolic=False)
    by = rep.figures["disturbance"]["violation_samples_by_cause"]
    assert set(by) == {"law", "disturbance", "mixed", "unknown"} and by["law"] > 0
    assert all("saturated_joints" not in r for r in rep.violations)


def test_cause_of_an_interval_from_its_samples():
    neg, pos = np.array([-1.0, -2.0]), np.array([1.0, 0.0])
    on, off = np.array([[True, False], [False, True]]), np.zeros((2, 2), bool)
    assert conditions.cause(neg, on) == "disturbance"  # the nominal condition holds
    assert conditions.cause(pos, on) == "saturation"
    assert conditions.cause(pos, off) == "law" and conditions.cause(pos, None) == "law"
    assert conditions.cause(pos, np.array([[True, False], [False, False]])) == "mixed"
    assert conditions.cause(np.array([-1.0, 1.0]), off) == "mixed"
    assert conditions.cause(np.full(2, np.nan), on) == "unknown"


def test_fraction_of_time_on_the_limit_per_joint(capsys):
    sim = simulate(LIMITED.replace(torque_limit=(50.0, 50.0)), preset("nsmc-egwo"))
    frac = limit_fractions(sim)
    want = [float(np.mean(np.abs(sim.tau[:, j]) >= 50.0 * (1 - 1e-12))) for j in range(2)]
    assert frac == want and 0.2 < frac[0] < 0.3 and 0.3 < frac[1] < 0.4
    args = ["simulate", "--preset", "nsmc-egwo", "--horizon", "0.3", "--torque-limit", "50"]
    assert main([*args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["on_torque_limit"] == pytest.approx(want, abs=0) and out["torque_limit"] == [50, 50]
    assert main(args) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if "on the torque limit" in x]
    assert line == [f"  on the torque limit (share of the samples): joint 1 {100 * want[0]:.3g} "
                    f"%, joint 2 {100 * want[1]:.3g} %"]  # fmt: skip
    # No limit: nothing to say, in the JSON as in the text.
    assert main(["simulate", "--preset", "pd", "--horizon", "0.05", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["on_torque_limit"] is None


def test_a_joint_without_a_limit_has_no_fraction():
    scn = SimpleNamespace(effective_torque_limit=(1.0, math.inf))
    tau = np.array([[1.0, 5.0], [0.5, 9.0], [-1.0, 0.0], [np.nan, 1.0]])
    assert limit_fractions(SimpleNamespace(scenario=scn, tau=tau)) == [0.5, None]
    none = SimpleNamespace(effective_torque_limit=None)
    assert limit_fractions(SimpleNamespace(scenario=none, tau=tau)) is None


def _result_file(tmp_path, scn) -> str:
    result = {
        "format": "armsmc.tune.result/1", "controller": "nsmc",
        "gains": scn.gains.as_dict(), "J": 1.0, "scenario": scn.to_dict(),
        "scenario_digest": scn.digest(), "armsmc_version": __version__,
    }  # fmt: skip
    path = tmp_path / "result.json"
    path.write_text(json.dumps(result), encoding="utf-8")
    return str(path)


def test_a_refused_replay_names_the_fields_that_differ(tmp_path, capsys):
    path = _result_file(tmp_path, PAPER.replace(horizon=0.2))
    assert main(["simulate", "--gains-file", path, "--horizon", "0.3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("armsmc: error: ")
    assert "tuned on another scenario: horizon (0.2 there, 0.3 here) differs; give" in err
    assert "--any-scenario" in err
    args = ["simulate", "--gains-file", path, "--horizon", "0.3", "--q0", "0,0",
            "--arm-param", "M2=2"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err
    for part in ("horizon (0.2 there, 0.3 here)", "arm.M2 (1.0 there, 2.0 here)",
                 "initial.q ([3.14", "here) differ;"):  # fmt: skip
        assert part in err, part
    assert main(["simulate", "--gains-file", path, "--horizon", "0.2", "--json"]) == 0
    capsys.readouterr()
