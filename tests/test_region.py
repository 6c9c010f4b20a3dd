"""Region verification: interval evaluator, falsification, certification, answers, CLI."""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest

from armsmc.analysis import audit
from armsmc.analysis import region as R
from armsmc.analysis import region_problem as RP
from armsmc.analysis.interval import IntervalFunction
from armsmc.control import laws
from armsmc.control.scenario import PAPER, preset
from armsmc.errors import ParameterError

P_EGWO = np.array(preset("nsmc-egwo").law_vector(), float)


# --------------------------------------------------------------------------- interval


def _random_expr(rng, xs, depth):
    if depth == 0 or rng.random() < 0.2:
        if rng.random() < 0.8:
            return xs[rng.integers(len(xs))]
        return ca.SX(float(rng.uniform(-2, 2)))
    a = _random_expr(rng, xs, depth - 1)
    b = _random_expr(rng, xs, depth - 1)
    ops = [
        lambda: a + b,
        lambda: a - b,
        lambda: a * b,
        lambda: a / b,
        lambda: -a,
        lambda: a * a,
        lambda: ca.sqrt(ca.fabs(a)),
        lambda: ca.fabs(a) ** b,
        lambda: ca.fabs(a) ** 2.5,
        lambda: a**3,
        lambda: ca.sin(a),
        lambda: ca.cos(a),
        lambda: ca.tanh(a),
        lambda: ca.exp(ca.sin(a)),
        lambda: ca.log(ca.fabs(a) + 1),
        lambda: ca.fabs(a),
        lambda: ca.sign(a),
        lambda: ca.fmin(a, b),
        lambda: ca.fmax(a, b),
        lambda: ca.if_else(a < b, a, b),
        lambda: ca.if_else(a <= b, b, 2 * a),
        lambda: 1 / a,
        lambda: ca.atan(a),
        lambda: ca.logic_and(a > 0, b > 0) * a,
        lambda: ca.logic_not(a > b) + (a == b),
    ]
    return ops[rng.integers(len(ops))]()


def test_interval_encloses_random_expressions():
    rng = np.random.default_rng(7)
    x = ca.SX.sym("x", 3)
    xs = [x[0], x[1], x[2]]
    seen = set()
    for trial in range(300):
        expr = _random_expr(rng, xs, 4)
        f = ca.Function("f", [x], [expr])
        F = IntervalFunction(f)
        seen |= F.ops()
        c = rng.uniform(-3, 3, 3)
        if trial % 3 == 0:
            c[rng.integers(3)] = 0.0  # boxes touching and points at 0 (sign, fabs, pow)
        r = rng.uniform(0, 1.5, 3) * (rng.random(3) < 0.8)
        lo, hi = c - r, c + r
        pts = lo[:, None] + rng.random((3, 64)) * (hi - lo)[:, None]
        pts[:, 0] = c
        pts[:, 1] = lo
        pts[:, 2] = hi
        vals = np.array(f.map(64)(pts), float).ravel()
        (blo,), (bhi,) = F([(lo, hi)])[0]
        ok = ~np.isfinite(vals) | ((blo <= vals) & (vals <= bhi))
        assert ok.all(), (str(expr), lo, hi, vals[~ok], blo, bhi)
        # degenerate boxes: every point value enclosed
        (plo,), (phi_,) = (v[:, :] for v in F([(pts, pts)])[0])
        ok = ~np.isfinite(vals) | ((plo <= vals) & (vals <= phi_))
        assert ok.all(), (str(expr), vals[~ok])
    for op in (
        "pow",
        "constpow",
        "sin",
        "cos",
        "fabs",
        "sign",
        "fmin",
        "fmax",
        "div",
        "sq",
        "tanh",
        "exp",
        "log",
        "sqrt",
        "lt",
        "le",
        "if_else_zero",
    ):
        assert op in seen, op


