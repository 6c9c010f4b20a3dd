"""Help texts, reports and figures sized and named from the arm, not from the paper's
(issue 28, item 3)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from armsmc.analysis.audit import audit
from armsmc.cli import main
from armsmc.control.scenario import PAPER, default_scenario, preset
from armsmc.params import ArmParams, arm_source_note
from armsmc.reports.audit import report_markdown

ROOT = Path(__file__).resolve().parents[1]
PAPER_NOTE = "the paper gives no arm parameters: these are assumed"


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize("command", ["simulate", "audit", "tune"])
def test_help_names_options_per_joint_and_by_the_arms_names(command, capsys):
    out = _help(command, capsys)
    assert "A,B" not in out and "default: the paper's)" not in out
    assert "--q0 Q1,...,QN" in out and "--dq0 V1,...,VN" in out
    assert "one per joint of the arm" in out
    assert "M1 … Mn, L1 … Ln, g for the paper's and the planar arms" in out
    assert "m1 … mn, g for a URDF arm" in out and "m_payload" in out
    assert "default: the arm's default scenario" in out


def test_the_package_is_not_described_as_for_one_arm():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert "for a 2-DOF robot arm" not in meta["description"]
    assert "robot arms" in meta["description"]


def test_only_the_paper_and_planar_arms_parameters_are_assumed():
    assert arm_source_note(ArmParams("paper")) == PAPER_NOTE
    assert arm_source_note(ArmParams("planar-4")) == PAPER_NOTE
    for arm in ("planar-rigid-2", "ur5"):
        note = arm_source_note(ArmParams(arm))
        assert "assumed" not in note and note.startswith("the values of the arm's description")
    assert arm_source_note(ArmParams("ur5", m6=0.7)).endswith(", except m6 as given")


def test_the_audit_of_a_described_arm_does_not_call_its_parameters_assumed():
    scn = default_scenario("planar-rigid-2").replace(horizon=0.05)
    rep = audit(scn, scn.gains, symbolic=False)
    assert rep.assumptions()["arm_note"] == arm_source_note(scn.arm)
    md = report_markdown(rep)
    assert PAPER_NOTE not in md and "the values of the arm's description" in md
    paper = audit(PAPER.replace(horizon=0.05), preset("pd"), symbolic=False)
    assert PAPER_NOTE in report_markdown(paper)


@pytest.mark.parametrize("panels", [3, 4, 8, 9])
def test_a_figure_title_never_overlaps_its_first_panel(panels):
    """The audit's figure has joints + 2 panels (8 at 6 joints, where the title sat on the
    first panel)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from armsmc.reports.figures import titled_layout

    fig, ax = plt.subplots(panels, 1, figsize=(9, 2.5 * panels), sharex=True)
    for a in ax:
        a.plot([0, 1], [0, 1e6], label="x")
        a.set_ylabel("s [rad/s]")
        a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    titled_layout(fig, "nsmc-decoupled-sign-0123abcd: FAIL", bottom=0.015)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    inv = fig.transFigure.inverted()
    title = fig._suptitle.get_window_extent(r).transformed(inv)
    first = ax[0].get_tightbbox(r).transformed(inv)
    plt.close(fig)
    assert title.y0 > first.y1 and title.y1 <= 1.0


def test_bench_quick_says_what_it_measures_beside_the_readmes_figures(monkeypatch, capsys):
    from armsmc.cli import bench as cli_bench

    canned = {
        "config": {"quick": True, "horizon": 0.2, "repeats": 3, "n_batch": 4},
        "ratios": {"c_rollout_ms": 0.5, "numpy_over_c": 30.0, "vm_over_c": 0.12,
                   "all_cores_over_one_core": 0.9, "tuning_wall_s": 0.1},
        "targets": [],
    }  # fmt: skip
    monkeypatch.setattr(cli_bench.bench, "run", lambda cfg, progress=None: canned)
    assert main(["bench", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "quick: T = 0.2 s (200 steps), 3 repeats, a population of 4" in out
    assert "the cost of each call dominates" in out
    assert f"README (T = 10 s, idle core): {cli_bench.README_CLAIMS}" in out
    assert "this run, quick: one rollout (C): 0.5 ms" in out and "VM / C = 0.12x" in out
