"""Tests for the code changes a mutation run showed the other tests miss (issue 12).

Each test is written against the public functions and an independent computation (numpy
by hand, ``numpy.random.default_rng``, the NumPy reference in
``benchmarks/numpy_reference.py``, the committed ``reports/paper/results.json``):

- the audit: samples on the surface (inside the band) are never violations; band exits
  are recorded when the trajectory leaves the band after reaching it;
- ``check_claims`` on the committed results gives the committed verdicts, and the
  velocity-settling and EGWO-within-40-iterations claims flip with their numbers;
- ``sat`` switching inside the boundary layer (``|s| < φ``) against the NumPy reference;
- the campaign's quartiles and ``describe_J`` on known data;
- the disturbance: one independent draw per step, exactly ``σ·default_rng(seed)
  .standard_normal((n, 2))``, and the compiled rollout uses the step's own draw;
- the divergence latch of the compiled path against the NumPy reference, including an
  excursion of the velocity alone.
"""

from __future__ import annotations

import copy
import math
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.analysis import audit as au
from armsmc.analysis.optimizer_stats import describe_J
from armsmc.control.scenario import GAIN_NAMES, PAPER, preset
from armsmc.experiments import reproduce as R
from armsmc.experiments.campaign import CampaignSpec, MonteCarlo, summarize
from armsmc.sim.simulate import rollout, rollout_batch, simulate

from .conftest import ROOT

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from benchmarks import numpy_reference as nr  # noqa: E402


def _ref_gains(g) -> dict:
    """The NumPy reference's gains dict of an armsmc Gains."""
    if g.controller == "smc":
        return {"lam1": g.lam1, "lam2": g.lam2, "Ks": g.Ks}
    if g.controller == "pd":
        return {k: getattr(g, k) for k in ("kp1", "kd1", "kp2", "kd2")}
    return g.as_dict()


# =========================================================================== audit

#: SMC with a wide boundary layer and a disturbance below K_s: inside the layer s sits near
#: φ d / K_s, so V̇ = sᵀṡ takes both signs there; off the layer V̇ < 0 throughout.
LAYER_NOISE = PAPER.replace(horizon=1.0, switching="sat", phi=0.5, noise_std=1.0, seed=5)


@pytest.fixture(scope="module")
def layer_noise_run():
    return simulate(LAYER_NOISE, preset("smc"))


def _independent_masks(rep):
    """On the surface, violations and band exits recomputed from s, V̇ and the band."""
    sg = rep.signals
    band = rep.figures["band"]
    on = np.max(np.abs(sg.s), axis=1) <= band
    viol = ~on & ~(sg.Vdot < 0)
    exits = np.zeros_like(on)
    if on.any():
        k = int(np.argmax(on))
        exits[k:] = ~on[k:]
    return on, viol, exits


def test_audit_samples_inside_the_band_are_not_violations(layer_noise_run):
    res = layer_noise_run
    rep = au.audit_trajectory(res, symbolic=False)
    sg = rep.signals
    assert rep.figures["band"] == LAYER_NOISE.phi
    assert_allclose(sg.s, res.s[: len(sg.s)], rtol=1e-12, atol=1e-12)  # the simulated s
    on, viol, _ = _independent_masks(rep)
    # The case matters: many samples inside the band have V̇ >= 0 ...
    assert int(np.sum(on & (sg.Vdot >= 0))) > 50
    # ... and none of them is a violation; off the band V̇ < 0 everywhere.
    assert not viol.any()
    assert np.array_equal(sg.violation, viol)
    assert rep.figures["n_violation_samples"] == 0 and rep.violations == []
    assert rep.figures["fraction_vdot_negative"] == 1.0
    assert rep.verdict == au.PASS


