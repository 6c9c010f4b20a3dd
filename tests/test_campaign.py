"""Tests of armsmc.experiments.campaign (``armsmc campaign``) and of the Dask executor.

Layers: every run of a small campaign against an independent path (``tune`` called
directly, and a single ``rollout`` of the tuned gains; every Monte Carlo case against its
own rollout); the summary statistics against numpy and scipy on the results file; the same
campaign on the local process pool, in-process and on a Dask ``LocalCluster`` with two
workers, identical number for number; a real ``armsmc campaign`` process killed with
SIGKILL and started again, which completes without repeating a finished run; a torn last
line; workers that die mid-task (retried); ``--check``; bad input (exit 2, one line).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from armsmc.cli.campaign import parse_seeds
from armsmc.cli.main import main
from armsmc.control.scenario import GAIN_NAMES, PAPER, Gains
from armsmc.errors import ParameterError
from armsmc.experiments.campaign import (
    CampaignError,
    CampaignSpec,
    MonteCarlo,
    Variant,
    check_campaign,
    read_jsonl,
    run_campaign,
)
from armsmc.experiments.records import _Store
from armsmc.experiments.runners import RETRIES, _LocalRunner
from armsmc.reports.campaign import write_pages
from armsmc.sim.executors import EXECUTORS, SerialExecutor
from armsmc.sim.simulate import rollout
from armsmc.tuning.tune import TuneSettings, tune

SHORT = PAPER.replace(horizon=0.5)
VARIANTS = (Variant(), Variant.parse("noisy:noise_std=2,noise_seed=3"))
#: Fields of a record that depend on timing or on where it ran.
TIMING = ("wall_time",)


def _spec(name: str = "small", **kw) -> CampaignSpec:
    base = dict(scenario=SHORT, seeds=(0, 1, 2), wolves=5, iterations=4,
                variants=VARIANTS, mc=MonteCarlo(cases=3))  # fmt: skip
    return CampaignSpec(name, **{**base, **kw})


def _records(folder: Path, name: str = "runs.jsonl") -> list[dict]:
    text = (folder / name).read_text(encoding="utf-8")
    return [json.loads(line) for line in text.splitlines()]


def _by_key(records: list[dict], timing: bool = False) -> dict[tuple, dict]:
    out = {}
    for r in records:
        key = (r["variant"], r["optimizer"], r["seed"], r["settings"], r.get("mc"))
        assert key not in out, f"key {key} appears twice"
        out[key] = r if timing else {k: v for k, v in r.items() if k not in TIMING}
    return out


def _results_without_timing(summary: dict) -> dict:
    res = json.loads(json.dumps(summary["results"]))
    for g in res["groups"]:
        g.pop("run_wall_time")
    return res


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The small campaign on the local process pool with two workers."""
    out = tmp_path_factory.mktemp("campaign-local")
    summary = run_campaign(_spec(), out, executor="local", workers=2)
    write_pages(out / "small", summary)  # README.md and the figures
    return summary, out / "small"


# --------------------------------------------------------------------------- results


def test_every_run_and_case_matches_an_independent_computation(local):
    summary, folder = local
    spec = _spec()
    runs = _records(folder)
    assert len(runs) == 2 * 2 * 3 and len(_by_key(runs)) == 12
    rob = {
        (r["variant"], r["optimizer"], r["seed"]): r for r in _records(folder, "robustness.jsonl")
    }
    assert len(rob) == 12
    cases = spec.mc.draw()
    for r in runs:
        scn = spec.variant_scenario(r["variant"])
        gains = Gains("nsmc", **r["gains"])
        hist = [math.inf if v is None else v for v in r["history"]]
        assert r["J"] == hist[-1] <= r["initial_J"] and len(hist) == 4 and r["nfev"] == 25
        assert rollout(scn, gains).J == r["J"]  # the tuned gains replay exactly
        if r["variant"] == "noisy":
            assert scn.noise_std == 2 and scn.seed == 3
        line = rob[(r["variant"], r["optimizer"], r["seed"])]
        assert len(line["J"]) == 3
        for case, J in zip(cases, line["J"], strict=True):
            mscn = spec.mc.scenario(scn, case)
            assert mscn.plant_params != scn.arm and mscn.noise_std == 2.0
            assert rollout(mscn, gains).J == (math.inf if J is None else J)
    # A run of the campaign is exactly tune() with the same settings, run here.
    r = next(r for r in runs if (r["variant"], r["optimizer"], r["seed"]) == ("base", "egwo", 2))
    direct = tune(SHORT, TuneSettings(method="egwo", wolves=5, iterations=4, seed=2),
                  executor="serial")  # fmt: skip
    assert direct.J == r["J"] and direct.gains.as_dict() == r["gains"]
    # GWO and EGWO with the same seed share the initial population.
    init = {(r["variant"], r["optimizer"], r["seed"]): r["initial_J"] for r in runs}
    assert all(init[(v, "gwo", s)] == init[(v, "egwo", s)] for v in ("base", "noisy")
               for s in (0, 1, 2))  # fmt: skip
    assert summary["session"]["runs_computed"] == 12 and summary["session"]["runs_reused"] == 0


