"""Tests of armsmc.sim.executors and armsmc.tuning.tune (``armsmc tune``).

Layers: the objective against single rollouts and the independent NumPy reference; the
executors against each other (bit for bit); the tuning result's internal consistency and
its replay by ``armsmc simulate --gains-file``; seeded reproducibility on every executor;
checkpoint/resume after a callback stop, ``kill -9`` and SIGINT of a real ``armsmc tune``
process, each equal bit for bit to an uninterrupted run; bad input (exit 2, one line).
"""

from __future__ import annotations

import json
import math
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from armsmc.cli.main import main
from armsmc.control.scenario import GAIN_NAMES, PAPER, Gains, preset
from armsmc.errors import ParameterError
from armsmc.sim.executors import (
    EXECUTORS,
    ProcessExecutor,
    SerialExecutor,
    ThreadExecutor,
    make_executor,
    split_rows,
)
from armsmc.sim.simulate import rollout
from armsmc.tuning.tune import (
    ArmObjective,
    TuneError,
    TuneSettings,
    default_checkpoint,
    parse_bounds,
    read_checkpoint,
    tune,
    tuning_bounds,
    write_result,
)

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import numpy_reference as nr  # noqa: E402

SHORT = PAPER.replace(horizon=0.5)
#: Fields of result.json that must be identical for the same seed (everything but timing
#: and the executor).
SAME = ("controller", "gains", "J", "initial_J", "history", "nfev", "nit", "seed",
        "optimizer", "scenario_digest", "scenario", "success")  # fmt: skip


def _population(n: int, seed: int = 0) -> np.ndarray:
    lo, hi = np.array(list(PAPER.bounds_dict.values())).T
    return lo + np.random.default_rng(seed).random((n, 7)) * (hi - lo)


#: Rows of :func:`_pop_with_edge_cases` with a finite J at T = 0.5 s.
FINITE = (0, 2, 5)


def _pop_with_edge_cases() -> np.ndarray:
    # Six rows, like the wolves of the other tests: every test here shares a few libraries.
    X = _population(6, seed=2)
    X[1] = preset("nsmc").law_vector()  # Table 1's NSMC row: diverges at dt = 1 ms
    X[3, 6] = 0.5  # mu < 1: rejected by the law, not simulated
    # X[4] (random) diverges too (kd1 = 6.1, gamma = 849, mu = 3.6: stiff at dt = 1 ms).
    X[5] = preset("nsmc-egwo").law_vector()
    return X


@pytest.fixture(scope="module")
def processes():
    ex = ProcessExecutor(2)
    yield ex
    ex.close()


# --------------------------------------------------------------------------- executors


def test_split_rows_covers_every_row_once():
    for n in (1, 2, 5, 20):
        for parts in (1, 2, 3, 7, 40):
            sl = split_rows(n, parts)
            assert np.array_equal(np.concatenate([np.arange(n)[s] for s in sl]), np.arange(n))
            sizes = [s.stop - s.start for s in sl]
            assert len(sl) == min(parts, n) and max(sizes) - min(sizes) <= 1


def test_objective_equals_single_rollouts_and_numpy_reference():
    X = _pop_with_edge_cases()
    J = SerialExecutor().map_population(SHORT, "nsmc", X)
    assert np.flatnonzero(np.isfinite(J)).tolist() == list(FINITE)
    assert J[1] == J[3] == J[4] == math.inf
    assert nr.simulate("nsmc", Gains.from_vector("nsmc", X[4]).as_dict(), T=0.5,
                       record=False)["diverged"]  # fmt: skip
    for i in FINITE:
        g = Gains.from_vector("nsmc", X[i])
        assert J[i] == rollout(SHORT, g).J  # the batch map and the single rollout agree exactly
        ref = nr.simulate("nsmc", g.as_dict(), T=SHORT.horizon, record=False)
        np.testing.assert_allclose(J[i], ref["J"], rtol=1e-9)
    assert nr.simulate("nsmc", preset("nsmc").as_dict(), T=0.5, record=False)["diverged"]