def test_interval_sign_at_zero_and_outward_rounding():
    x = ca.SX.sym("x")
    F = IntervalFunction(ca.Function("f", [x], [ca.sign(x)]))
    assert [float(v) for v in np.ravel(F([(0.0 * np.ones(1), 0.0 * np.ones(1))])[0])] == [0, 0]
    (lo,), (hi,) = F([(np.array([-1.0]), np.array([0.0]))])[0]
    assert (lo, hi) == (-1.0, 0.0)
    # outward rounding: the exact real result lies inside, for each correctly rounded op
    from fractions import Fraction

    y = ca.SX.sym("y")
    cases = [
        (x * y, lambda a, b: a * b),
        (x + y, lambda a, b: a + b),
        (x - y, lambda a, b: a - b),
        (x / y, lambda a, b: a / b),
    ]
    for expr, exact in cases:
        H = IntervalFunction(ca.Function("h", [x, y], [expr]))
        for a, b in ((3.0, 0.1), (0.1, 0.7), (1.0, 3.0), (1e-3, 7.1)):
            (lo,), (hi,) = H([(np.array([a]), np.array([a])), (np.array([b]), np.array([b]))])[0]
            assert Fraction(lo) <= exact(Fraction(a), Fraction(b)) <= Fraction(hi), (expr, a, b)


def test_interval_unknown_op_is_named():
    x = ca.SX.sym("x")
    with pytest.raises(ParameterError, match="atan2"):
        IntervalFunction(ca.Function("f", [x], [ca.atan2(x, 1 + x)]))


# --------------------------------------------------------------------------- ṡ


def _paper_region(**kw):
    base = dict(e=((-math.pi, math.pi),) * 2, de=((-10.0, 10.0),) * 2, t=(0.0, 10.0))
    base.update(kw)
    return RP.Region(**base)


@pytest.mark.parametrize("reaching", ["decoupled", "torque", "paper"])
def test_error_form_equals_audit_sdot(reaching):
    scn = PAPER.replace(reaching=reaching)
    reg = _paper_region(plant={"M1": (0.7, 1.3), "M2": (0.8, 1.2)}, D=3.0)
    f = audit.sdot_function(laws.LawSpec.for_scenario(scn))
    for form in ("error", "direct"):
        pr = RP.build_problem(reg, scn, form=form)
        Z = R.sobol(pr, 32, 1)
        s, sd = pr.eval(Z, P_EGWO)
        for k in range(Z.shape[1]):
            rec = pr.decode(Z[:, k])
            out = f(
                np.r_[rec["q"], rec["dq"]],
                rec["t"],
                P_EGWO,
                PAPER.arm.as_vector(),
                list(rec["plant"].values()),
                [0.05, math.inf, math.inf],
                rec["d"],
            )
            ref = np.array(out[1], float).ravel()
            np.testing.assert_allclose(sd[:, k], ref, rtol=1e-9, atol=1e-9 * (1 + abs(ref).max()))
            np.testing.assert_allclose(s[:, k], np.array(out[0], float).ravel(), rtol=1e-12)


# --------------------------------------------------------------------------- verdicts


def test_nominal_decoupled_is_certified():
    reg = _paper_region(eta=0.1)
    pr = RP.build_problem(reg, PAPER)
    assert R.falsify(pr, P_EGWO, reg) == []
    res = R.certify(pr, P_EGWO, reg, RP.Settings(budget=100))
    assert res.verdict == "certified" and res.certified_fraction == 1.0
    # η above K_s cannot hold: ṡ_i = −K_s sign(s_i) gives exactly −K_s
    reg2 = _paper_region(eta=P_EGWO[4] * 1.01)
    assert R.certify(pr, P_EGWO, reg2, RP.Settings(budget=50)).verdict == "refuted"


def test_paper_reaching_refuted_and_replays(tmp_path):
    scn = PAPER.replace(reaching="paper")
    reg = _paper_region()
    rep = R.run(scn, preset("nsmc-egwo"), reg, RP.Settings(samples=512, budget=100), answers=False)
    assert rep.verdict == "refuted" and rep.counterexamples
    for c in rep.cex_dicts()[:3]:
        assert c["margin"] > 0
        out = R.replay(json.loads(json.dumps(c)))
        assert out["violates"] and out["margin"] > 0
        assert out["margin"] == pytest.approx(c["margin"], rel=1e-6)


