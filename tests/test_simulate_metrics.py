"""What ``armsmc simulate`` reports beyond J (armsmc.sim.metrics), its plots, ``--compare``,
and
the readability of the report figures (scales, ticks, units, legends)."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from armsmc.cli.main import main
from armsmc.control.scenario import PAPER, preset
from armsmc.params import ArmParams
from armsmc.sim import metrics

PNG = b"\x89PNG\r\n\x1a\n"


def _fake_run(tau, t=None, diverged=False):
    t = np.linspace(0.0, 1.0, len(tau)) if t is None else t
    return SimpleNamespace(t=t, tau=np.asarray(tau, float), diverged=diverged)


# --------------------------------------------------------------------------- metrics


def test_effort_chattering_and_peak_by_hand():
    # t = 0, 0.1, ..., 1; tau1 alternates 0, 2, 0, ... (10 jumps of 2); tau2 = t.
    t = np.linspace(0.0, 1.0, 11)
    tau = np.column_stack([2.0 * (np.arange(11) % 2), t])
    run = _fake_run(tau, t)
    assert metrics.peak_torque(run) == pytest.approx([2.0, 1.0])
    # Trapezoid: tau1² is 0 and 4 at the ends of every interval: 10 * 0.1 * 2 = 2;
    # tau2² = t²: sum of 0.05 (t_k² + t_{k+1}²) = 0.335 (the exact 1/3 plus 0.1²/6).
    assert metrics.control_effort(run) == pytest.approx([2.0, 0.335])
    # Total variation over T = 1 s: 10 * 2 and 1.
    assert metrics.chattering(run) == pytest.approx([20.0, 1.0])
    # Over 2 s the same variation is half as much per second.
    assert metrics.chattering(_fake_run(tau, 2 * t)) == pytest.approx([10.0, 0.5])


def test_a_diverged_run_has_infinite_effort_and_chattering():
    tau = np.array([[1.0, -3.0], [2.0, 1.0], [np.nan, np.nan]])
    run = _fake_run(tau, diverged=True)
    assert metrics.control_effort(run) == [math.inf, math.inf]
    assert metrics.chattering(run) == [math.inf, math.inf]
    assert metrics.peak_torque(run) == [2.0, 3.0]  # over the samples before it


def test_settling_and_overshoot_are_shared_with_reproduce():
    from armsmc.experiments import reproduce

    t = np.linspace(0, 1, 11)
    e = np.array([1, 0.5, 0.01, 0.2, 0.01, 0, 0, 0, 0, 0, 0.0])
    assert metrics.settling_time(t, e, 0.05) == pytest.approx(0.4)
    assert metrics.overshoot(t, e, 0.05) == pytest.approx(0.2)
    assert math.isnan(metrics.overshoot(t, e + 1, 0.05))  # never inside the band
    for name in ("settling_time", "overshoot", "run_metrics", "SETTLE_BAND", "SETTLE_BAND_V"):
        assert getattr(reproduce, name) is getattr(metrics, name)


@pytest.mark.parametrize(
    "changes,controller,expected",
    [
        ({}, "nsmc", True),
        ({}, "smc", True),
        ({}, "ctlqr", True),
        ({}, "pd", False),  # PD does not cancel the model
        ({"reaching": "torque"}, "nsmc", False),  # B⁻¹ K_s w(s) is left
        ({"reaching": "paper"}, "nsmc", False),
        ({"torque_limit": (50.0, 50.0)}, "nsmc", False),
        ({"plant": ArmParams(M2=2.5)}, "nsmc", False),  # plant ≠ nominal model
        ({"plant": ArmParams()}, "ctlqr", True),  # a plant equal to the model
    ],
)
def test_arm_independence_condition(changes, controller, expected):
    assert metrics.arm_independent(PAPER.replace(**changes), controller) is expected


def test_the_arm_note_is_true_and_printed_only_when_it_applies(capsys):
    from armsmc.sim.simulate import simulate

    scn = PAPER.replace(horizon=0.3)
    heavy = scn.replace(arm=ArmParams(M2=2.5, L1=1.5))
    a, b = simulate(scn, preset("nsmc-egwo")), simulate(heavy, preset("nsmc-egwo"))
    # What the note says: the states agree, only the torque differs.
    np.testing.assert_allclose(a.e, b.e, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(a.tau - b.tau)) > 1.0
    assert a.summary()["arm_independent"] and a.summary()["arm_note"]

    assert main(["simulate", "--preset", "nsmc-egwo", "--horizon", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "do not depend on the arm parameters" in out and "peak |tau|" in out
    assert main(["simulate", "--preset", "nsmc-egwo", "--horizon", "0.2",
                 "--reaching", "torque"]) == 0  # fmt: skip
    assert "arm parameters" not in capsys.readouterr().out
    assert main(["simulate", "--preset", "pd", "--horizon", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["arm_independent"] is False and out["arm_note"] == ""


def test_json_keeps_the_old_fields_and_adds_finite_metrics(capsys):
    assert main(["simulate", "--preset", "ctlqr", "--json"]) == 0  # the paper scenario
    out = json.loads(capsys.readouterr().out)
    old = ("controller", "gains", "J", "ise", "diverged", "t_diverged", "diagnosis",
           "peak_torque", "horizon", "dt", "backend", "scenario", "scenario_digest")  # fmt: skip
    assert all(k in out for k in old)
    for k in ("peak_torque", "effort", "chattering", "settling_time", "overshoot"):
        assert len(out[k]) == 2 and all(isinstance(x, float) and math.isfinite(x)
                                        for x in out[k]), k  # fmt: skip
    assert out["effort_total"] == pytest.approx(sum(out["effort"]))
    assert 0 < out["settling_time"][0] < 10 and out["settle_band"] == metrics.SETTLE_BAND


def test_printed_output_names_settling_and_overshoot(capsys):
    assert main(["simulate", "--preset", "ctlqr", "--horizon", "2"]) == 0
    out = capsys.readouterr().out
    for needle in ("peak |tau|", "effort", "chattering", "settling time", "overshoot", " s, "):
        assert needle in out, needle


# --------------------------------------------------------------------------- plots


def test_plot_of_a_sliding_run_adds_s_and_the_phase_portrait():
    from armsmc.reports.figures import simulation_figure
    from armsmc.sim.simulate import simulate

    scn = PAPER.replace(horizon=0.3)
    fig = simulation_figure(simulate(scn, preset("nsmc-egwo")))
    labels = [a.get_ylabel() for a in fig.axes]
    assert "s1 [rad/s]" in labels and "de2/dt [rad/s]" in labels and len(fig.axes) == 10
    fig = simulation_figure(simulate(scn, preset("pd")))
    assert len(fig.axes) == 6 and not any(lab.startswith("s1") for lab in
                                          (a.get_ylabel() for a in fig.axes))  # fmt: skip


def test_compare_overlays_saved_runs(tmp_path, capsys):
    a, b, png = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "cmp.png"
    assert main(["simulate", "--preset", "pd", "--horizon", "0.3", "--save-run", str(a)]) == 0
    assert main(["simulate", "--preset", "ctlqr", "--horizon", "0.5",
                 "--save-run", str(b)]) == 0  # fmt: skip
    saved = json.loads(a.read_text())
    assert saved["controller"] == "pd" and len(saved["trajectory"]["e"][0]) == 301
    capsys.readouterr()
    assert main(["simulate", "--preset", "nsmc-egwo", "--horizon", "0.4", "--compare",
                 str(a), str(b), "--plot", str(png), "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert [c["controller"] for c in out["compared"]] == ["pd", "ctlqr"]
    assert png.read_bytes()[:8] == PNG
    assert main(["simulate", "--preset", "pd", "--horizon", "0.1", "--compare", str(b),
                 "--plot", str(png)]) == 0  # fmt: skip
    assert f"compared with {b}: ctlqr, J = " in capsys.readouterr().out
    # The recorded scenario reads back (for every controller).
    from armsmc.control.scenario_file import scenario_from_dict

    assert scenario_from_dict(saved["scenario"]).digest() == saved["scenario_digest"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--compare", "{a}"], "--plot"),
        (["--compare", "{bad}", "--plot", "{png}"], "not a run saved"),
        (["--compare", "{missing}", "--plot", "{png}"], "cannot read"),
    ],
)
def test_compare_bad_input_is_one_line(tmp_path, capsys, args, needle):
    (tmp_path / "a.json").write_text("{}")
    (tmp_path / "bad.json").write_text(json.dumps({"gains": {}}))
    paths = {k: str(tmp_path / f"{k}.{'png' if k == 'png' else 'json'}")
             for k in ("a", "bad", "missing", "png")}  # fmt: skip
    argv = ["simulate", "--horizon", "0.1", *(x.format(**paths) for x in args)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err
    assert not (tmp_path / "png.png").exists()


# --------------------------------------------------------------------------- report figures


def _tick_gaps_px(ax) -> float:
    ys = [ax.transData.transform((0, y))[1] for y in ax.get_yticks()
          if ax.get_ylim()[0] <= y <= ax.get_ylim()[1]]  # fmt: skip
    return float(np.min(np.diff(sorted(ys))))


def test_audit_figures_have_units_and_ticks_that_do_not_collide():
    from armsmc.analysis import audit
    from armsmc.reports.audit import lyapunov_figure
    from armsmc.sim.simulate import simulate

    for g in (preset("nsmc-egwo"), preset("pdsmc"), preset("ctlqr")):
        rep = audit.audit_trajectory(simulate(PAPER.replace(horizon=1.0), g), symbolic=False)
        fig = lyapunov_figure(rep)
        fig.canvas.draw()
        ax = fig.axes
        assert ax[0].get_ylabel() == "s1 [rad/s]" and ax[3].get_ylabel() == "V̇ [rad²/s³]"
        assert "rad²/s²" in ax[2].get_ylabel()
        for a in (ax[0], ax[1], ax[3]):
            size = a.yaxis.get_ticklabels()[0].get_fontsize() * fig.dpi / 72
            assert _tick_gaps_px(a) > 1.5 * size, (g.controller, a.get_ylabel())
            assert len(a.get_yticks()) <= 7


def test_tune_convergence_is_on_a_log_axis():
    from armsmc.reports.tune import convergence_figure

    hist = [10.0, 5.0, 4.0] + [3.5] * 20 + [3.4999] * 70 + [3.49985] * 7
    fake = SimpleNamespace(
        initial_J=20.0, history=np.array(hist), J=hist[-1],
        settings=SimpleNamespace(method="egwo", wolves=20, iterations=100, seed=1),
        scenario=SimpleNamespace(name="paper", horizon=10.0, dt=1e-3),
    )  # fmt: skip
    fig = convergence_figure(fake)
    top, gap = fig.axes[:2]
    assert top.get_yscale() == "log" and gap.get_yscale() == "log"
    # The late improvement (1e-4 then 5e-5) is visible: the gap panel spans > 4 decades.
    lo, hi = gap.get_ylim()
    assert hi / lo > 1e4 and "J_final" in gap.get_ylabel()


def _overlaps(fig, legend, ax) -> bool:
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    lb, ab = legend.get_window_extent(r), ax.get_window_extent(r)
    return lb.overlaps(ab)


def test_paper_signal_figures_are_small_multiples_with_legends_off_the_data():
    from armsmc.reports import paper as P
    from armsmc.sim.simulate import simulate

    scn = PAPER.replace(horizon=0.5)
    sims = {n: simulate(scn, preset(n)) for n in ("smc", "pdsmc", "nsmc", "nsmc-gwo",
                                                    "nsmc-egwo", "ctlqr")}  # fmt: skip
    sims["nsmc-gwo-ours"] = sims["nsmc-egwo-ours"] = sims["ctlqr"]
    fig = P._signal_axes(sims, [n for n in P.FIGURE_RUNS if n in sims], lambda s: s.e,
                         "e{j} [rad]", "Fig. 5", reference=False)  # fmt: skip
    axes = fig.axes
    assert len(axes) == 4
    for a in axes:
        assert len(a.get_lines()) <= 5
    for a in axes:
        leg = a.get_legend()
        if leg is not None:
            assert all(not _overlaps(fig, leg, b) for b in axes)
    # The two Table 1 tuned runs are told apart by width and dash, not by colour alone.
    g, e = P._STYLE["nsmc-gwo"], P._STYLE["nsmc-egwo"]
    assert g["ls"] != e["ls"] and g.get("lw", 1.1) != e.get("lw", 1.1)
    # The diverging NSMC of Table 1 is labelled so, and does not set the y range.
    labels = [ln.get_label() for ln in axes[0].get_lines()]
    assert any("diverges" in lab for lab in labels)
    assert np.nanmax(np.abs(sims["nsmc"].tau)) > 1e6
    fig = P._signal_axes(sims, list(sims), lambda s: s.tau, "tau{j} [N m]", "torque")
    assert fig.axes[0].get_ylim()[1] < 1e4
