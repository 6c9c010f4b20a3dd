"""Issue 17, items 8-10: the CVODES reference run, no dangling references, the audit's
verdict line, the EGWO-vs-GWO claim and the quick benchmark's wording."""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess

import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.analysis import audit as au
from armsmc.cli.main import main
from armsmc.control.scenario import PAPER, preset
from armsmc.experiments import bench
from armsmc.experiments import reproduce as R
from armsmc.reports import bench as bench_report
from armsmc.reports import paper as P
from armsmc.reports.audit import report_markdown
from armsmc.sim.cvodes import simulate_cvodes
from armsmc.sim.simulate import diagnose, rollout, simulate

# --------------------------------------------------------------------------- CVODES


def test_cvodes_agrees_with_rk4_on_a_smooth_case():
    # tanh switching: a smooth right-hand side, where RK4 at 1 ms is accurate to ~1e-8.
    scn = PAPER.replace(horizon=2.0, switching="tanh", noise_std=2.0, seed=3)
    g = preset("nsmc-egwo")
    rk = simulate(scn, g)
    cv = simulate_cvodes(scn, g)
    assert cv.backend == "cvodes" and not cv.diverged and not rk.diverged
    assert cv.q.shape == rk.q.shape == (scn.n_steps + 1, 2)
    assert_allclose(cv.t, rk.t)
    # the same disturbance, held over each dt interval
    assert_allclose(cv.disturbance, rk.disturbance, rtol=0, atol=0)
    assert cv.J == pytest.approx(rk.J, rel=1e-6)
    assert_allclose(cv.ise, rk.ise, rtol=1e-6)
    assert_allclose(cv.x, rk.x, rtol=1e-6, atol=1e-6)
    # the torque (hundreds of N m at the start) follows RK4's state error, about 1e-4 N m
    assert_allclose(cv.tau, rk.tau, rtol=1e-4, atol=1e-3)
    assert_allclose(cv.s, rk.s, rtol=1e-4, atol=1e-3)


def test_cvodes_runs_table1_nsmc_row_where_rk4_at_1ms_diverges():
    g = preset("nsmc")
    assert rollout(PAPER, g).diverged  # RK4 at dt = 1 ms blows up in 2 ms
    fine = rollout(PAPER.replace(dt=1e-4), g)  # RK4 at 0.1 ms runs
    assert not fine.diverged and round(fine.J, 3) == 19.869  # the paper report's 19.87
    cv = simulate_cvodes(PAPER, g)  # output on the 1 ms grid
    assert not cv.diverged and math.isfinite(cv.J) and cv.q.shape == (10001, 2)
    assert cv.J == pytest.approx(fine.J, rel=1e-6)
    assert np.isfinite(cv.x).all()


def test_cvodes_reports_a_real_divergence():
    # A reference that blows up at t = 0.05 s: no step size saves it.
    scn = PAPER.replace(horizon=0.1, reference=("1/(0.05 - t)", "0"))
    cv = simulate_cvodes(scn, preset("pd"))
    assert cv.diverged and cv.J == math.inf and 0 < cv.t_diverged <= 0.06
    assert "CVODES" in cv.diagnosis and np.isnan(cv.q[-1]).all()


