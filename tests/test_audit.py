"""The Lyapunov reaching-condition audit: along trajectories (against theory and finite
differences), the symbolic audit (and that it can fail), the sliding-phase table against
closed forms and an independent ODE solve, and ``armsmc audit`` from the command line.

Every trajectory here is 1 s long (1000 steps), so the compiled libraries are shared with
the other test modules of the session.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.analysis import audit as au
from armsmc.cli.main import main
from armsmc.control import laws, sliding
from armsmc.control.scenario import PAPER, Gains, preset
from armsmc.errors import ParameterError
from armsmc.reports import audit as ra
from armsmc.sim.simulate import simulate

SHORT = PAPER.replace(horizon=1.0)


def smc(Ks: float) -> Gains:
    return Gains("smc", lam1=0.1, lam2=0.1, Ks=Ks)


# --------------------------------------------------------------------------- trajectories


def test_nsmc_decoupled_without_disturbance_passes():
    g = preset("nsmc-egwo")
    rep = au.audit(SHORT, g, symbolic=False)
    f = rep.figures
    assert rep.verdict == au.PASS
    assert f["n_off_surface"] == f["n_audited"] == 1001
    assert np.all(rep.signals.Vdot[~rep.signals.on] < 0)
    assert f["fraction_vdot_negative"] == 1.0 and rep.violations == []
    # theory: on the nominal plant ṡ = −K_s sign(s), so η_c = K_s and the band is 2 K_s dt
    assert f["eta_componentwise"] == pytest.approx(g.Ks, rel=1e-9)
    assert f["band"] == pytest.approx(2 * g.Ks * SHORT.dt, rel=1e-9)
    assert_allclose(rep.signals.Vdot, -g.Ks * np.abs(rep.signals.s).sum(axis=1), rtol=1e-9)
    # the surface is far: ‖s(0)‖∞/K_s is hundreds of seconds (docs/mathematics.md, "Where
    # the paper is wrong or silent")
    assert not f["reached"] and f["t_reach_bound_inf"] > 100


def test_audit_uses_the_simulated_surface_and_V():
    res = simulate(SHORT, preset("nsmc-egwo"))
    rep = au.audit_trajectory(res, symbolic=False)
    assert_allclose(rep.signals.s, res.s, rtol=1e-12, atol=1e-12)
    assert_allclose(rep.signals.V, 0.5 * np.sum(res.s**2, axis=1), rtol=1e-15)


def test_smc_reaches_the_surface_within_its_bound_and_stays():
    rep = au.audit(SHORT, preset("smc"), symbolic=False)
    f = rep.figures
    assert rep.verdict == au.PASS and f["stays_in_band"] is True
    # each |s_i| falls at exactly K_s: reached (into the band) just before ‖s(0)‖∞/K_s
    assert f["t_reach"] <= f["t_reach_bound_inf"] < f["t_reach"] + 2 * SHORT.dt
    assert f["t_reach_joint"][0] < f["t_reach_joint"][1] == f["t_reach"]


def test_paper_reaching_fails_from_t0():
    rep = au.audit(SHORT.replace(reaching="paper"), preset("nsmc-egwo"), symbolic=False)
    assert rep.verdict == au.FAIL
    first = rep.violations[0]
    assert first["t_start"] == 0.0 and first["cause"] == "law"
    assert rep.signals.Vdot[0] > 0 and rep.figures["eta"] < 0
    assert rep.figures["t_reach_bound_inf"] is None


def test_disturbance_above_Ks_is_blamed_on_the_disturbance():
    scn = SHORT.replace(controller="smc", noise_std=2.0, seed=3)
    low = au.audit(scn, smc(3.0), symbolic=False)  # 3 < ‖K_v d‖∞ at a quarter of the steps
    assert low.verdict == au.FAIL and low.violations
    assert all(v["cause"] == "disturbance" and v["n_Ks_gt_Kvd"] == 0 for v in low.violations)
    dist = low.figures["disturbance"]
    assert dist["violation_samples_Ks_gt_Kvd"] == 0
    assert dist["violation_samples_Ks_le_Kvd"] == low.figures["n_violation_samples"] > 0
    # the same states with d = 0 satisfy the condition: the disturbance tipped V̇ over
    sg = low.signals
    assert np.all(sg.Vdot_nominal[sg.violation] < 0) and np.all(sg.Vdot[sg.violation] >= 0)

    high = au.audit(scn, smc(20.0), symbolic=False)  # 20 > max ‖K_v d‖∞ over the run
    assert high.figures["disturbance"]["max_Kvd_inf"] < 20.0
    assert high.figures["disturbance"]["max_Kvd_inf"] > 3.0  # same d: the low case is real
    assert high.verdict == au.PASS and high.violations == []
    assert high.figures["reached"] and high.figures["stays_in_band"]


def test_exact_sdot_agrees_with_finite_differences_on_a_tanh_run():
    scn = SHORT.replace(switching="tanh", reaching="torque")
    res = simulate(scn, preset("nsmc-egwo"))
    sig = au.trajectory_signals(res)
    s, sdot = sig["s"], sig["sdot"]
    fd = (s[2:] - s[:-2]) / (2 * scn.dt)
    # ṡ is a difference of terms ~1e4 (∂s/∂x·ẋ) and varies with B(q): a real derivative
    assert np.ptp(sdot, axis=0).max() > 5
    assert_allclose(fd, sdot[1:-1], rtol=0, atol=1e-5 * np.abs(sdot).max())


def test_diverged_run_fails_and_audits_the_samples_before():
    rep = au.audit(SHORT, preset("nsmc"), symbolic=False)
    assert rep.verdict == au.FAIL and rep.figures["diverged"]
    assert "stiff" in rep.reasons[0] and "diverged" in rep.reasons[0]
    k = round(rep.sim.t_diverged / SHORT.dt)
    assert rep.figures["n_audited"] == k and np.all(np.isfinite(rep.signals.Vdot))


def test_pd_is_not_applicable():
    rep = au.audit(SHORT, preset("pd"), symbolic=False)
    assert rep.verdict == au.NOT_APPLICABLE and not rep.sliding["applicable"]
    assert rep.figures["band"] == 0.0 and np.all(np.isfinite(rep.signals.s))


def test_band_option_and_bad_band():
    rep = au.audit(SHORT, preset("smc"), band=0.5, symbolic=False)
    assert rep.figures["band"] == 0.5 and rep.figures["band_rule"].startswith("given")
    with pytest.raises(ParameterError, match="band"):
        au.audit_trajectory(rep.sim, band=-1.0)


# --------------------------------------------------------------------------- symbolic


@pytest.mark.parametrize(
    "reaching,switching",
    [("decoupled", "sign"), ("decoupled", "sat"), ("decoupled", "tanh"), ("torque", "sign"),
     ("torque", "tanh"), ("paper", "sign")],
)  # fmt: skip
def test_symbolic_audit_passes_for_every_law(reaching, switching):
    r = au.symbolic_audit(laws.LawSpec("sliding", reaching, switching), n_points=300)
    assert r["passed"], r["checks"]
    assert all(c["max_rel_error"] < 1e-11 for c in r["checks"])
    frac = r["fraction_vdot_negative"]
    if reaching == "decoupled":
        assert frac == 1.0 and r["sign_definite"]
    else:  # B⁻¹ is not diagonal: neither sign-definite, the paper law mostly positive
        assert 0 < frac < 1 and not r["sign_definite"]
        assert (frac > 0.5) == (reaching == "torque")


def test_symbolic_audit_catches_a_wrong_equivalent_control(monkeypatch):
    monkeypatch.setattr(sliding, "dphi_de", lambda e, p: 0 * e)  # drop φ'(e) ė from τ_eq
    r = au.symbolic_audit(laws.LawSpec("sliding", "decoupled", "tanh"), n_points=100)
    assert not r["passed"]
    bad = {c["name"]: c for c in r["checks"]}
    assert not bad["equivalent control alone"]["passed"] and bad["surface"]["passed"]
    assert bad["equivalent control alone"]["max_rel_error"] > 1e-3


def test_symbolic_audit_injected_wrong_reaching_term_is_caught():
    def wrong(spec, x, ref, p, arm, cfg, xc=None, parts=False):
        out = laws.control(spec, x, ref, p, arm, cfg, xc, parts=True)
        return dataclasses.replace(out, tau=out.tau_eq + 1.5 * out.tau_s, tau_s=1.5 * out.tau_s)

    r = au.symbolic_audit(laws.LawSpec("sliding", "decoupled", "sign"), n_points=50,
                          control=wrong)  # fmt: skip
    assert not r["passed"] and r["checks"][1]["passed"] and not r["checks"][2]["passed"]


def test_symbolic_audit_computed_torque_and_pd():
    ct = au.symbolic_audit(laws.LawSpec("ct"), n_points=100)
    assert ct["passed"] and ct["checks"][0]["max_rel_error"] < 1e-11
    pd = au.symbolic_audit(laws.LawSpec("pd"))
    assert pd["applicable"] is False and pd["passed"] is None


# --------------------------------------------------------------------------- sliding phase


def test_sliding_phase_linear_case_matches_closed_form():
    g = Gains("nsmc", 200.0, 30.0, 150.0, 10.0, 5.0, 40.0, 1.0)
    r = au.sliding_dynamics(g, [1.0, 2.0])
    for j, (kp, kd) in enumerate([(200.0, 30.0), (150.0, 10.0)]):
        row = r["joints"][j]
        a = (kp + 40.0) / kd
        assert row["kind"] == "linear"
        assert row["pole"] == pytest.approx(-a, rel=1e-12)
        assert row["time_to_2pct_from_e0"] == pytest.approx(math.log(50) / a, rel=1e-8)
        # step_info samples the response: within a few per cent of ln(50)/a
        assert row["settling_time"] == pytest.approx(math.log(50) / a, rel=0.05)


def test_sliding_phase_nonlinear_time_matches_an_ode_solve():
    from scipy.integrate import solve_ivp

    g = Gains("nsmc", 200.0, 30.0, 200.0, 30.0, 10.0, 800.0, 2.5)
    e0 = 1.3
    row = au.sliding_dynamics(g, [e0, e0])["joints"][0]
    assert row["kind"].startswith("linearised") and row["pole"] == pytest.approx(-200 / 30)
    assert row["rate_at_e0"] == pytest.approx((200 + 800 * 2.5 * e0**1.5) / 30, rel=1e-12)

    def rhs(t, e):
        return -(200 * e + 800 * np.sign(e) * np.abs(e) ** 2.5) / 30

    def hit(t, e):
        return e[0] - 0.02 * e0

    hit.terminal = True
    sol = solve_ivp(rhs, (0, 10), [e0], method="Radau", events=hit, rtol=1e-11, atol=1e-13)
    assert row["time_to_2pct_from_e0"] == pytest.approx(sol.t_events[0][0], rel=1e-6)
    assert row["time_to_2pct_from_e0"] < row["linear_time_to_2pct"]


def test_computed_torque_error_dynamics():
    g = preset("ctlqr")
    r = au.sliding_dynamics(g, [1.0, 1.0])
    poles = np.array([complex(*p) for p in r["joints"][0]["poles"]])
    assert_allclose(np.sort_complex(poles), np.sort_complex(np.roots([1, g.kd1, g.kp1])))


# --------------------------------------------------------------------------- names, checks


def test_default_names():
    assert au.default_name(PAPER, preset("nsmc-egwo")) == "nsmc-egwo-decoupled-sign"
    assert au.default_name(PAPER.replace(controller="pd"), preset("pd")) == "pd"
    custom = au.default_name(SHORT, preset("nsmc-egwo"))
    assert custom.startswith("nsmc-egwo-decoupled-sign-") and len(custom.split("-")[-1]) == 8
    assert au.default_name(PAPER, smc(3.0)).startswith("smc-decoupled-sign-")
    with pytest.raises(ParameterError, match="name"):
        au.check_name("../evil")


def test_json_and_text_differences():
    a = {"x": 1.0, "l": [1, 2.0], "run": {"elapsed_s": 1.0}, "s": "pass"}
    assert ra.json_differences(a, {**a, "x": 1.0 + 1e-9, "run": {"elapsed_s": 9.0}}) == []
    assert ra.json_differences(a, {**a, "x": 1.1}) == [".x: 1.0 != 1.1"]
    assert ra.json_differences(a, {**a, "s": "fail"})
    assert ra.text_differences("J = 1.2345 s", "J = 1.2346 s") == []
    assert ra.text_differences("J = 1.2345 s", "J = 1.3 s") == ["line 1: numbers differ"]
    assert ra.text_differences("verdict pass", "verdict fail") == ["line 1: text differs"]


# --------------------------------------------------------------------------- CLI


def test_cli_json_and_strict(tmp_path, capsys):
    out = ["--horizon", "1", "--out-dir", str(tmp_path)]
    assert main(["audit", "--preset", "nsmc-egwo", "--json", "--strict", *out]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["verdict"] == "pass" and doc["figures"]["fraction_vdot_negative"] == 1.0
    assert doc["symbolic"]["passed"] is True and doc["sliding_phase"]["applicable"]
    name = doc["name"]
    for suffix in (".md", ".json", "-lyapunov.png", "-phase.png"):
        assert (tmp_path / f"{name}{suffix}").exists()
    md = (tmp_path / f"{name}.md").read_text()
    assert md.startswith("# Lyapunov audit") and "**Verdict: PASS**" in md.splitlines()[2]

    paper = ["audit", "--preset", "nsmc-egwo", "--reaching", "paper", "--name", "p", *out]
    assert main([*paper, "--json"]) == 0  # without --strict a failing verdict exits 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "fail"
    assert main([*paper, "--strict"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_cli_check_detects_stale_reports(tmp_path, capsys):
    args = ["audit", "--preset", "smc", "--horizon", "1", "--out-dir", str(tmp_path),
            "--name", "r"]  # fmt: skip
    assert main(args) == 0
    assert main([*args, "--check"]) == 0
    doc = json.loads((tmp_path / "r.json").read_text())
    doc["run"]["elapsed_s"] = 123.0  # machine-dependent: ignored
    (tmp_path / "r.json").write_text(json.dumps(doc))
    assert main([*args, "--check"]) == 0
    doc["figures"]["eta"] *= 1.01
    (tmp_path / "r.json").write_text(json.dumps(doc))
    capsys.readouterr()
    assert main([*args, "--check"]) == 1
    assert "r.json" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--band", "-1"], "--band"),
        (["--band", "nan"], "--band"),
        (["--name", "a/b"], "--name"),
        (["--reaching", "fast"], "reaching"),
        (["--table1", "--preset", "pd"], "--table1"),
        (["--preset", "nsmc-foo"], "preset"),
    ],
)
def test_cli_bad_input_exits_2(args, needle, tmp_path, capsys):
    assert main(["audit", "--out-dir", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_committed_reports_are_fresh(repo_root, capsys):
    assert main(["audit", "--table1", "--check", "--out-dir",
                 str(repo_root / "reports" / "audit")]) == 0  # fmt: skip


def test_chain_rule_sdot_equals_automatic_differentiation_and_is_finite_at_zero_error():
    """ṡ written out with the analytic φ'(e) equals CasADi's ∂s/∂x·ẋ + ∂s/∂t away from
    e = 0, and stays finite (with φ'(0) = γ for μ = 1) where AD is NaN or wrong."""
    import casadi as ca

    from armsmc.analysis.audit import sdot_function
    from armsmc.control import laws

    spec = laws.LawSpec("sliding", "decoupled", "tanh")
    cl = laws.closed_loop(spec)
    ad = ca.Function(
        "ad", [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d],
        [ca.mtimes(ca.jacobian(cl.s, cl.x), cl.xdot) + ca.jacobian(cl.s, cl.t)],
    )  # fmt: skip
    f = sdot_function(spec)
    rng = np.random.default_rng(3)
    arm = np.array([1.0, 1.0, 1.0, 1.0, 9.81])
    plant = np.array([1.2, 0.9, 1.0, 1.1, 9.81])
    for _ in range(100):
        x = rng.uniform(-3, 3, 4)
        t = rng.uniform(0, 5)
        p = np.array([rng.uniform(1, 500), rng.uniform(1, 50), rng.uniform(1, 500),
                      rng.uniform(1, 50), rng.uniform(0.1, 50), rng.uniform(0, 1000),
                      rng.uniform(1, 5)])  # fmt: skip
        args = (x, t, p, arm, plant, [0.3, 1e9, 1e9], rng.normal(size=2))
        np.testing.assert_allclose(
            np.array(f(*args)[1]).ravel(), np.array(ad(*args)).ravel(), rtol=1e-9, atol=1e-6
        )
    # e = 0 exactly (q = q_d(0) = 0 at t = 0), μ = 1: φ'(0) = γ, finite.
    p = np.array([200.0, 30.0, 200.0, 30.0, 10.0, 800.0, 1.0])
    x0 = np.array([0.0, 0.0, 0.3, -0.2])
    s, sd, _ = (np.array(v).ravel() for v in f(x0, 0.0, p, arm, arm, [0.3, 1e9, 1e9], [0, 0]))
    assert np.all(np.isfinite(sd))
    # decoupled nominal loop: ṡ = −K_s tanh(s/φ) holds at e = 0 too (it needs φ'(0) = γ).
    np.testing.assert_allclose(sd, -10.0 * np.tanh(s / 0.3), rtol=1e-9, atol=1e-9)
