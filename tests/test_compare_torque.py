"""``simulate --compare`` overlays the torque of every run beside its tracking error (issue
28, item 5)."""

from __future__ import annotations

import json

import numpy as np

from armsmc.cli import main
from armsmc.control.scenario import PAPER, preset
from armsmc.reports.figures import comparison_figure, read_run
from armsmc.sim.simulate import simulate


def test_the_overlay_draws_each_runs_torque_per_joint(tmp_path, capsys):
    a = tmp_path / "a.json"
    assert main(["simulate", "--preset", "pd", "--horizon", "0.3", "--save-run", str(a)]) == 0
    capsys.readouterr()
    run = read_run(a)
    assert run["trajectory"]["tau"].shape == (2, 301)
    res = simulate(PAPER.replace(horizon=0.2), preset("nsmc-egwo"))
    tr = run["trajectory"]
    fig = comparison_figure([("this", res.t, res.e, res.tau),
                             ("a", tr["t"], tr["e"].T, tr["tau"].T)])  # fmt: skip
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["e1 = q1 − qd1 [rad]", "tau1 [N m]", "e2 = q2 − qd2 [rad]", "tau2 [N m]"]
    tau2 = fig.axes[3].get_lines()
    np.testing.assert_array_equal(tau2[0].get_ydata(), res.tau[:, 1])
    np.testing.assert_array_equal(tau2[1].get_ydata(), tr["tau"][1])
    assert fig._suptitle.get_text() == "tracking error and torque of 2 runs"
    # Without torques (a run saved without them, or a caller's 3-tuples): the error alone.
    fig = comparison_figure([("this", res.t, res.e)])
    assert [ax.get_ylabel() for ax in fig.axes] == ["e1 = q1 − qd1 [rad]", "e2 = q2 − qd2 [rad]"]
    png = tmp_path / "cmp.png"
    args = ["simulate", "--preset", "nsmc-egwo", "--horizon", "0.2", "--compare", str(a),
            "--plot", str(png), "--json"]  # fmt: skip
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["compared"][0]["controller"] == "pd"
    assert png.stat().st_size > 0
    old = json.loads(a.read_text())
    del old["trajectory"]["tau"]
    a.write_text(json.dumps(old))
    assert "tau" not in read_run(a)["trajectory"]
    assert main(args) == 0
    capsys.readouterr()