def test_cli_simulate_integrator_cvodes(capsys):
    args = ["simulate", "--preset", "nsmc-egwo", "--switching", "tanh", "--horizon", "0.5"]
    assert main([*args, "--integrator", "cvodes", "--json"]) == 0
    cv = json.loads(capsys.readouterr().out)
    assert main([*args, "--json"]) == 0
    rk = json.loads(capsys.readouterr().out)
    assert (cv["backend"], cv["integrator"], rk["integrator"]) == ("cvodes", "cvodes", "rk4")
    assert cv["J"] == pytest.approx(rk["J"], rel=1e-6)
    assert main([*args, "--integrator", "euler"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("armsmc: error: argument --integrator") and "\n" == err[-1]


def test_stiff_diagnosis_names_the_cvodes_option():
    text = diagnose(PAPER, preset("nsmc"), 0.002)
    assert "stiff" in text and "armsmc simulate --integrator cvodes" in text


# --------------------------------------------------------------------------- references

DOCS = ("README.md", "mathematics.md", "assumptions.md", "architecture.md")


def _tracked(repo_root):
    out = subprocess.run(["git", "ls-files"], cwd=repo_root, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return out.stdout.split()


def test_no_dangling_design_references(repo_root):
    # reports/ is generated: its generating code is checked below, the files are
    # regenerated from it. CHANGELOG.md is history.
    bad = []
    for name in _tracked(repo_root):
        if name == "CHANGELOG.md" or name.startswith("reports/"):
            continue
        path = repo_root / name
        if path.suffix in {".png", ".so"} or not path.is_file():
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        for i, line in enumerate(text.splitlines(), 1):
            if re.search(r"DESIGN(\.md| §|\s+section)|\.\./shared", line):
                bad.append(f"{name}:{i}: {line.strip()}")
    assert bad == []


def test_the_docs_exist_and_every_docs_link_resolves(repo_root):
    for name in DOCS:
        assert (repo_root / "docs" / name).is_file(), name
    index = (repo_root / "docs" / "README.md").read_text(encoding="utf-8")
    for name in DOCS[1:]:
        assert f"({name})" in index
    missing = []
    for name in _tracked(repo_root):
        path = repo_root / name
        if path.suffix not in {".py", ".md", ".toml"} or name.startswith("reports/"):
            continue
        text = path.read_text(encoding="utf-8")
        for m in re.finditer(r"docs/([\w-]+\.md)", text):
            if not (repo_root / "docs" / m.group(1)).is_file():
                missing.append(f"{name}: docs/{m.group(1)}")
    # relative links inside docs/
    for name in DOCS:
        text = (repo_root / "docs" / name).read_text(encoding="utf-8")
        for m in re.finditer(r"\]\(([^)#]+)(#[^)]*)?\)", text):
            target = m.group(1)
            if "://" in target:
                continue
            if not (repo_root / "docs" / target).resolve().exists():
                missing.append(f"docs/{name}: {target}")
    assert missing == []


def test_audit_index_cites_the_docs_not_design():
    from armsmc.control.laws import LawSpec
    from armsmc.reports.audit import index_markdown

    md = index_markdown([], [au.symbolic_audit(LawSpec("ct"), n_points=5)])
    assert "DESIGN" not in md and "docs/assumptions.md" in md


# --------------------------------------------------------------------------- audit verdict

SHORT = PAPER.replace(horizon=1.0)


def test_audit_verdict_line_says_the_surface_is_not_reached(tmp_path, capsys):
    rep = au.audit(SHORT, preset("nsmc-egwo"), symbolic=False)
    assert rep.verdict == au.PASS and not rep.figures["reached"]
    est = rep.figures["t_reach_bound_inf"]
    line = au.verdict_line(rep)
    assert line.startswith("pass — surface not reached within T = 1 s; estimated reaching time")
    assert f"{est:.3g} s" in line and 700 < est < 760
    assert au.summary(rep)["verdict_line"] == line
    assert au.summary(rep)["verdict"] == "pass"  # the machine-readable verdict stays
    md = report_markdown(rep).splitlines()[2]
    assert md.startswith("**Verdict: PASS** — surface not reached within T = 1 s")
    assert main(["audit", "--preset", "nsmc-egwo", "--horizon", "1", "--out-dir",
                 str(tmp_path)]) == 0  # fmt: skip
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith(": PASS — " + au.verdict_note(rep))


def test_audit_verdict_line_is_bare_when_the_surface_is_reached():
    rep = au.audit(SHORT, preset("smc"), symbolic=False)
    assert rep.verdict == au.PASS and rep.figures["reached"]
    assert au.verdict_line(rep) == "pass" and au.verdict_note(rep) == ""
    assert report_markdown(rep).splitlines()[2] == "**Verdict: PASS**"
    fail = au.audit(SHORT.replace(reaching="paper"), preset("nsmc-egwo"), symbolic=False)
    assert au.verdict_line(fail) == "fail"


# --------------------------------------------------------------------------- claim 9


def _committed_results(repo_root):
    return R.load_results(repo_root / "reports" / "paper" / "results.json")


def _lower_claim(res):
    return next(c for c in R.check_claims(res) if "lower objective" in c["claim"])


def test_egwo_lower_claim_follows_significance(repo_root):
    r = copy.deepcopy(_committed_results(repo_root))
    # one run each where EGWO ends lower; the campaign decides
    r["tuning"]["gwo"]["history"] = [x * 2.0 for x in r["tuning"]["egwo"]["history"]]
    r["campaign"] = {
        "source": "x", "n_egwo": 30, "n_gwo": 30, "median_egwo": 3.3058,
        "median_gwo": 3.3059, "mean_egwo": 3.41, "mean_gwo": 3.39,
        "pvalue_egwo_less": 0.161, "pvalue_two_sided": 0.322, "alpha": 0.05,
    }  # fmt: skip
    c = _lower_claim(r)
    assert c["verdict"] == "fails"  # was "partly": not significant means not shown
    assert "one-sided p = 0.161" in c["evidence"] and "two-sided p = 0.322" in c["evidence"]
    assert "not significant" in c["evidence"]
    r["campaign"].update(pvalue_egwo_less=0.01, pvalue_two_sided=0.02)
    assert _lower_claim(r)["verdict"] == "holds"
    # a significant campaign is not overturned by one unlucky seed
    r["tuning"]["gwo"]["history"] = [x * 0.5 for x in r["tuning"]["egwo"]["history"]]
    assert _lower_claim(r)["verdict"] == "holds"
    md = P.render_readme(r)
    assert "one-sided (H1: EGWO lower" in md and "two-sided (the campaign report" in md


# --------------------------------------------------------------------------- bench --quick


def _bench_result(repo_root, quick: bool) -> dict:
    res = json.loads((repo_root / "reports" / "bench" / "bench.json").read_text())
    res = copy.deepcopy(res)
    res["config"]["quick"] = quick
    return res


def test_bench_quick_does_not_judge_full_scale_targets(repo_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench_report, "write", lambda result, out_dir: [])
    for quick in (True, False):
        res = _bench_result(repo_root, quick)
        for t in res["targets"]:
            t["met"] = False
        monkeypatch.setattr(bench, "run", lambda cfg, progress=None, res=res: res)
        assert main(["bench", "--quick" if quick else "--repeats=1", "--out-dir",
                     str(tmp_path)]) == 0  # fmt: skip
        out = capsys.readouterr().out
        md = bench_report.render_markdown(res).split("## Targets")[1].split("\n## ")[0]
        if quick:
            assert "NOT met" not in out and "not measured (quick)" in out
            assert "tuning not measured (quick)" in out and "tuning 0.00 s" not in out
            assert "**no**" not in md and "not measured (quick)" in md
        else:
            assert "NOT met" in out and "not measured" not in out
            assert "**no**" in md