def test_summary_statistics_agree_with_numpy_on_the_results_file(local):
    _, folder = local
    summary = json.loads((folder / "summary.json").read_text())
    runs = _records(folder)
    rob = _records(folder, "robustness.jsonl")
    groups = {(g["variant"], g["optimizer"]): g for g in summary["results"]["groups"]}
    assert len(groups) == 4
    for (variant, opt), g in groups.items():
        mine = sorted((r for r in runs if (r["variant"], r["optimizer"]) == (variant, opt)),
                      key=lambda r: r["seed"])  # fmt: skip
        J = np.array([r["J"] for r in mine], dtype=float)
        s = g["J"]
        np.testing.assert_allclose(
            [s["best"], s["worst"], s["mean"], s["median"], s["std"]],
            [J.min(), J.max(), J.mean(), np.median(J), J.std(ddof=1)],
            rtol=1e-13,
        )
        assert s["n"] == 3 and s["n_diverged"] == 0
        assert g["best_run"]["J"] == J.min() and g["best_run"]["seed"] == mine[J.argmin()]["seed"]
        curves = np.array([[r["initial_J"], *r["history"]] for r in mine], dtype=float)
        np.testing.assert_allclose(
            g["convergence"]["median"], np.median(curves, axis=0), rtol=1e-13
        )
        np.testing.assert_allclose(g["convergence"]["q1"], np.percentile(curves, 25, axis=0),
                                   rtol=1e-13)  # fmt: skip
        M = np.array([r["J"] for r in sorted(
            (r for r in rob if (r["variant"], r["optimizer"]) == (variant, opt)),
            key=lambda r: r["seed"])], dtype=float)  # fmt: skip
        p = g["robustness"]["pooled"]
        np.testing.assert_allclose([p["median"], p["worst"]], [np.median(M), M.max()], rtol=1e-13)
        np.testing.assert_allclose(g["robustness"]["per_run_median"]["mean"],
                                   np.median(M, axis=1).mean(), rtol=1e-13)  # fmt: skip
    for t in summary["results"]["tests"]:
        v = t["variant"]
        e = np.array(groups[(v, "egwo")]["J_per_run"])
        gw = np.array(groups[(v, "gwo")]["J_per_run"])
        two = stats.ranksums(e, gw)
        less = stats.ranksums(e, gw, alternative="less")
        c = t["J"]
        assert (c["statistic"], c["pvalue_two_sided"], c["pvalue_egwo_less"]) == pytest.approx(
            (two.statistic, two.pvalue, less.pvalue), rel=1e-13
        )
        assert c["significant"] == (two.pvalue < 0.05) and "α = 0.05" in c["verdict"]
    readme = (folder / "README.md").read_text()
    assert "rank-sum" in readme and "two-sided" in readme and "| base | GWO | 3 |" in readme
    for png in ("convergence.png", "robustness.png"):
        assert (folder / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dask_local_cluster_gives_identical_results(local, tmp_path):
    pytest.importorskip("distributed")
    from armsmc.sim.executors import DaskExecutor

    _, folder = local
    with DaskExecutor(2) as ex:
        summary = run_campaign(_spec(), tmp_path, executor=ex)
        assert ex.describe()["scheduler"] == "LocalCluster (loopback)"
        # The population executor agrees with the serial one bit for bit, too.
        X = np.array([list(r["gains"].values()) for r in _records(folder)[:5]])
        assert np.array_equal(ex.map_population(SHORT, "nsmc", X),
                              SerialExecutor().map_population(SHORT, "nsmc", X))  # fmt: skip
        # A task whose worker process dies is rescheduled and completes.
        marker = tmp_path / "crashed-once"
        fut = ex.client.submit(_crash_once, (str(marker), 7), pure=False)
        assert fut.result(timeout=120) == 49 and marker.exists()
    assert summary["session"]["executor"]["executor"] == "dask"
    assert summary["session"]["executor"]["worker_profiler"] == "off"
    dask_folder = tmp_path / "small"
    for name in ("runs.jsonl", "robustness.jsonl"):
        assert _by_key(_records(dask_folder, name)) == _by_key(_records(folder, name)), name
    local_summary = json.loads((folder / "summary.json").read_text())
    assert _results_without_timing(summary) == _results_without_timing(local_summary)
    assert summary["inputs"] == local_summary["inputs"]
    assert "dask" in EXECUTORS


# --------------------------------------------------------------------------- nothing lost


_ARMSMC = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; sys.exit(main())"]


def test_sigkill_then_restart_completes_without_repeating_runs(tmp_path):
    # The libraries of the other tests (T = 0.5 s, 5 wolves); about 0.2 s per run.
    args = ["campaign", "--horizon", "0.5", "--runs", "6", "--wolves", "5", "--iterations", "80",
            "--mc", "2", "--workers", "2", "--name", "k", "--out-dir", str(tmp_path),
            "--quiet"]  # fmt: skip
    runs = tmp_path / "k" / "runs.jsonl"
    proc = subprocess.Popen([*_ARMSMC, *args], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"armsmc campaign exited early with {proc.returncode}")
        if runs.exists() and runs.read_bytes().count(b"\n") >= 2:
            break
        time.sleep(0.005)
    else:
        proc.kill()
        pytest.fail("no two finished runs within 120 s")
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL
    proc.stderr.close()
    before, torn = read_jsonl(runs)
    assert 2 <= len(before) < 12, "the campaign finished before the kill"
    kept = runs.read_bytes()[: runs.read_bytes().rfind(b"\n") + 1]
    assert not (tmp_path / "k" / "summary.json").exists()

    r = subprocess.run([*_ARMSMC, *args[:-1], "--json"], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["session"]["runs_reused"] == len(before)
    assert summary["session"]["runs_computed"] == 12 - len(before)
    assert len(summary["sessions"]) == 1  # the killed session wrote no summary
    after = _records(tmp_path / "k")
    assert len(after) == 12 and len(_by_key(after)) == 12  # every run exactly once
    assert runs.read_bytes().startswith(kept)  # finished runs untouched, not redone
    rob = _records(tmp_path / "k", "robustness.jsonl")
    assert len(rob) == 12 and len(_by_key(rob)) == 12
    assert check_campaign(tmp_path / "k") == []


def test_torn_last_line_is_cut_off_and_its_run_done_again(local, tmp_path):
    _, folder = local
    work = tmp_path / "small"
    shutil.copytree(folder, work)
    runs = work / "runs.jsonl"
    lines = runs.read_bytes().splitlines(keepends=True)
    last = json.loads(lines[-1])
    runs.write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # torn
    rob = work / "robustness.jsonl"
    rob.write_bytes(rob.read_bytes() + b'{"format": "armsmc.campaign.rob')  # torn as well
    assert len(read_jsonl(runs)[0]) == 11 and read_jsonl(runs)[1] > 0
    summary = run_campaign(_spec(), tmp_path, executor="inline")
    assert summary["session"]["runs_computed"] == 1
    assert summary["session"]["robustness_computed"] == 0  # its sweep was in the file
    assert [s["runs_computed"] for s in summary["sessions"]] == [12, 1]  # the history
    assert _by_key(_records(work)) == _by_key(_records(folder))  # same numbers, in-process
    assert _records(work)[-1]["seed"] == last["seed"]
    assert len(_records(work, "robustness.jsonl")) == 12

    # A corrupt line that is not the last one is an error naming the line.
    text = runs.read_text().splitlines()
    text[3] = text[3][:-5]
    runs.write_text("\n".join(text) + "\n")
    with pytest.raises(CampaignError, match="line 4"):
        run_campaign(_spec(), tmp_path, executor="inline")


def test_other_settings_and_a_second_process_are_refused(local, tmp_path):
    _, folder = local
    shutil.copytree(folder, tmp_path / "small")
    with pytest.raises(CampaignError, match="wolves differ"):
        run_campaign(_spec(wolves=6), tmp_path, executor="inline")
    with pytest.raises(CampaignError, match=r"scenario\.horizon"):
        run_campaign(_spec(scenario=PAPER.replace(horizon=0.4)), tmp_path, executor="inline")
    holder = _Store(tmp_path / "small" / "runs.jsonl", "armsmc.campaign.run/1")
    holder.open()
    try:
        with pytest.raises(CampaignError, match="in use"):
            run_campaign(_spec(), tmp_path, executor="inline")
    finally:
        holder.close()
    # More seeds and another sweep extend the campaign; the finished runs are reused.
    more = run_campaign(_spec(seeds=(0, 1, 2, 3), variants=VARIANTS[:1],
                              mc=MonteCarlo(cases=2)), tmp_path, executor="inline")  # fmt: skip
    assert more["session"]["runs_computed"] == 2 and more["session"]["runs_reused"] == 6
    assert more["session"]["robustness_computed"] == 8


def _crash_once(arg: tuple[str, int]) -> int:
    """Kill the worker process the first time (a marker file remembers it), then work."""
    marker, x = Path(arg[0]), arg[1]
    if not marker.exists():
        marker.write_text("crashed")
        os._exit(1)
    return x * x


def _square(x: int) -> int:
    return x * x


def test_local_pool_resubmits_the_tasks_of_a_worker_that_died(tmp_path):
    runner = _LocalRunner(2)
    try:
        for i in range(4):
            runner.submit(("sq", i), _square, i)
        runner.submit(("crash", 5), _crash_once, (str(tmp_path / "m"), 5))
        got = dict(runner.completed())
        # Submitting while the pool is broken goes to the next pool as well.
    finally:
        runner.close()
    assert got == {("sq", 0): 0, ("sq", 1): 1, ("sq", 2): 4, ("sq", 3): 9, ("crash", 5): 25}
    assert runner.restarts >= 1
    runner = _LocalRunner(1, retries=1)
    try:
        runner.submit(("bad", 0), os._exit, 1)  # kills every worker that runs it
        with pytest.raises(CampaignError, match="lost its worker process 2 times"):
            dict(runner.completed())
    finally:
        runner.close()
    assert RETRIES >= 1


# --------------------------------------------------------------------------- check


def test_check_is_fresh_then_stale(local, tmp_path, capsys):
    _, folder = local
    args = ["campaign", "--check", "--name", "small", "--out-dir", str(folder.parent)]
    assert main(args) == 0
    assert "fresh" in capsys.readouterr().out
    work = tmp_path / "small"
    shutil.copytree(folder, work)
    check = [*args[:-1], str(tmp_path), "--json"]
    summary = json.loads((work / "summary.json").read_text())
    summary["inputs"]["armsmc_version"] = "0.0.1"
    (work / "summary.json").write_text(json.dumps(summary))
    assert main(check) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["check"] == "stale" and "inputs.armsmc_version" in out["stale"]
    shutil.copy(folder / "summary.json", work / "summary.json")
    assert main(check) == 0
    capsys.readouterr()
    lines = (work / "runs.jsonl").read_text().splitlines()
    rec = json.loads(lines[0])
    rec["J"] *= 1.0 + 1e-12
    (work / "runs.jsonl").write_text("\n".join([json.dumps(rec), *lines[1:]]) + "\n")
    assert main(check) == 1
    assert any("does not match" in s for s in json.loads(capsys.readouterr().out)["stale"])
    (work / "summary.json").unlink()
    assert main(check) == 1
    assert "missing" in json.loads(capsys.readouterr().out)["stale"][0]


# --------------------------------------------------------------------------- settings


def test_variants_monte_carlo_and_seeds():
    v = Variant.parse("tl:torque_limit=50,switching=tanh,horizon=0.2")
    scn = v.apply(SHORT)
    assert scn.torque_limit == (50.0, 50.0) and scn.switching == "tanh" and scn.horizon == 0.2
    assert Variant.parse("plain").apply(SHORT) == SHORT
    mc = MonteCarlo(cases=50, sigma=1.5, perturb=20, seed=4)
    cases = mc.draw()
    assert cases == mc.draw() and len({c["noise_seed"] for c in cases}) == 50
    f = np.array([[c["factors"][n] for n in ("M1", "M2", "L1", "L2")] for c in cases])
    assert np.all(np.abs(f - 1) <= 0.2) and f.std() > 0.05
    s = mc.scenario(SHORT, cases[0])
    assert s.arm == SHORT.arm and s.plant.g == SHORT.arm.g and s.plant.M1 != SHORT.arm.M1
    assert MonteCarlo(cases=2, perturb=0).scenario(SHORT, cases[0]).plant is None
    assert parse_seeds("0-2, 7") == (0, 1, 2, 7)
    spec = _spec()
    assert CampaignSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert len({spec.settings_hash(v.label) for v in spec.variants}) == 2
    for kw, needle in [
        ({"optimizers": ("pso",)}, "optimizers"),
        ({"optimizers": ("gwo", "gwo")}, "at most once"),
        ({"seeds": ()}, "seeds"),
        ({"seeds": (1, 1)}, "at most once"),
        ({"wolves": 2}, "wolves"),
        ({"variants": (Variant("a"), Variant("a"))}, "labels"),
        ({"variants": (Variant.parse("bad:horizon=-1"),)}, "variant bad"),
        ({"bounds": {"mu": (0.5, 2.0)}}, "mu"),
    ]:
        with pytest.raises(ParameterError, match=needle):
            _spec(**kw)
    for bad, needle in [("x:foo=1", "foo"), ("x:horizon", "field=value"), ("a/b", "label"),
                        ("x:dt=fast", "dt")]:  # fmt: skip
        with pytest.raises(ParameterError, match=needle):
            Variant.parse(bad)
    with pytest.raises(ParameterError, match="mc-perturb"):
        MonteCarlo(perturb=100)


def test_dask_executor_errors():
    pytest.importorskip("distributed")
    from armsmc.sim.executors import DaskExecutor, make_executor

    with pytest.raises(ParameterError, match="workers must not be given"):
        make_executor("dask", 2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ParameterError, match="scheduler"):
        DaskExecutor(scheduler="")
    ex = DaskExecutor(scheduler="tcp://127.0.0.1:1", timeout=0.5)
    with pytest.raises(ParameterError, match="cannot connect to the Dask scheduler"):
        ex.map_population(SHORT, "nsmc", np.ones((2, 7)))
    ex.close()


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--runs", "0"], "--runs"),
        (["--seeds", "x"], "--seeds"),
        (["--seeds", "3-1"], "empty"),
        (["--runs", "2", "--seeds", "1"], "not allowed with"),
        (["--optimizers", "pso"], "--optimizers"),
        (["--wolves", "2"], "wolves"),
        (["--iterations", "0"], "iterations"),
        (["--mc", "-1"], "--mc"),
        (["--mc-perturb", "100"], "--mc-perturb"),
        (["--mc-sigma", "-1"], "--mc-sigma"),
        (["--executor", "mpi"], "--executor"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--executor dask"),
        (["--workers", "0"], "--workers"),
        (["--name", "../x"], "--name"),
        (["--variant", "a:foo=1"], "foo"),
        (["--variant", "a:horizon=-1"], "variant a"),
        (["--variant", "a", "--variant", "a"], "labels"),
        (["--bounds", "kp1=5:1"], "kp1"),
        (["--horizon", "-1"], "horizon"),
        (["--backend", "gpu"], "backend"),
        (["--check"], "--name"),
    ],
)
def test_bad_input_exits_2_with_one_line(extra, needle, tmp_path, capsys):
    runs = [] if {"--runs", "--seeds"} & set(extra) else ["--runs", "1"]
    args = ["campaign", "--horizon", "0.2", *runs, "--wolves", "3", "--iterations", "1",
            "--mc", "0", "--out-dir", str(tmp_path), *extra]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------- paper scale


@pytest.mark.slow
def test_committed_paper_campaign_is_fresh(repo_root):
    folder = repo_root / "reports" / "campaign" / "paper-30"
    if not folder.exists():
        pytest.skip("reports/campaign/paper-30 is not committed")
    assert check_campaign(folder) == []
    spec = CampaignSpec.from_dict(
        json.loads((folder / "summary.json").read_text())["inputs"]["spec"]
    )
    runs = _records(folder)
    assert len(runs) == len(spec.seeds) * len(spec.optimizers) and spec.wolves == 20
    r = min(runs, key=lambda r: r["J"])
    assert rollout(PAPER, Gains("nsmc", **{n: r["gains"][n] for n in GAIN_NAMES})).J == r["J"]
