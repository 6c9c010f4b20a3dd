"""``armsmc reproduce --quick`` end to end, the report's tables, and data-driven verdicts."""

from __future__ import annotations

import copy
import json
import math
import struct

import pytest

from armsmc.cli.main import main
from armsmc.experiments import reproduce as R
from armsmc.reports import paper as P


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["reproduce", "--quick", "--quiet", "--out", str(out)]) == 0
    return out, R.load_results(out / "results.json")


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_every_file_is_produced(quick):
    out, res = quick
    names = {p.name for p in out.iterdir()}
    assert {"README.md", "results.json"} <= names
    expected = {"fig4_tracking.png", "fig5_error.png", "fig6_velocity.png",
                "fig7_convergence.png", "fig8_noise.png", "fig_torque.png"}  # fmt: skip
    assert expected <= names
    assert set(res["figures"]) == expected
    for f in expected:
        w, h = png_size(out / f)
        assert (w, h) == (P.FIG_SIZE[0] * P.FIG_DPI, P.FIG_SIZE[1] * P.FIG_DPI)
        assert (out / f).stat().st_size > 10_000


def _table(md: str, header_start: str) -> list[list[str]]:
    lines = md.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(header_start))
    rows = []
    for ln in lines[i + 2 :]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return rows


def _num(cell: str) -> float:
    if cell == "∞":
        return math.inf
    if cell == "—":
        return math.nan
    return float(cell)


def test_results_table_agrees_with_json(quick):
    out, res = quick
    md = (out / "README.md").read_text()
    rows = _table(md, "| controller | J |")
    by_label = {r[0]: r for r in rows}
    for name, run in res["runs"].items():
        row = by_label[run["label"]]
        for cell, value in ((row[1], run["J"]), (row[2], run["ise"][0]), (row[3], run["ise"][1]),
                            (row[6], run["peak_torque"][0]), (row[8], run["effort_total"]),
                            (row[9], sum(run["chattering"]))):  # fmt: skip
            v = _num(cell)
            if math.isinf(value):
                assert math.isinf(v)
            else:
                assert v == pytest.approx(value, rel=1e-3), name
        assert row[10] == run["audit"]["verdict"]


def test_claims_table_agrees_with_json(quick):
    out, res = quick
    md = (out / "README.md").read_text()
    rows = _table(md, "| # | claim |")
    assert len(rows) == len(res["claims"]) == len(R.check_claims(res))
    for row, claim in zip(rows, res["claims"], strict=True):
        assert row[2] == f"**{claim['verdict']}**"
    # The verdicts in the file are what check_claims computes from the numbers in it.
    assert [c["verdict"] for c in R.check_claims(res)] == [c["verdict"] for c in res["claims"]]


def _claim(res, needle):
    return next(c for c in R.check_claims(res) if needle in c["claim"])


def test_verdicts_flip_with_the_numbers(quick):
    _, res = quick
    r = copy.deepcopy(res)
    # EGWO lower than GWO: make GWO's history better than EGWO's and back.
    r["tuning"]["gwo"]["history"] = [x * 0.5 for x in r["tuning"]["egwo"]["history"]]
    assert _claim(r, "lower objective")["verdict"] == "fails"
    r["tuning"]["gwo"]["history"] = [x * 2.0 for x in r["tuning"]["egwo"]["history"]]
    assert _claim(r, "lower objective")["verdict"] == "holds"
    # With a campaign recorded, its significance decides (not the one run).
    r["campaign"] = {
        "source": "x",
        "n_egwo": 30,
        "n_gwo": 30,
        "median_egwo": 1.0,
        "median_gwo": 1.1,
        "mean_egwo": 1.0,
        "mean_gwo": 1.1,
        "pvalue_egwo_less": 0.01,
        "pvalue_two_sided": 0.02,
        "alpha": 0.05,
    }
    assert _claim(r, "lower objective")["verdict"] == "holds"
    r["campaign"]["pvalue_egwo_less"] = 0.3
    assert _claim(r, "lower objective")["verdict"] == "fails"
    r["campaign"] = None
    # Noise: a noisy J far above the clean one fails the suppression claim.
    r["noise_runs"]["nsmc-egwo"]["J"] = 10 * r["runs"]["nsmc-egwo"]["J"]
    r["noise_runs"]["nsmc-egwo-ours"]["J"] = 10 * r["runs"]["nsmc-egwo-ours"]["J"]
    assert _claim(r, "suppresses")["verdict"] == "fails"
    r["noise_runs"]["nsmc-egwo"]["J"] = r["runs"]["nsmc-egwo"]["J"]
    r["noise_runs"]["nsmc-egwo-ours"]["J"] = r["runs"]["nsmc-egwo-ours"]["J"]
    assert _claim(r, "suppresses")["verdict"] == "holds"
    # Lyapunov: a passing audit of eq. 22 as printed would make the claim hold.
    r["lyapunov"]["paper"] = "pass"
    assert _claim(r, "Lyapunov")["verdict"] == "holds"
    r["lyapunov"]["paper"] = "fail"
    assert _claim(r, "Lyapunov")["verdict"] == "fails"
    # Ranking: NSMC-GWO second best or not.
    for n in ("smc", "pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo"):
        r["runs"][n]["J"] = {"nsmc-egwo": 1.0, "nsmc-gwo": 2.0}.get(n, 3.0)
    assert _claim(r, "second best")["verdict"] == "holds"
    r["runs"]["pdsmc"]["J"] = 1.5
    assert _claim(r, "second best")["verdict"] == "fails"