def test_executors_agree_bit_for_bit(processes):
    X = _pop_with_edge_cases()
    serial = SerialExecutor().map_population(SHORT, "nsmc", X)
    threads = ThreadExecutor(2).map_population(SHORT, "nsmc", X)
    procs = processes.map_population(SHORT, "nsmc", X)
    assert np.array_equal(serial, threads) and np.array_equal(serial, procs)
    assert np.flatnonzero(np.isfinite(serial)).tolist() == list(FINITE)


def test_make_executor_and_its_errors():
    assert set(EXECUTORS) >= {"serial", "threads", "processes"}
    with make_executor("threads", 2) as ex:
        assert ex.describe() == {"executor": "threads", "workers": 2, "backend": "auto"}
    assert make_executor("serial").workers == 1
    for args, needle in [
        (("dask-on-mars",), "executor"),
        (("threads", 0), "workers"),
        (("threads", 1.5), "workers"),
        (("serial", 2), "serial"),
    ]:
        with pytest.raises(ParameterError, match=needle):
            make_executor(*args)
    with pytest.raises(ParameterError, match="backend"):
        make_executor("threads", backend="gpu")
    with pytest.raises(ParameterError, match="start_method"):
        ProcessExecutor(2, start_method="fork")
    with pytest.raises(ParameterError, match=r"shape \(rows, 7\)"):
        SerialExecutor().map_population(SHORT, "nsmc", np.ones((3, 6)))


# --------------------------------------------------------------------------- settings


def test_parse_bounds_and_tuning_bounds():
    assert parse_bounds("kp1=2:400, mu=1:2.5") == {"kp1": (2.0, 400.0), "mu": (1.0, 2.5)}
    b = tuning_bounds(SHORT, {"kp1": (2.0, 400.0)})
    assert list(b) == list(GAIN_NAMES)
    assert b["kp1"] == (2.0, 400.0) and b["kd1"] == SHORT.bounds_dict["kd1"]
    for text, needle in [
        ("kp1=1-2", "name=lo:hi"),
        ("kp1=a:2", "kp1"),
        ("kp1=1:2,kp1=1:3", "twice"),
        ("", "pairs"),
    ]:
        with pytest.raises(ParameterError, match=needle):
            parse_bounds(text)
    for bad, needle in [
        ({"kp1": (5.0, 1.0)}, "lo < hi"),
        ({"kq1": (1.0, 2.0)}, "kq1"),
        ({"mu": (0.5, 2.0)}, "mu"),
    ]:
        with pytest.raises(ParameterError, match=needle):
            tuning_bounds(SHORT, bad)


@pytest.mark.parametrize(
    "kw,needle",
    [
        ({"method": "pso"}, "method"),
        ({"wolves": 2}, "wolves"),
        ({"iterations": 0}, "iterations"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"emphasis": (1.0, 2.0)}, "emphasis"),
        ({"method": "gwo", "emphasis": (1.1, 1.0, 0.9)}, "gwo"),
        ({"bounds": {"mu": (0.5, 2.0)}}, "mu"),
    ],
)
def test_settings_are_validated(kw, needle):
    with pytest.raises(ParameterError, match=needle):
        TuneSettings(**kw)


# --------------------------------------------------------------------------- tuning


def _run(scn=SHORT, executor="serial", **kw):
    settings = TuneSettings(**{"wolves": 6, "iterations": 4, "seed": 5, **kw})
    return tune(scn, settings, executor=executor)


def test_result_is_consistent_and_replays_exactly():
    r = _run(method="egwo", bounds={"kp1": (10.0, 400.0)})
    s = r.settings
    assert (r.nit, r.nfev, r.history.shape) == (4, 6 * 5, (4,))
    assert r.J == r.history[-1] <= r.initial_J and np.all(np.diff(r.history) <= 0)
    x = np.array(r.gains.law_vector())
    lo, hi = np.array(s.bounds_array).T
    assert np.all((lo <= x) & (x <= hi)) and s.bounds["kp1"] == (10.0, 400.0)
    assert s.emphasis == (1.1, 1.0, 0.9) and r.success and r.controller == "nsmc"
    assert rollout(SHORT, r.gains).J == r.J  # an independent path through the library
    d = r.to_dict()
    assert d["scenario_digest"] == SHORT.digest() and d["scenario"] == SHORT.to_dict()
    assert d["optimizer"]["bounds"]["kp1"] == [10.0, 400.0]
    json.dumps(d, allow_nan=False)


