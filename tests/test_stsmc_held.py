"""Super-twisting SMC and sampled-data (held) control against independent NumPy closed
loops (``benchmarks/sampled_reference.py``, written from the equations, no armsmc), on the
paper's arm; and through the arms, the audit, tuning and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.analysis.audit import audit
from armsmc.cli import main
from armsmc.control.family import Gains
from armsmc.control.registry import FAMILIES
from armsmc.control.scenario import PAPER, default_scenario, preset
from armsmc.control.stsmc import lyapunov
from armsmc.errors import ParameterError
from armsmc.sim.simulate import rollout, rollout_batch, simulate
from benchmarks import sampled_reference as ref

ST = Gains("stsmc", n=2)
SHORT = PAPER.replace(horizon=2.0)


@pytest.mark.parametrize("period", [None, 0.001, 0.005])
def test_stsmc_matches_the_independent_closed_loop(period):
    scn = SHORT.replace(control_period=period)
    res = simulate(scn, ST)
    r = ref.simulate("stsmc", ST.as_dict(), T=2.0, control_period=period)
    assert not res.diverged and not r["diverged"]
    assert_allclose(res.J, r["J"], rtol=1e-12)
    assert_allclose(res.x, r["x"], rtol=1e-10, atol=1e-10)
    assert_allclose(res.xc, r["v"], rtol=1e-10, atol=1e-10)  # the law's own state v
    assert_allclose(res.tau, r["tau"], rtol=1e-10, atol=1e-9)
    assert rollout(scn, ST).J == res.J  # the rollout and the trajectory: the same loop


@pytest.mark.parametrize("name", ["nsmc-egwo", "pdsmc", "pd"])
@pytest.mark.parametrize("period", [0.001, 0.004])
def test_held_controllers_match_the_independent_closed_loop(name, period):
    g = preset(name)
    res = simulate(SHORT.replace(control_period=period), g)
    r = ref.simulate(g.controller, g.as_dict(), T=2.0, control_period=period)
    assert_allclose(res.J, r["J"], rtol=1e-12)
    assert_allclose(res.tau, r["tau"], rtol=1e-10, atol=1e-9)


def test_a_held_torque_is_constant_over_each_period():
    scn = SHORT.replace(control_period=0.004, torque_limit=(30.0, 30.0))
    res = simulate(scn, preset("ctlqr"))
    tau = res.tau[:-1].reshape(-1, 4, 2)
    assert np.all(tau == tau[:, :1, :]) and np.max(np.abs(res.tau)) <= 30.0


def test_held_at_dt_is_not_the_continuous_law():
    """With T = dt the law is evaluated once per step (every RK4 stage uses the torque of
    the step's start), not at every stage: a different closed loop."""
    g = preset("pd")
    held = simulate(SHORT.replace(control_period=SHORT.dt), g)
    cont = simulate(SHORT, g)
    assert held.J != cont.J and abs(held.J - cont.J) < 1e-2 * cont.J


@pytest.mark.parametrize("period", [0.0015, -1.0, 0.0])
def test_a_control_period_that_is_not_a_whole_multiple_of_dt_is_refused(period, capsys):
    with pytest.raises(ParameterError, match="control_period"):
        PAPER.replace(control_period=period)
    rc = main(["simulate", "--control-period", str(period), "--horizon", "0.1"])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "control_period" in err


def test_the_super_twisting_lyapunov_function_decreases_on_the_nominal_loop():
    """Moreno–Osorio: on the unperturbed algorithm V̇ = −|s|^(−½) ζᵀQζ < 0 for s ≠ 0; the
    exact V̇ of :func:`lyapunov` against a finite difference of V along a smooth path."""
    rng = np.random.default_rng(3)
    k1, k2 = 3.0, 5.0
    s = rng.uniform(-2, 2, 500)
    v = rng.uniform(-4, 4, 500)
    sdot = -k1 * np.sqrt(np.abs(s)) * np.sign(s) + v
    vdot = -k2 * np.sign(s)
    V, Vdot = lyapunov(s, v, sdot, vdot, k1, k2)
    assert np.all(V > 0) and np.all(Vdot < 0)
    h = 1e-7
    V2, _ = lyapunov(s + h * sdot, v + h * vdot, sdot, vdot, k1, k2)
    assert_allclose((V2 - V) / h, Vdot, rtol=1e-4, atol=1e-6)


def test_the_audit_holds_each_family_to_its_own_condition():
    st = audit(PAPER, ST, symbolic=False)
    assert st.figures["condition"] == "stsmc" and st.verdict == "pass"
    assert "Moreno–Osorio" in st.reasons[0]
    noisy = audit(PAPER.replace(noise_std=2.0, horizon=2.0), ST, symbolic=False)
    assert noisy.verdict == "fail" and noisy.figures["n_violations"] > 0
    held = audit(PAPER.replace(control_period=0.002), preset("nsmc-egwo"), symbolic=False)
    assert held.figures["condition"] == "sampled"
    assert "|s_i(t_{k+1})| < |s_i(t_k)|" in held.figures["condition_text"]
    assert audit(SHORT, preset("nsmc-egwo"), symbolic=False).figures["condition"] == "reaching"
    assert audit(SHORT, preset("pd"), symbolic=False).figures["condition"] == "none"


def test_the_sampled_condition_is_checked_at_the_control_instants():
    """A held tanh NSMC that reaches its boundary layer: |s| decreases at every control
    instant off the band, and the audit's instants are kT."""
    scn = PAPER.replace(control_period=0.002, switching="tanh", horizon=3.0)
    g = preset("nsmc").replace(gamma=0.0, mu=1.0, kp1=20.0, kp2=20.0, Ks=30.0)
    rep = audit(scn, g, symbolic=False)
    t = rep.signals.t
    assert_allclose(np.diff(t), 0.002, rtol=1e-9)
    s = rep.signals.s
    off = np.abs(s[:-1]) > rep.figures["band"]
    dec = np.abs(s[1:]) < np.abs(s[:-1])
    assert np.all(dec[off]) == (rep.figures["n_violations"] == 0)


@pytest.mark.parametrize("arm", ["planar-3", "ur5"])
def test_both_features_run_on_other_arms(arm):
    scn = default_scenario(arm).replace(horizon=1.0)
    n = scn.n
    g = FAMILIES["stsmc"].default_gains(n)
    for s in (scn, scn.replace(control_period=5 * scn.dt)):
        for gains in (g, FAMILIES["nsmc"].default_gains(n).replace(gamma=0.0, mu=1.0)):
            r = simulate(s, gains)
            assert not r.diverged and math.isfinite(r.J), (arm, s.control_period, gains)
            assert r.xc.shape == (s.n_steps + 1, n if gains.controller == "stsmc" else 0)
    # the compiled batch equals the single rollouts
    X = np.array([g.values(), g.replace(k1=20.0).values()])
    J = rollout_batch(scn, "stsmc", X)
    assert_allclose(J, [rollout(scn, g).J, rollout(scn, g.replace(k1=20.0)).J], rtol=0)


def test_tune_and_replay_a_super_twisting_controller(tmp_path, capsys):
    out = tmp_path / "st.json"
    args = ["tune", "--controller", "stsmc", "--horizon", "1", "--wolves", "6", "--iterations",
            "3", "--seed", "1", "--out", str(out), "--control-period", "0.002"]  # fmt: skip
    assert main(args) == 0
    data = json.loads(out.read_text())
    assert data["controller"] == "stsmc" and {"k1", "k2", "kp1", "gamma"} <= set(data["gains"])
    capsys.readouterr()
    assert main(["simulate", "--gains-file", str(out), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert_allclose(sim["J"], data["J"], rtol=1e-12)
    assert main(["simulate", "--controller", "stsmc", "--gains", "k1=5,k2=9", "--horizon",
                 "0.5", "--json"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["gains"]["k1"] == 5.0


def test_a_campaign_of_held_controllers_runs_and_checks(tmp_path, capsys):
    args = ["campaign", "--runs", "2", "--optimizers", "gwo", "--wolves", "4", "--iterations",
            "2", "--horizon", "0.5", "--control-period", "0.002", "--name", "held",
            "--out-dir", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    summary = json.loads((tmp_path / "held" / "summary.json").read_text())
    assert summary["inputs"]["spec"]["scenario"]["control_period"] == 0.002
    capsys.readouterr()
    assert main(["campaign", "--check", "--name", "held", "--out-dir", str(tmp_path)]) == 0


@pytest.mark.parametrize(
    "args",
    [["--controller", "stsmc"], ["--preset", "nsmc-egwo", "--control-period", "0.002"],
     ["--controller", "stsmc", "--control-period", "0.004", "--noise-std", "2"]],
)  # fmt: skip
def test_the_audit_report_renders_every_condition(args, tmp_path, capsys):
    assert main(["audit", *args, "--horizon", "1", "--out-dir", str(tmp_path), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    md = next(tmp_path.glob("*.md")).read_text(encoding="utf-8")
    assert rep["figures"]["condition"] in ("stsmc", "sampled")
    assert rep["figures"]["condition_text"].split(" (")[0][:40] in md