def test_mutated_equivalent_control_is_refuted():
    """A sign flip in τ_eq (−K_v⁻¹(K_e ė + φ'ė) → +…), built by hand, is refuted."""

    def mutated(e, de, qd, dqd, ddqd, p, arm, plant, d, w, reaching):
        x = ca.vertcat(qd + e, dqd + de)
        Ke, Kv, Ks, _, _ = laws.unpack_gains(p)
        nom = laws.arm_sx(x, arm)
        dphi = laws.dphi_de(e, p)
        tau_eq = nom.Cq + nom.G + ca.mtimes(nom.B, ddqd + (Ke * de + dphi * de) / Kv)
        tau_s = -ca.mtimes(nom.B, Ks * w / Kv)
        ddq = laws.plant_accel(x, tau_eq + tau_s, plant, d)
        return laws.surface(e, de, p), Ke * de + Kv * (ddq - ddqd) + dphi * de

    reg = _paper_region()
    original = RP.sliding_sdot
    try:
        RP.sliding_sdot = mutated
        pr = RP.build_problem(reg, PAPER, form="direct")
    finally:
        RP.sliding_sdot = original
    cex = R.falsify(pr, P_EGWO, reg, RP.Settings(samples=256))
    assert cex and cex[0].margin > 0
    # the unmutated law passes the same search
    direct = RP.build_problem(reg, PAPER, form="direct")
    assert R.falsify(direct, P_EGWO, reg, RP.Settings(samples=256)) == []


# --------------------------------------------------------------------------- known answer


def _pendulum_problem(m0=1.0, L=1.0, g=9.81, p_mass=0.2, D=0.5):
    """One joint: ``m L² q̈ − m g L sin q = τ + …`` with the decoupled sign law (γ = 0),
    written directly (no error form): ``z = (e, ė, q_d, q̈_d, m, d)``."""
    z = ca.SX.sym("z", 6)
    e, de, qd, ddqd, m, d = (z[k] for k in range(6))
    w = ca.SX.sym("w", 1)
    p = ca.SX.sym("p", 7)
    Ke, Kv, Ks = p[0], p[1], p[4]
    q = qd + e
    a = ddqd - Ke * de / Kv - Ks * w / Kv
    tau = -m0 * g * L * ca.sin(q) + m0 * L**2 * a
    ddq = (tau + m * g * L * ca.sin(q)) / (m * L**2) + d
    s = Ke * e + Kv * de
    sdot = Ke * de + Kv * (ddq - ddqd)
    F = ca.Function("pend", [z, w, p], [s, sdot], ["z", "w", "p"], ["s", "sdot"])
    lo = np.array([-1.0, -1.0, -math.pi, -2.0, m0 * (1 - p_mass), -D])
    hi = np.array([1.0, 1.0, math.pi, 2.0, m0 * (1 + p_mass), D])
    pr = RP.Problem(F, ["e", "de", "qd", "ddqd", "m", "d"], lo, hi, meta={"reaching": "decoupled"})
    return pr


def test_one_joint_known_minimum_ks():
    pmass, D, eta, Ke, Kv = 0.2, 0.5, 0.1, 2.0, 1.0
    pr = _pendulum_problem(p_mass=pmass, D=D)
    A = 2.0 + Ke / Kv * 1.0 + 9.81  # sup |q̈_d − K_e ė / K_v − g sin q / L|
    exact = Kv * pmass * A + (1 + pmass) * (Kv * D + eta)
    reg = RP.Region(
        e=((-1, 1),),
        de=((-1, 1),),
        t=None,
        qd=((-math.pi, math.pi),),
        dqd=((0, 0),),
        ddqd=((-2, 2),),
        D=D,
        eta=eta,
    )
    p = np.array([Ke, Kv, 1.0, 1.0, 1.0, 0.0, 1.0])
    st = RP.Settings(budget=20000, ks_rtol=0.02, samples=1024)
    an = R.analytic_ks(pr, p, reg, st)
    assert an["Ks"] == pytest.approx(exact, rel=1e-3)
    res = R.min_ks(pr, p, reg, st, hi=an["Ks"])
    lo, hi = res["bracket"]
    assert res["Ks"] is not None and lo <= exact <= hi
    assert hi <= exact * (1 + 2 * st.ks_rtol)