def test_objective_counts_evaluations():
    fun = ArmObjective(SHORT, SerialExecutor())
    fun(_population(6))
    fun(_population(6, seed=1))
    assert fun.nfev == 12 and fun.seconds > 0


def test_same_seed_same_result_on_every_executor(processes):
    runs = {
        "serial": _run(executor="serial"),
        "threads": _run(executor=ThreadExecutor(2)),
        "processes": _run(executor=processes),
    }
    ref = runs["serial"].to_dict()
    for name, r in runs.items():
        d = r.to_dict()
        assert {k: d[k] for k in SAME} == {k: ref[k] for k in SAME}, name
        assert d["executor"]["executor"] == name
    other = _run(seed=6).to_dict()
    assert other["history"] != ref["history"]


def test_gwo_and_egwo_differ_but_share_the_initial_population():
    g, e = _run(method="gwo"), _run(method="egwo")
    assert g.initial_J == e.initial_J
    assert g.settings.emphasis == (1.0, 1.0, 1.0)
    assert g.history.tolist() != e.history.tolist()


def test_all_diverging_box_gives_inf_not_nan(tmp_path):
    # Table 1's NSMC neighbourhood (gamma ~ 800, mu ~ 5, small kd) is stiff at dt = 1 ms.
    bounds = {"kd1": (1.0, 2.0), "kd2": (1.0, 2.0), "gamma": (700.0, 1000.0), "mu": (4.5, 5.0),
              "kp1": (100.0, 500.0), "kp2": (100.0, 500.0)}  # fmt: skip
    r = _run(iterations=2, bounds=bounds)
    assert r.J == math.inf and not r.success and np.all(np.isinf(r.history))
    d = r.to_dict()
    assert d["J"] is None and d["history"] == [None, None]
    write_result(r, tmp_path / "r.json")  # the plot copes with no finite value
    json.loads((tmp_path / "r.json").read_text())


def test_resume_after_a_stop_equals_the_uninterrupted_run(tmp_path):
    settings = TuneSettings(wolves=6, iterations=8, seed=9)
    full = tune(SHORT, settings, executor="serial").to_dict()
    ck = tmp_path / "ck.json"
    part = tune(SHORT, settings, executor="serial", checkpoint=ck,
                callback=lambda res: res.nit >= 3)  # fmt: skip
    assert part.nit == 3 and not part.success
    assert read_checkpoint(ck)["solver"]["nit"] == 3
    done = tune(SHORT, TuneSettings(wolves=6, iterations=8), executor="threads",
                checkpoint=ck, resume=True).to_dict()  # fmt: skip
    assert {k: done[k] for k in SAME} == {k: full[k] for k in SAME}
    assert done["sessions"] == 2


def test_resume_refuses_another_run(tmp_path):
    ck = tmp_path / "ck.json"
    tune(SHORT, TuneSettings(wolves=6, iterations=2, seed=1), executor="serial", checkpoint=ck)
    for scn, kw, needle in [
        (SHORT, {"wolves": 7}, "wolves 6 .checkpoint. vs 7"),
        (SHORT, {"seed": 2}, "seed"),
        (SHORT, {"method": "gwo"}, "method"),
        (SHORT, {"bounds": {"Ks": (1.0, 2.0)}}, "bounds.Ks"),
        (PAPER.replace(horizon=1.0), {}, "scenario.horizon 0.5 .checkpoint. vs 1.0"),
    ]:
        settings = TuneSettings(**{"wolves": 6, "iterations": 2, **kw})
        with pytest.raises(TuneError, match=needle):
            tune(scn, settings, executor="serial", checkpoint=ck, resume=True)
    with pytest.raises(TuneError, match="no checkpoint"):
        tune(SHORT, executor="serial", checkpoint=tmp_path / "none.json", resume=True)
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(TuneError, match="not a checkpoint"):
        read_checkpoint(tmp_path / "bad.json")