def test_audit_band_exits_are_recorded(layer_noise_run):
    # A band narrower than the noise floor of s: s reaches it and leaves it again.
    rep = au.audit_trajectory(layer_noise_run, band=0.01, symbolic=False)
    on, _, exits = _independent_masks(rep)
    assert on.any() and exits.sum() >= 10
    f = rep.figures
    assert f["reached"] is True and f["stays_in_band"] is False
    assert f["n_band_exit_samples"] == int(exits.sum())
    assert np.array_equal(rep.signals.band_exit, exits)
    d = np.diff(np.concatenate([[0], exits.astype(int), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    t = rep.signals.t
    assert [(b["t_start"], b["t_end"]) for b in rep.band_exits] == [
        (float(t[i]), float(t[j])) for i, j in zip(starts, ends, strict=True)
    ]
    assert rep.verdict == au.FAIL
    assert any("leaves it" in r for r in rep.reasons)
    # With the natural band (φ) the same trajectory stays in: exits depend on the band.
    wide = au.audit_trajectory(layer_noise_run, symbolic=False)
    assert wide.figures["stays_in_band"] is True and wide.band_exits == []


# =========================================================================== reproduce


@pytest.fixture(scope="module")
def committed_results(repo_root):
    return R.load_results(repo_root / "reports" / "paper" / "results.json")


def test_check_claims_reproduces_the_committed_verdicts(committed_results):
    """The committed verdicts were computed by check_claims from the committed numbers:
    recomputing them gives the same claims with the same verdicts, all of them."""
    res = committed_results
    got = R.check_claims(res)
    assert [c["claim"] for c in got] == [c["claim"] for c in res["claims"]]
    assert [c["verdict"] for c in got] == [c["verdict"] for c in res["claims"]]
    # The file has every kind of verdict, so an inverted or constant one shows.
    assert {c["verdict"] for c in got} == {"holds", "partly", "fails"}


def _claim(res, needle):
    (c,) = [c for c in R.check_claims(res) if needle in c["claim"]]
    return c


def test_velocity_settling_verdict_flips_with_the_numbers(committed_results):
    r = copy.deepcopy(committed_results)
    names = ["smc", "pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo"]
    needle = "fastest joint-velocity settling (Fig. 6) — Table 1 gains"
    for n in names:
        r["runs"][n]["velocity_settling_time"] = [1.0, 2.0]
    r["runs"]["nsmc-egwo"]["velocity_settling_time"] = [0.5, 0.7]
    assert _claim(r, needle)["verdict"] == "holds"
    r["runs"]["pdsmc"]["velocity_settling_time"] = [0.6, 0.6]  # a rival is faster
    assert _claim(r, needle)["verdict"] == "fails"
    r["runs"]["pdsmc"]["velocity_settling_time"] = [0.7, 0.3]  # a tie at the best
    assert _claim(r, needle)["verdict"] == "fails"
    r["runs"]["pdsmc"]["velocity_settling_time"] = [0.7, math.inf]  # never settles
    assert _claim(r, needle)["verdict"] == "holds"
    r["runs"]["nsmc-egwo"]["velocity_settling_time"] = [math.inf, 0.1]
    assert _claim(r, needle)["verdict"] == "fails"


@pytest.mark.parametrize(
    "egwo_at, gwo_reaches, verdict",
    [(10, False, "holds"), (10, True, "partly"), (60, False, "partly"), (60, True, "fails")],
)
def test_egwo_within_40_iterations_verdict_table(committed_results, egwo_at, gwo_reaches,
                                                 verdict):  # fmt: skip
    """EGWO reaches its final J at iteration ``egwo_at``; GWO's best reaches it or not."""
    r = copy.deepcopy(committed_results)
    n = 100
    he = [1.0 + (egwo_at - 1 - i) for i in range(egwo_at - 1)] + [1.0] * (n - egwo_at + 1)
    assert R.iterations_to_optimum(he) == egwo_at
    hg = [20.0] * (n - 1) + [0.9995 if gwo_reaches else 1.01]
    r["tuning"]["egwo"]["history"] = he
    r["tuning"]["gwo"]["history"] = hg
    c = _claim(r, "under 40 iterations")
    assert c["verdict"] == verdict
    assert ("GWO's best 0.9995 reaches it" if gwo_reaches else "does not reach it") in c["evidence"]


# =========================================================================== boundary layer


@pytest.mark.parametrize("reaching, specialise", [("decoupled", True), ("torque", False)])
def test_sat_inside_the_boundary_layer_matches_numpy(reaching, specialise):
    """SMC with sat and φ = 0.5 spends its last 0.4 s inside the boundary layer
    (|s_i| < φ on both joints), where sat(s/φ) and sign(s) differ: the compiled trajectory
    and the torque at every sample follow the NumPy reference's sat law."""
    phi, T = 0.5, 1.0
    g = preset("smc")
    scn = PAPER.replace(horizon=T, switching="sat", phi=phi, reaching=reaching)
    res = simulate(scn, g, specialise=specialise)
    inside = np.all(np.abs(res.s) < phi, axis=1)
    assert inside.sum() > 300 and inside[-1]
    # the layer is really entered: |s| well below φ, where sat is far from sign
    assert np.median(np.abs(res.s[inside])) < 0.3 * phi

    ref = nr.simulate("smc", _ref_gains(g), reaching=reaching, switching="sat", phi=phi, T=T)
    assert_allclose(res.x, ref["x"], rtol=1e-9, atol=1e-9)
    assert res.J == pytest.approx(ref["J"], rel=1e-10)

    # The law itself at the simulated in-layer states, against the reference's formula.
    law = nr.make_controller("smc", _ref_gains(g), reaching=reaching, switching="sat", phi=phi)
    sign_law = nr.make_controller("smc", _ref_gains(g), reaching=reaching, switching="sign")
    idx = np.flatnonzero(inside)[::25]
    for k in idx:
        q, dq = res.q[k], res.dq[k]
        tau_sat, s = law(res.t[k], q, dq)
        assert_allclose(res.s[k], s, rtol=1e-12, atol=1e-12)
        assert_allclose(res.tau[k], tau_sat, rtol=1e-10, atol=1e-9)
        tau_sign, _ = sign_law(res.t[k], q, dq)
        assert np.max(np.abs(tau_sign - tau_sat)) > 0.5  # the two laws differ here


# =========================================================================== campaign statistics


def _quartiles_by_hand(x):
    """Linear-interpolation quantiles (numpy's default) by hand: position (n-1)q."""
    x = np.sort(np.asarray(x, float))

    def q(p):
        pos = (len(x) - 1) * p
        lo = math.floor(pos)
        hi = min(lo + 1, len(x) - 1)
        return x[lo] + (pos - lo) * (x[hi] - x[lo])

    return q(0.25), q(0.5), q(0.75)


def test_describe_J_on_known_numbers():
    d = describe_J([4.0, 1.0, 10.0, 2.0, 3.0])
    assert d == {"n": 5, "n_diverged": 0, "best": 1.0, "worst": 10.0, "mean": 4.0,
                 "median": 3.0, "std": pytest.approx(math.sqrt(12.5), rel=1e-15)}  # fmt: skip
    d = describe_J([2.0, math.inf, 1.0, math.inf])
    assert d["n_diverged"] == 2 and d["worst"] == math.inf and d["median"] == math.inf
    assert describe_J([1.0, 3.0])["median"] == 2.0


def test_campaign_quartiles_on_known_data():
    """summarize() on hand-made records: the convergence band and the pooled robustness
    quartiles are numpy's 25th/50th/75th percentiles, checked also by hand."""
    spec = CampaignSpec("q", scenario=PAPER.replace(horizon=0.5), seeds=(0, 1, 2, 3, 4),
                        wolves=5, iterations=3, mc=MonteCarlo(cases=3))  # fmt: skip
    h = spec.settings_hash("base")
    mc = spec.mc.digest()
    finals = {"gwo": [4.0, 1.0, 10.0, 2.0, 3.0], "egwo": [0.5, 7.0, 1.5, 2.5, 6.0]}
    gains = dict(zip(GAIN_NAMES, (300.0, 20.0, 300.0, 20.0, 10.0, 500.0, 2.0), strict=True))
    runs, rob = {}, {}
    for o, Js in finals.items():
        for s, J in zip(spec.seeds, Js, strict=True):
            runs[("base", o, s, h)] = {
                "seed": s, "J": J, "initial_J": 20.0 + 3 * s, "history": [3 * J, 2 * J, J],
                "gains": gains, "nfev": 20, "wall_time": 1.0 + s,
            }  # fmt: skip
            rob[("base", o, s, h, mc)] = {"J": [J, 2 * J + s, J + s * s]}
    out = summarize(spec, runs, rob)
    groups = {g["optimizer"]: g for g in out["groups"]}
    assert set(groups) == {"gwo", "egwo"}
    for o, Js in finals.items():
        g = groups[o]
        curves = np.array([[20.0 + 3 * s, 3 * J, 2 * J, J] for s, J in enumerate(Js)])
        conv = g["convergence"]
        for key, p in (("q1", 25), ("median", 50), ("q3", 75)):
            assert_allclose(conv[key], np.percentile(curves, p, axis=0), rtol=1e-14)
        by_hand = np.array([_quartiles_by_hand(c) for c in curves.T])  # per iteration
        assert_allclose(conv["q1"], by_hand[:, 0], rtol=1e-14)
        assert_allclose(conv["q3"], by_hand[:, 2], rtol=1e-14)
        M = np.array([[J, 2 * J + s, J + s * s] for s, J in enumerate(Js)])
        pooled = g["robustness"]["pooled"]
        q1, med, q3 = _quartiles_by_hand(M.ravel())
        assert (pooled["q1"], pooled["median"], pooled["q3"]) == pytest.approx(
            (q1, med, q3), rel=1e-14
        )
        assert pooled["worst"] == M.max() and pooled["n"] == 15
        assert g["J"]["median"] == float(np.median(Js))
    # the known data make 0.70 and 0.75 quantiles differ (so a wrong level shows)
    assert np.quantile(finals["gwo"], 0.70) != np.quantile(finals["gwo"], 0.75)


# =========================================================================== disturbance


def test_disturbance_draws_are_per_step_independent_and_seeded():
    sigma, seed = 2.0, 17
    scn = PAPER.replace(horizon=10.0, noise_std=sigma, seed=seed)
    n = scn.n_steps
    d = scn.disturbance()
    expected = sigma * np.random.default_rng(seed).standard_normal((n, 2))
    assert d.shape == (n, 2)
    assert np.array_equal(d, expected)  # bit for bit, row k = step k
    assert np.array_equal(scn.disturbance(seed=3),
                          sigma * np.random.default_rng(3).standard_normal((n, 2)))  # fmt: skip
    # one draw per step and joint: (almost) no two equal, std ≈ σ, mean ≈ 0 (n = 1e4)
    assert len(np.unique(d[:, 0])) == n and len(np.unique(d[:, 1])) == n
    assert_allclose(d.std(axis=0, ddof=1), sigma, rtol=0.03)
    assert np.all(np.abs(d.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    # independent between steps and joints: correlations within a few 1/sqrt(n)
    lag1 = [np.corrcoef(d[:-1, j], d[1:, j])[0, 1] for j in range(2)]
    assert max(abs(c) for c in lag1) < 4 / math.sqrt(n)
    assert abs(np.corrcoef(d[:, 0], d[:, 1])[0, 1]) < 4 / math.sqrt(n)
    assert not np.any(PAPER.replace(horizon=1.0).disturbance())  # σ = 0: zeros


def test_compiled_rollout_uses_each_steps_own_disturbance():
    scn = PAPER.replace(horizon=0.5, noise_std=2.0, seed=4)
    g = preset("nsmc-egwo")
    d = scn.disturbance()
    full = simulate(scn, g)
    assert np.array_equal(full.disturbance, d)
    k = 200
    cut = d.copy()
    cut[k:] = 0.0
    part = simulate(scn, g, disturbance=cut)
    # identical up to sample k (steps 0..k-1 share their d), different from sample k+1 on
    assert np.array_equal(part.x[: k + 1], full.x[: k + 1])
    assert np.all(np.any(part.x[k + 1 :] != full.x[k + 1 :], axis=1))
    # the default draw is the scenario's own, step by step, in rollout and batch too
    ro = rollout(scn, g)
    assert ro.J == rollout(scn, g, disturbance=d).J == full.J
    assert rollout_batch(scn, "nsmc", np.array([g.law_vector()]))[0] == full.J
    assert rollout(scn, g, disturbance=cut).J == part.J != full.J
    # and the trajectory is the NumPy reference's under the same per-step array
    ref = nr.simulate("nsmc", g.as_dict(), T=0.5, disturbance=d)
    assert_allclose(full.x, ref["x"], rtol=1e-9, atol=1e-9)
    assert full.J == pytest.approx(ref["J"], rel=1e-10)


# =========================================================================== divergence


def test_divergence_time_matches_numpy_reference():
    """Table 1's NSMC row at dt = 1 ms: compiled rollout and trajectory latch at the
    reference's step."""
    g = preset("nsmc")
    scn = PAPER.replace(horizon=0.5)
    ref = nr.simulate("nsmc", g.as_dict(), T=0.5, record=False)
    assert ref["diverged"]
    ro, res = rollout(scn, g), simulate(scn, g)
    assert ro.diverged and res.diverged
    assert ro.t_diverged == pytest.approx(ref["t_diverged"], abs=1e-12)
    assert res.t_diverged == pytest.approx(ref["t_diverged"], abs=1e-12)


def test_velocity_only_excursion_latches_divergence():
    """PD from q = 0 tracking the paper's reference: |q̇1| passes 5 rad/s at t = 0.214 s
    while |q| stays below 1.6 rad. With divergence_bound = 5 the run must diverge there,
    as the NumPy reference does."""
    g = preset("pd")
    scn = PAPER.replace(horizon=1.0, q0=(0.0, 0.0), divergence_bound=5.0)
    ref = nr.simulate("pd", _ref_gains(g), q0=(0.0, 0.0), T=1.0, bound=5.0)
    free = nr.simulate("pd", _ref_gains(g), q0=(0.0, 0.0), T=1.0)
    assert not free["diverged"] and np.max(np.abs(free["x"][:, 0:2])) < 5.0  # q never does
    assert ref["diverged"] and ref["t_diverged"] == pytest.approx(0.214, abs=1e-12)
    k = round(ref["t_diverged"] / scn.dt)
    assert np.max(np.abs(ref["x"][k, 2:4])) > 5.0 > np.max(np.abs(ref["x"][k - 1, 0:4]))
    ro, res = rollout(scn, g), simulate(scn, g)
    for r in (ro, res):
        assert r.diverged and r.J == math.inf
        assert r.t_diverged == pytest.approx(ref["t_diverged"], abs=1e-12)
    assert np.all(np.isfinite(res.x[:k])) and np.all(np.isnan(res.x[k:]))
    assert_allclose(res.x[:k], ref["x"][:k], rtol=1e-9, atol=1e-9)
    assert "diverged at t = 0.214 s" in res.diagnosis
    assert rollout_batch(scn, "pd", np.array([g.law_vector()]))[0] == math.inf


@pytest.mark.parametrize("specialise", [True, False])
def test_velocity_only_excursion_latches_in_the_nominal_loop(specialise):
    """Computed torque from q = 0 (the specialised nominal loop and the general one): the
    latch fires at the first step whose end state has |q̇| > bound, |q| staying below it
    (found on the same run with the default bound)."""
    g = preset("ctlqr")
    scn = PAPER.replace(horizon=1.0, q0=(0.0, 0.0))
    free = simulate(scn, g, specialise=specialise)
    assert not free.diverged
    bound = 5.0
    assert np.nanmax(np.abs(free.q)) < bound < np.nanmax(np.abs(free.dq))
    k = int(np.argmax(np.max(np.abs(free.x), axis=1) > bound))  # first sample outside
    tight = scn.replace(divergence_bound=bound)
    ro, res = rollout(tight, g, specialise=specialise), simulate(tight, g, specialise=specialise)
    for r in (ro, res):
        assert r.diverged and r.J == math.inf
        assert r.t_diverged == pytest.approx(k * scn.dt, abs=1e-12)
    assert np.array_equal(res.x[:k], free.x[:k]) and np.all(np.isnan(res.x[k:]))