@pytest.mark.parametrize("lift", [False, True])
def test_certified_boxes_contain_no_violation(lift):
    reg = RP.Region(
        e=((-0.5, 0.5),) * 2,
        de=((-1.0, 1.0),) * 2,
        t=(0.0, 1.0),
        plant={"M2": (0.95, 1.05)},
        D=1.0,
        eta=0.1,
    )
    pr = RP.build_problem(reg, PAPER, lift=lift)
    p = R._with_ks(P_EGWO, 60.0)
    res = R.certify(pr, p, reg, RP.Settings(budget=3000))
    cert = [(lo, hi) for lo, hi, st in res.leaves if st == "certified"]
    assert 0 < res.certified_fraction < 1 and len(cert) > 10
    rng = np.random.default_rng(3)
    for lo, hi in cert[:: max(1, len(cert) // 200)]:
        Z = lo[:, None] + rng.random((pr.nz, 50)) * (hi - lo)[:, None]
        Z = np.hstack([Z, lo[:, None], hi[:, None]])
        m, _, _ = R.margins(pr, Z, p, reg.eta, reg.eps)
        assert np.all(m <= 0), m.max()


# --------------------------------------------------------------------------- region file, CLI


def test_region_file_parses_and_rejects_bad_input(tmp_path):
    reg, st = RP.load_region("examples/region-paper.toml")
    assert reg.plant["M1"] == pytest.approx((0.8, 1.2)) and reg.D == 6.0
    assert reg.e[0] == pytest.approx((-math.pi, math.pi))
    bad = tmp_path / "bad.toml"
    bad.write_text("[region]\ne = [[-1, 1], [-1, 1]]\nde = [[-1, 1], [-1, 1]]\nplant = {Q = 1}\n")
    with pytest.raises(ParameterError, match="'Q' is not a parameter"):
        RP.load_region(bad)


def test_cli_region_json_and_replay(tmp_path, capsys):
    from armsmc.cli.main import main

    rf = tmp_path / "r.toml"
    rf.write_text('[region]\ne = ["-pi", "pi"]\n', encoding="utf-8")
    rf.write_text(
        '[region]\ne = [["-pi", "pi"], ["-pi", "pi"]]\nde = [[-10, 10], [-10, 10]]\n'
        "t = [0, 10]\nD = 0\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    rc = main(
        [
            "audit",
            "--region",
            str(rf),
            "--preset",
            "nsmc-egwo",
            "--reaching",
            "paper",
            "--budget",
            "50",
            "--no-answers",
            "--sampled",
            "--json",
            "--out-dir",
            str(out),
        ]
    )
    assert rc == 0
    obj = json.loads(capsys.readouterr().out)
    reg = obj["region"]
    assert reg["verdict"] == "refuted" and set(reg["boxes"]) >= {"e1", "de2", "t"}
    sd = reg["sampled_data"]
    assert sd["dt"] == 0.001 and len(sd["trajectory"]["band"]) == 2
    assert sd["region"]["points"] > 0
    c = reg["counterexamples"][0]
    assert {"q", "dq", "t", "plant", "d", "joint", "margin"} <= set(c) and c["joint"] in (1, 2)
    files = sorted(p.name for p in out.iterdir())
    assert any(f.endswith(".md") for f in files) and any(f.endswith(".png") for f in files)
    js = next(out.glob("*.json"))
    assert main(["audit", "--replay", str(js), "--index", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["replay"]["margin"] > 0
    assert main(["audit", "--replay", str(js), "--index", "99"]) == 2
    assert "armsmc: error: --index" in capsys.readouterr().err


def test_two_joint_nominal_known_answers():
    """Nominal plant: ṡ_i = −K_s sign(s_i) + K_v,i d_i, so the condition holds iff
    K_s ≥ max_i K_v,i D + η; the bisections land on it."""
    kv = max(P_EGWO[1], P_EGWO[3])
    reg = _paper_region(D=2.0, eta=0.1)
    pr = RP.build_problem(reg, PAPER)
    st = RP.Settings(samples=256, starts=2, budget=200, ks_rtol=0.01)
    exact = kv * 2.0 + 0.1
    res = R.min_ks(pr, P_EGWO, reg, st)
    lo, hi = res["bracket"]
    assert lo <= exact <= hi and hi <= exact * 1.02
    an = R.analytic_ks(pr, P_EGWO, reg, st)
    assert an["Ks"] == pytest.approx(exact, rel=1e-9)
    md = R.max_disturbance(lambda r: RP.build_problem(r, PAPER), P_EGWO, reg, st)
    d_exact = (P_EGWO[4] - 0.1) / kv
    lo, hi = md["bracket"]
    assert lo <= d_exact <= hi and md["D"] >= d_exact * 0.98


def test_band_along_counts_steps_outside_the_band():
    reach = np.linspace(1.0, 0.005, 50)
    chatter = 0.01 * (-1.0) ** np.arange(40)
    s = np.concatenate([reach, chatter])
    out = R.band_along(np.c_[s, s], 0.02)
    assert out["band"] == [0.01, 0.01] and out["step_violations"] == [0, 0]
    bad = s.copy()
    bad[10] = bad[9] + 0.1  # |s| grows once outside the band
    out = R.band_along(np.c_[s, bad], 0.02)
    assert out["step_violations"] == [0, 1] and out["first_violation_step"][1] == 9
    assert out["band"][1] == pytest.approx(bad[10])  # that step starts inside and stays
    never = R.band_along(np.c_[reach, reach], 0.02)
    assert never["band"] == [0.0, 0.0] and never["off_band_steps"] == [49, 49]
    # a constant offset (RK4's stages average sign(s) to 0) is a band without a sign change
    stuck = np.concatenate([reach, np.full(30, -0.004)])
    assert R.band_along(np.c_[stuck, stuck], 0.02)["band"] == [0.004, 0.004]


def test_interval_exact_results_stay_points():
    """μ − 1 at μ = 1 is exactly 0, so |e|^(μ−1) over a box touching e = 0 is [1, 1] (with
    plain outward rounding it was [0, inf])."""
    e, mu = ca.SX.sym("e"), ca.SX.sym("mu")
    F = IntervalFunction(ca.Function("f", [e, mu], [ca.fabs(e) ** (mu - 1), mu * 3 - 3]))
    (lo,), (hi,) = F([(np.array([0.0]), np.array([3.0])), (np.ones(1), np.ones(1))])[0]
    assert (lo, hi) == (1.0, 1.0)
    (lo,), (hi,) = F([(np.array([0.0]), np.array([3.0])), (np.ones(1), np.ones(1))])[1]
    assert (lo, hi) == (0.0, 0.0)


def test_coupling_does_not_amplify_the_switching_gain():
    """K_v1/K_v2 = 28 and ±20 % masses: K_v B_p⁻¹B K_v⁻¹ has a zero upper-right entry, so a
    large K_s certifies the whole paper region at once (naive intervals left it unknown
    after 20,000 boxes)."""
    g = np.array([9.674, 28.24, 5.287, 1.0, 1e5, 0.1462, 1.0])
    reg, _ = RP.load_region("examples/region-paper.toml")
    for lift in (False, True):
        pr = RP.build_problem(reg, PAPER, lift=lift)
        res = R.certify(pr, g, reg, RP.Settings(budget=50))
        assert res.verdict == "certified", (lift, res.fractions)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--region", "/nonexistent/r.toml"], "--region: cannot read"),
        (["--region", "examples/region-paper.toml", "--preset", "pd"], "sliding-mode"),
        (["--region", "examples/region-paper.toml", "--budget", "0"], "--budget must be"),
        (["--region", "examples/region-paper.toml", "--table1"], "does not take --table1"),
    ],
)
def test_cli_region_bad_input_is_one_line(argv, message, tmp_path, capsys):
    from armsmc.cli.main import main

    assert main(["audit", *argv, "--out-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("armsmc: error:") and message in err[0]
    assert not (tmp_path / "o").exists()


def test_region_check_is_fresh_ignores_timings_and_notices_changes(tmp_path, capsys):
    """``audit --region … --check``: a fresh run matches its own report; a changed wall
    time does not make it stale, a changed result does."""
    from armsmc.cli.main import main

    from .conftest import ROOT

    args = ["audit", "--region", str(ROOT / "examples" / "region-paper.toml"), "--preset",
            "nsmc-egwo", "--budget", "50", "--no-answers", "--out-dir", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    assert main([*args, "--check"]) == 0
    path = tmp_path / "region-nsmc-egwo-decoupled.json"
    data = json.loads(path.read_text())
    data["seconds"] = 1e6  # a wall time
    path.write_text(json.dumps(data))
    assert main([*args, "--check"]) == 0
    data["region"]["certified_fraction"] = 0.5  # a result
    path.write_text(json.dumps(data))
    capsys.readouterr()
    assert main([*args, "--check"]) == 1
    assert "certified_fraction" in capsys.readouterr().err
