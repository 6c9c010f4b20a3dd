"""Bad input and a failing cluster are one line on stderr and exit 2, never a traceback
(issue 12, item 7): non-UTF-8 bytes and too deeply nested input in every file armsmc reads,
gains so extreme that the diagnosis overflows, a Dask scheduler killed mid-run and a
cluster whose workers are all gone (a timeout, the finished runs kept).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from armsmc.cli.main import main
from armsmc.sim.simulate import _nice_dt

NOT_UTF8 = b'name = "paper\xff\xfe"\n'
DEEP_TOML = "a = " + "[" * 5000
DEEP_JSON = "[" * 100000


def _one_line_exit_2(args: list[str], capsys, needle: str) -> str:
    code = main(args)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1 and lines[0].startswith("armsmc: error: "), err
    assert "Traceback" not in err and needle in lines[0], lines
    return lines[0]


# --------------------------------------------------------------------------- files


@pytest.mark.parametrize(
    "content,needle",
    [
        (NOT_UTF8, "not UTF-8 text (byte 0xff at offset 13)"),
        (DEEP_TOML.encode(), "too deeply nested"),
    ],  # fmt: skip
)
@pytest.mark.parametrize("command", ["simulate", "audit", "tune", "campaign"])
def test_config_not_utf8_or_too_deep(tmp_path, capsys, content, needle, command):
    cfg = tmp_path / "scenario.toml"
    cfg.write_bytes(content)
    extra = {"audit": ["--out-dir", str(tmp_path / "a")],
             "tune": ["--out", str(tmp_path / "r.json")],
             "campaign": ["--out-dir", str(tmp_path / "c"), "--runs", "1"]}  # fmt: skip
    _one_line_exit_2([command, "--config", str(cfg), *extra.get(command, [])], capsys, needle)


@pytest.mark.parametrize(
    "content,needle",
    [
        (b'{"gains": "\xff"}', "not UTF-8 text (byte 0xff at offset 11)"),
        (DEEP_JSON.encode(), "too deeply nested"),
    ],  # fmt: skip
)
def test_gains_file_not_utf8_or_too_deep(tmp_path, capsys, content, needle):
    f = tmp_path / "result.json"
    f.write_bytes(content)
    for command in ("simulate", "audit"):
        extra = ["--out-dir", str(tmp_path)] if command == "audit" else []
        line = _one_line_exit_2([command, "--gains-file", str(f), *extra], capsys, needle)
        assert "--gains-file" in line


@pytest.mark.parametrize(
    "content,needle",
    [
        (b'{"format": "\xff"}', "not UTF-8 text (byte 0xff at offset 12)"),
        (DEEP_JSON.encode(), "too deeply nested"),
    ],  # fmt: skip
)
def test_checkpoint_not_utf8_or_too_deep(tmp_path, capsys, content, needle):
    ck = tmp_path / "ck.json"
    ck.write_bytes(content)
    args = ["tune", "--horizon", "0.1", "--wolves", "3", "--iterations", "1",
            "--checkpoint", str(ck), "--resume", "--out", str(tmp_path / "r.json")]  # fmt: skip
    _one_line_exit_2(args, capsys, needle)
    assert ck.read_bytes() == content  # nothing the user had is changed


#: A campaign small enough to run in a second or two (in-process pool of one worker).
_CAMPAIGN = ["campaign", "--horizon", "0.1", "--runs", "1", "--wolves", "3",
             "--iterations", "1", "--mc", "0", "--workers", "1", "--quiet"]  # fmt: skip


@pytest.fixture(scope="module")
def small_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    assert main([*_CAMPAIGN, "--name", "c", "--out-dir", str(out)]) == 0
    return out / "c"


@pytest.mark.parametrize("content", [b'{"settings": "\xff"}', DEEP_JSON.encode()])
def test_campaign_json_not_utf8_or_too_deep(small_campaign, tmp_path, capsys, content):
    folder = tmp_path / "c"
    shutil.copytree(small_campaign, folder)
    (folder / "campaign.json").write_bytes(content)
    runs = (folder / "runs.jsonl").read_bytes()
    _one_line_exit_2([*_CAMPAIGN, "--name", "c", "--out-dir", str(tmp_path)], capsys,
                     "campaign.json is unreadable")  # fmt: skip
    assert (folder / "runs.jsonl").read_bytes() == runs


@pytest.mark.parametrize(
    "content,needle",
    [(b'{"inputs": "\xff"}', "not UTF-8 text"), (DEEP_JSON.encode(), "too deeply nested")],
)
def test_summary_json_not_utf8_or_too_deep(small_campaign, tmp_path, capsys, content, needle):
    folder = tmp_path / "c"
    shutil.copytree(small_campaign, folder)
    (folder / "summary.json").write_bytes(content)
    # --check: a check that fails (exit 1) with one line naming the file.
    assert main(["campaign", "--check", "--name", "c", "--out-dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "summary.json is unreadable" in err[0] and needle in err[0], err
    # A session rewrites it (the previous sessions it recorded are unreadable: none).
    assert main([*_CAMPAIGN, "--name", "c", "--out-dir", str(tmp_path)]) == 0
    assert json.loads((folder / "summary.json").read_text(encoding="utf-8"))["name"] == "c"
    (folder / "README.md").write_bytes(b"\xff\n")
    assert main(["campaign", "--check", "--name", "c", "--out-dir", str(tmp_path)]) == 1
    assert "README.md" in capsys.readouterr().err


def test_results_line_too_deep_is_a_corrupt_line(small_campaign, tmp_path, capsys):
    folder = tmp_path / "c"
    shutil.copytree(small_campaign, folder)
    with open(folder / "runs.jsonl", "a", encoding="utf-8") as fh:
        fh.write(DEEP_JSON + "\n")
    _one_line_exit_2([*_CAMPAIGN, "--name", "c", "--out-dir", str(tmp_path)], capsys,
                     "line 3 is not a armsmc.campaign.run/1 record")  # fmt: skip


# --------------------------------------------------------------------------- extreme gains


@pytest.mark.parametrize("dt", [0.0, -1.0, 5e-324, 1e-320, float("inf"), float("nan")])
def test_nice_dt_never_raises(dt):
    text = _nice_dt(dt, 10.0)
    assert isinstance(text, str) and text


@pytest.mark.parametrize("gains", ["mu=700", "kd1=1e-320", "kd1=1e-308,kd2=1e-308", "mu=1e308"])
@pytest.mark.parametrize("command", ["simulate", "audit"])
def test_extreme_gains_are_a_diagnosis_not_a_traceback(tmp_path, capsys, gains, command):
    extra = ["--out-dir", str(tmp_path)] if command == "audit" else []
    code = main([command, "--preset", "nsmc-egwo", "--gains", gains, "--horizon", "0.05",
                 "--json", *extra])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0 and "Traceback" not in err, err
    data = json.loads(out)
    if command == "simulate":
        assert data["diverged"] is True
        text = data["diagnosis"]
    else:
        text = " ".join(data["reasons"])
    assert "stiff beyond any practical step" in text, text


@pytest.mark.parametrize("weights", ["r=1e-320", "qe=1e300", "qv=1e300"])
def test_lqr_weights_too_extreme_are_one_line(capsys, weights):
    _one_line_exit_2(["simulate", "--controller", "ctlqr", "--gains", weights, "--horizon",
                      "0.05"], capsys, "the LQR solver finds no stabilising gains")  # fmt: skip


# --------------------------------------------------------------------------- Dask


_ARMSMC = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; sys.exit(main())"]
_DASK_RUNS = ["campaign", "--horizon", "0.1", "--wolves", "3", "--iterations", "1",
              "--mc", "0", "--executor", "dask", "--name", "d"]  # fmt: skip


def _records(folder: Path) -> list[str]:
    return (folder / "runs.jsonl").read_text(encoding="utf-8").splitlines()


def test_dask_cluster_without_workers_times_out_and_keeps_the_runs(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster:  # fmt: skip
        addr = cluster.scheduler_address
        args = [*_DASK_RUNS, "--scheduler", addr, "--out-dir", str(tmp_path), "--quiet"]
        assert main([*args, "--runs", "1"]) == 0
        before = _records(tmp_path / "d")
        assert len(before) == 2
        cluster.scale(0)
        with distributed.Client(addr, set_as_default=False) as c:
            t_end = time.monotonic() + 20
            while c.nthreads() and time.monotonic() < t_end:
                time.sleep(0.1)
            assert not c.nthreads()
        t0 = time.monotonic()
        line = _one_line_exit_2([*args, "--runs", "2", "--dask-timeout", "1"], capsys,
                                "no Dask worker for 1 s")  # fmt: skip
        elapsed = time.monotonic() - t0
    assert "2 finished runs are in" in line and "run the same command again" in line
    assert elapsed < 10, elapsed
    assert _records(tmp_path / "d") == before  # the finished runs are kept


def test_dask_executor_without_workers_times_out(capsys):
    distributed = pytest.importorskip("distributed")
    import logging

    import numpy as np

    from armsmc.control.scenario import PAPER, preset
    from armsmc.sim.executors import DaskError, DaskExecutor

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster:  # fmt: skip
        cluster.scale(0)
        ex = DaskExecutor(scheduler=cluster.scheduler_address, progress_timeout=1)
        X = np.array([preset("nsmc-egwo").law_vector()] * 2)
        t0 = time.monotonic()
        with pytest.raises(DaskError, match="no Dask worker for 1 s"):
            ex.map_population(PAPER.replace(horizon=0.05), "nsmc", X)
        assert time.monotonic() - t0 < 10
        ex.close()


def test_dask_timeout_must_be_positive(tmp_path, capsys):
    _one_line_exit_2([*_DASK_RUNS, "--runs", "1", "--out-dir", str(tmp_path),
                      "--dask-timeout", "0"], capsys,
                     "--dask-timeout must be a number of seconds > 0")  # fmt: skip
    assert not list(tmp_path.iterdir())


def test_dask_scheduler_killed_mid_run_is_one_line_and_keeps_the_runs(tmp_path):
    pytest.importorskip("distributed")
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}
    sched_file = tmp_path / "scheduler.json"
    sched = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--dashboard-address", "127.0.0.1:0",
         "--scheduler-file", str(sched_file)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
    )  # fmt: skip
    worker = None
    try:
        t_end = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < t_end:
            time.sleep(0.1)
        addr = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
             "--nworkers", "1", "--no-nanny"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        )  # fmt: skip
        out = tmp_path / "out"
        camp = subprocess.Popen(
            # runs of about 0.4 s each, so that the scheduler dies while runs are left
            [*_ARMSMC, *_DASK_RUNS, "--runs", "6", "--horizon", "2", "--iterations", "200",
             "--scheduler", addr, "--out-dir", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        runs = out / "d" / "runs.jsonl"

        def kill_after_first_run() -> None:
            t_end = time.monotonic() + 60
            while time.monotonic() < t_end and camp.poll() is None:
                if runs.exists() and runs.read_bytes().count(b"\n") >= 1:
                    sched.send_signal(signal.SIGKILL)
                    return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_after_first_run)
        killer.start()
        _, err = camp.communicate(timeout=90)
        killer.join()
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    lines = err.strip().splitlines()
    assert camp.returncode == 2, err
    assert "Traceback" not in err
    assert (
        lines[-1].startswith("armsmc: error: the Dask scheduler at ") and "was lost" in lines[-1]
    ), err
    assert sum(ln.startswith("armsmc:") for ln in lines) == 1
    kept = runs.read_text(encoding="utf-8").splitlines()
    assert 1 <= len(kept) < 12 and f"{len(kept)} finished runs are in" in lines[-1]
    for ln in kept:
        assert json.loads(ln)["format"] == "armsmc.campaign.run/1"
