"""A campaign where every run diverges finishes and says so (issue 12, item 6).

A search box where every gain vector makes the closed loop blow up within the horizon: each
run's J is inf, so every statistic is inf or undefined, the rank-sum test has nothing to
rank and the figures have nothing finite to plot. The campaign must still write its summary,
README and figures, exit 0, and ``--check`` must find it fresh.
"""

from __future__ import annotations

import json
import math

import numpy as np

from armsmc.analysis.optimizer_stats import compare, describe_J
from armsmc.cli.main import main

#: kd ≈ 1 with kp ≈ 500, γ ≈ 1000, μ ≈ 5: every rollout diverges within 1 s.
DIVERGING_BOX = "kd1=1:1.001,kd2=1:1.001,kp1=499:500,kp2=499:500,gamma=999:1000,mu=4.9:5"


def test_a_campaign_where_every_run_diverges_finishes_with_a_summary(tmp_path, capsys):
    args = ["campaign", "--horizon", "1", "--bounds", DIVERGING_BOX, "--runs", "1",
            "--wolves", "6", "--iterations", "2", "--mc", "1", "--workers", "1",
            "--name", "alldiv", "--out-dir", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    assert "every run diverged" in out
    folder = tmp_path / "alldiv"
    for f in ("summary.json", "README.md", "convergence.png", "robustness.png"):
        assert (folder / f).is_file(), f
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    groups = summary["results"]["groups"]
    assert {g["optimizer"] for g in groups} == {"gwo", "egwo"}
    for g in groups:
        j = g["J"]
        assert j["n"] == j["n_diverged"] == 1
        assert j["best"] is None and j["std"] is None  # non-finite → null in the file
        assert j["undefined"] == {"std": "every run diverged"}
        assert g["near_best"]["n"] == 0  # a diverged run does not "find the best"
        assert g["robustness"]["pooled"]["n_diverged"] == 1
    (t,) = summary["results"]["tests"]
    for k in ("J", "robustness"):
        assert t[k]["statistic"] is None and t[k]["pvalue_two_sided"] is None
        assert t[k]["verdict"].startswith("not computed: every run of both optimizers diverged")
    readme = (folder / "README.md").read_text(encoding="utf-8")
    assert "**Every run of this campaign diverged**" in readme
    assert "| undefined |" in readme and "not computed" in readme
    # --check recomputes the statistics and the README from the files: fresh.
    check = ["campaign", "--check", "--name", "alldiv", "--out-dir", str(tmp_path),
             "--horizon", "1", "--bounds", DIVERGING_BOX, "--runs", "1"]  # fmt: skip
    assert main(check) == 0, capsys.readouterr().err
    # A second session (nothing left to do) rewrites the report the same way.
    assert main([*args, "--quiet"]) == 0
    assert (folder / "README.md").read_text(encoding="utf-8") == readme


def test_describe_j_names_what_is_undefined():
    assert "undefined" not in describe_J([1.0, 2.0, 4.0])
    d = describe_J([math.inf, math.inf])
    assert d["best"] == d["worst"] == d["mean"] == d["median"] == math.inf
    assert math.isnan(d["std"]) and d["undefined"] == {"std": "every run diverged"}
    d = describe_J([1.0, math.inf])
    assert d["best"] == 1.0 and d["undefined"] == {"std": "a run diverged (J = inf)"}
    assert describe_J([2.0])["undefined"] == {"std": "one value only"}
    d = describe_J([])
    assert d["n"] == 0 and all(math.isnan(d[k]) for k in ("best", "worst", "mean", "std"))


def test_compare_does_not_rank_when_every_run_diverged():
    c = compare([math.inf] * 3, [math.inf] * 3, "J")
    assert math.isnan(c["statistic"]) and math.isnan(c["pvalue_two_sided"])
    assert not c["significant"] and c["verdict"].startswith("not computed")
    # One finite value is something to rank: the test runs (diverged runs rank last).
    c = compare([1.0, math.inf, math.inf], [math.inf] * 3, "J")
    assert np.isfinite(c["statistic"]) and c["verdict"].startswith("not significant")