def test_check_reports_fresh_and_stale(quick, tmp_path):
    out, _ = quick
    assert main(["reproduce", "--quick", "--check", "--out", str(out)]) == 0
    assert main(["reproduce", "--check", "--out", str(out)]) == 1  # other settings
    data = json.loads((out / "results.json").read_text())
    data["inputs"]["armsmc_version"] = "0.0.0"
    (tmp_path / "results.json").write_text(json.dumps(data))
    assert main(["reproduce", "--quick", "--check", "--out", str(tmp_path)]) == 1


def test_settling_metrics():
    import numpy as np

    t = np.linspace(0, 1, 11)
    e = np.array([1, 0.5, 0.01, 0.2, 0.01, 0, 0, 0, 0, 0, 0.0])
    assert R.settling_time(t, e, 0.05) == pytest.approx(0.4)
    assert R.overshoot(t, e, 0.05) == pytest.approx(0.2)
    assert R.settling_time(t, e + 1, 0.05) == math.inf
    e2 = e.copy()
    e2[-3:] = np.nan
    assert R.settling_time(t, e2, 0.05) == math.inf
    assert R.iterations_to_optimum([5, 4, 3, 3, 3]) == 3


def _set_run(r, name, *, J=None, settle=None, overshoot=None):
    run = r["runs"][name]
    if J is not None:
        run["J"] = J
    if settle is not None:
        run["settling_time"] = list(settle)
    if overshoot is not None:
        run["overshoot"] = list(overshoot)


def test_tracking_and_overshoot_verdicts_flip_with_the_numbers(quick):
    _, res = quick
    r = copy.deepcopy(res)
    nan = math.nan
    # Claim 1, our tuning: best J and fastest settling → holds; worse J → fails.
    for n in ("smc", "pdsmc", "nsmc", "nsmc-gwo-ours"):
        _set_run(r, n, J=5.0, settle=(8.0, 8.0))
    _set_run(r, "nsmc-egwo-ours", J=1.0, settle=(2.0, 3.0))
    assert _claim(r, "less error than SMC, PDSMC, NSMC and NSMC-GWO (Figs. 4-5) — our")[
        "verdict"] == "holds"  # fmt: skip
    _set_run(r, "nsmc-egwo-ours", J=1.0, settle=(9.0, 9.0))  # best J, slower
    assert _claim(r, "less error than SMC, PDSMC, NSMC and NSMC-GWO (Figs. 4-5) — our")[
        "verdict"] == "partly"  # fmt: skip
    _set_run(r, "nsmc-egwo-ours", J=6.0)
    assert _claim(r, "less error than SMC, PDSMC, NSMC and NSMC-GWO (Figs. 4-5) — our")[
        "verdict"] == "fails"  # fmt: skip
    # Claim 3, overshoot: compared only with rivals whose overshoot is defined.
    oc = "reduces the maximum overshoot and settles in finite time (Figs. 4-5) — our"
    _set_run(r, "nsmc-egwo-ours", settle=(2.0, 3.0), overshoot=(0.1, 0.2))
    for n in ("smc", "pdsmc", "nsmc"):
        _set_run(r, n, overshoot=(nan, nan))
    assert _claim(r, oc)["verdict"] == "partly"  # nothing to compare with: not "holds"
    assert "no rival" in _claim(r, oc)["evidence"]
    _set_run(r, "smc", overshoot=(0.5, 0.3))
    assert _claim(r, oc)["verdict"] == "holds"
    _set_run(r, "pdsmc", overshoot=(0.15, nan))  # defined on one joint only: not compared
    assert _claim(r, oc)["verdict"] == "holds"
    _set_run(r, "pdsmc", overshoot=(nan, 0.15))  # the order of the joints does not matter
    assert _claim(r, oc)["verdict"] == "holds"
    _set_run(r, "pdsmc", overshoot=(0.15, 0.15))  # now defined and lower than ours
    assert _claim(r, oc)["verdict"] == "partly"
    _set_run(r, "nsmc-egwo-ours", settle=(math.inf, 3.0))
    assert _claim(r, oc)["verdict"] == "fails"