def test_progress_bar_only_when_asked(capsys):
    _run(iterations=2)
    assert capsys.readouterr().err == ""
    tune(SHORT, TuneSettings(wolves=6, iterations=2, seed=1), executor="serial", progress=True)
    err = capsys.readouterr().err
    assert "EGWO" in err and "best J=" in err and "eval/s" in err


# --------------------------------------------------------------------------- CLI

CLI_SHORT = ["--horizon", "0.5", "--wolves", "6", "--iterations", "3", "--seed", "2"]


def test_cli_writes_result_and_plot_and_simulate_replays(tmp_path, capsys):
    out = tmp_path / "res.json"
    assert main(["tune", *CLI_SHORT, "--executor", "serial", "--out", str(out)]) == 0
    text = capsys.readouterr()
    assert "J = " in text.out and text.err == ""  # not a terminal: no progress bar
    data = json.loads(out.read_text())
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not default_checkpoint(out).exists()  # the default checkpoint goes at the end
    assert data["controller"] == "nsmc" and set(data["gains"]) == set(GAIN_NAMES)
    assert data["seed"] == 2 and data["nfev"] == 24 and len(data["history"]) == 3
    assert data["optimizer"] == {
        "method": "egwo", "wolves": 6, "iterations": 3, "emphasis": [1.1, 1.0, 0.9],
        "bounds": {k: list(v) for k, v in PAPER.bounds_dict.items()},
    }  # fmt: skip
    assert data["armsmc_version"] and data["wall_time"] > 0
    assert data["scenario_digest"] == SHORT.digest()

    assert main(["simulate", "--gains-file", str(out), "--horizon", "0.5", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["gains"] == data["gains"]
    np.testing.assert_allclose(sim["J"], data["J"], rtol=1e-12)
    # Without options the replay runs on the scenario recorded in the file.
    assert main(["simulate", "--gains-file", str(out), "--json"]) == 0
    np.testing.assert_allclose(json.loads(capsys.readouterr().out)["J"], data["J"], rtol=1e-12)
    # Replaying on another scenario is refused (one line, exit 2) unless asked for.
    assert main(["simulate", "--gains-file", str(out), "--horizon", "1", "--json"]) == 2
    assert "scenario" in capsys.readouterr().err
    args = ["simulate", "--gains-file", str(out), "--horizon", "1", "--any-scenario", "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["horizon"] == 1.0


def test_cli_json_quiet_and_seed_options(tmp_path, capsys):
    out = tmp_path / "r.json"
    args = ["tune", *CLI_SHORT, "--executor", "serial", "--out", str(out), "--json",
            "--noise-std", "2", "--noise-seed", "7", "--optimizer", "gwo"]  # fmt: skip
    assert main(args) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["files"] == [str(out), str(out.with_suffix(".png"))]
    assert d["scenario"]["seed"] == 7 and d["scenario"]["noise_std"] == 2 and d["seed"] == 2
    assert d["optimizer"]["emphasis"] == [1.0, 1.0, 1.0]
    assert main(["tune", *CLI_SHORT, "--executor", "serial", "--out", str(out), "--quiet",
                 "--checkpoint", str(tmp_path / "kept.json")]) == 0  # fmt: skip
    assert capsys.readouterr().out == ""
    assert read_checkpoint(tmp_path / "kept.json")["solver"]["nit"] == 3  # named: kept


def test_cli_refuses_to_overwrite_an_unfinished_checkpoint(tmp_path, capsys):
    ck = tmp_path / "ck.json"
    tune(SHORT, TuneSettings(wolves=6, iterations=3, seed=2), executor="serial",
         checkpoint=ck, callback=lambda res: True)  # fmt: skip
    args = ["tune", *CLI_SHORT, "--executor", "serial", "--out", str(tmp_path / "r.json"),
            "--checkpoint", str(ck)]  # fmt: skip
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume", "--quiet"]) == 0
    assert main([*args, "--resume", "--wolves", "7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "wolves 6 (checkpoint) vs 7" in err[0]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--optimizer", "pso"], "--optimizer"),
        (["--wolves", "2"], "wolves"),
        (["--iterations", "0"], "iterations"),
        (["--seed", "-3"], "seed"),
        (["--seed", "x"], "--seed"),
        (["--bounds", "kp1=500:1"], "kp1"),
        (["--bounds", "kq1=1:2"], "kq1"),
        (["--bounds", "mu=0.5:2"], "mu"),
        (["--bounds", "kp1"], "--bounds"),
        (["--emphasis", "1,2"], "--emphasis"),
        (["--optimizer", "gwo", "--emphasis", "1.1,1,0.9"], "gwo"),
        (["--executor", "mpi"], "--executor"),
        (["--workers", "0"], "workers"),
        (["--executor", "serial", "--workers", "2"], "serial"),
        (["--resume"], "no checkpoint"),
        (["--out", "same.json", "--checkpoint", "same.json"], "--checkpoint"),
        (["--horizon", "-1"], "horizon"),
        (["--backend", "gpu"], "backend"),
        (["--config", "/nonexistent/x.toml"], "config"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["tune", "--horizon", "0.2", "--wolves", "4", "--iterations", "1", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not list(tmp_path.glob("*.json"))


# --------------------------------------------------------------------------- interruptions

_ARMSMC = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; sys.exit(main())"]


def _wait_for_iteration(proc: subprocess.Popen, ck: Path, nit: int, timeout: float = 120) -> int:
    """Poll the checkpoint until it holds iteration >= nit; return what it holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"armsmc tune exited early with {proc.returncode}")
        try:
            got = json.loads(ck.read_text())["solver"]["nit"]
        except (OSError, ValueError, KeyError):
            got = -1  # not written yet
        if got >= nit:
            return got
        time.sleep(0.002)
    proc.kill()
    pytest.fail(f"no checkpoint with iteration >= {nit} within {timeout} s")


def test_kill_9_then_ctrl_c_then_resume_equals_the_uninterrupted_run(tmp_path, capsys):
    rnd = random.SystemRandom()
    n_iter = 60
    args = ["tune", "--horizon", "0.5", "--wolves", "20", "--iterations", str(n_iter),
            "--seed", "11", "--quiet"]  # fmt: skip
    ref, out = tmp_path / "ref.json", tmp_path / "run.json"
    ck = default_checkpoint(out)
    assert main([*args, "--out", str(ref)]) == 0
    expected = json.loads(ref.read_text())

    # 1. kill -9 at a random moment after the first checkpoint.
    k1 = rnd.randint(0, 20)
    proc = subprocess.Popen([*_ARMSMC, *args, "--out", str(out)], stderr=subprocess.PIPE)
    _wait_for_iteration(proc, ck, k1)
    time.sleep(rnd.uniform(0.0, 0.02))
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL
    proc.stderr.close()
    at_kill = read_checkpoint(ck)["solver"]["nit"]
    assert at_kill < n_iter and not out.exists(), f"the run finished before the kill ({k1})"

    # 2. Resume, then Ctrl-C (SIGINT) a few iterations later: exit 130, checkpoint intact.
    k2 = at_kill + rnd.randint(1, 10)
    proc = subprocess.Popen([*_ARMSMC, *args, "--out", str(out), "--resume"],
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for_iteration(proc, ck, k2)
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=60)
    err = proc.stderr.read()
    proc.stderr.close()
    assert rc == 130, (rc, err)
    assert "interrupted" in err and "--resume" in err and str(ck) in err
    at_int = read_checkpoint(ck)["solver"]["nit"]
    assert at_kill < at_int < n_iter and not out.exists()

    # 3. Resume to the end: exactly the uninterrupted result.
    assert main([*args, "--out", str(out), "--resume"]) == 0
    got = json.loads(out.read_text())
    same = {k: got[k] for k in SAME} == {k: expected[k] for k in SAME}
    assert same, f"killed at iteration {at_kill}, interrupted at {at_int}"
    assert got["sessions"] == 3 and not ck.exists()


# --------------------------------------------------------------------------- paper scale


@pytest.mark.slow
def test_paper_scale_egwo_beats_table_1():
    r = tune(PAPER, TuneSettings(method="egwo", wolves=20, iterations=100, seed=0))
    table1 = rollout(PAPER, preset("nsmc-egwo")).J
    assert r.nfev == 2020 and r.J < table1
    assert rollout(PAPER, r.gains).J == r.J