def test_readme_names_the_findings(quick):
    out, res = quick
    md = (out / "README.md").read_text()
    assert "Appendix A, term Cqdot2, is wrong" in md
    assert ("Eq. 22's sign.**" in md) == (
        res["lyapunov"]["paper"] == "fail" and res["lyapunov"]["decoupled"] == "pass"
    )
    assert ("NSMC row of Table 1 is stiff" in md) == res["runs"]["nsmc"]["diverged"]


def test_readme_findings_follow_the_numbers(quick):
    _, res = quick
    r = copy.deepcopy(res)
    r["lyapunov"].update(paper="fail", decoupled="pass")
    r["runs"]["nsmc"].update(diverged=True, diagnosis="diverged at t = 0.002 s: stiff")
    md = P.render_readme(r)
    assert "**Eq. 22's sign.** " in md and "drives `s` away from zero" in md
    assert "NSMC row of Table 1 is stiff.** diverged at t = 0.002 s: stiff. At" in md
    r["lyapunov"]["paper"] = "pass"
    r["runs"]["nsmc"].update(diverged=False, diagnosis="", J=4.0)
    md = P.render_readme(r)
    assert "not confirmed by this run" in md and "drives `s` away" not in md
    assert "is stiff" not in md and "runs at dt =" in md
    # The box-edge sentence names exactly the gains on an edge.
    b = {"kp1": [1.0, 500.0], "Ks": [0.1, 50.0], "mu": [1.0, 5.0]}
    text = P._at_bounds({"kp1": 10.0, "Ks": 50.0, "mu": 1.0}, b)
    assert "Ks = 50 at its upper bound" in text and "mu = 1 at its lower bound" in text
    assert "kp1" not in text and "reaching phase" in text
    assert "inside the search box" in P._at_bounds({"kp1": 10.0, "Ks": 5.0, "mu": 2.0}, b)
    # PD's noise sentence follows its J ratio.
    r["noise_runs"]["pd"]["J"] = 3.0 * r["runs"]["pd"]["J"]
    assert "PD is hurt by the noise" in P.render_readme(r)


def test_lyapunov_claim_quotes_the_region_check(repo_root):
    """Claim 11 cites the committed region check of NSMC-EGWO (its verdict and volume), and
    says nothing of a region when the results carry none."""
    res = R.load_results(repo_root / "reports" / "paper" / "results.json")
    reg = res["region"]
    assert reg["source"].endswith("region-nsmc-egwo-decoupled.json")
    on_disk = R.load_region(str(repo_root / reg["source"]))
    assert {k: v for k, v in on_disk.items() if k != "source"} == {
        k: v for k, v in reg.items() if k != "source"
    }
    ev = R.check_claims(res)[-1]["evidence"]
    assert f"is {reg['verdict']}" in ev and "over a whole region" in ev
    res_without = {**res, "region": None}
    assert "region" not in R.check_claims(res_without)[-1]["evidence"]
