"""What a first-time user does: the Quickstart in a clean clone, missing extras, scenario
flags on the command line, replaying any result file that holds gains, strict options."""

from __future__ import annotations

import sys

import pytest

from armsmc.cli import main


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- the dask extra


def test_campaign_dask_without_extra_is_one_line_and_creates_nothing(tmp_path, capsys, monkeypatch):
    # Simulate an installation without the dask extra: importing it fails.
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setitem(sys.modules, "dask", None)
    code, out, err = _run(
        ["campaign", "--executor", "dask", "--runs", "1", "--iterations", "1", "--wolves", "3",
         "--mc", "0", "--horizon", "0.1", "--out-dir", str(tmp_path / "camp"), "--name", "x"],
        capsys,
    )  # fmt: skip
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "pip install" in lines[0] and ".[dask]" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "camp").exists()


# --------------------------------------------------------------------------- outputs


def _keys(obj) -> set[str]:
    if isinstance(obj, dict):
        return set(obj) | {k for v in obj.values() for k in _keys(v)}
    if isinstance(obj, list):
        return {k for v in obj for k in _keys(v)}
    return set()


def test_quickstart_leaves_a_clean_clone_clean(repo_root, tmp_path):
    """The Quickstart's first command (quick form) in a fresh clone: `git status` stays
    clean, the report lands in runs/, and its results.json holds no wall-clock times."""
    import json
    import os
    import shutil
    import subprocess

    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(repo_root), str(clone)], check=True)
    env = {**os.environ, "PYTHONPATH": str(clone / "src"), "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", "armsmc.cli", "reproduce", "--quick", "--quiet"],
        cwd=clone, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    status = subprocess.run(
        ["git", "status", "--porcelain"], cwd=clone, capture_output=True, text=True, check=True
    ).stdout
    assert status == "", status
    out = clone / "runs" / "paper-quick"
    assert (out / "README.md").is_file() and (out / "timings.json").is_file()
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert not _keys(results) & {"timings", "wall_time"}


def test_default_outputs_go_under_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run(["audit", "--preset", "pd", "--horizon", "0.2", "--name", "a"], capsys)
    assert code == 0, err
    assert (tmp_path / "runs" / "audit" / "a.json").is_file()
    code, out, err = _run(
        ["tune", "--wolves", "3", "--iterations", "1", "--seed", "0", "--horizon", "0.2",
         "--quiet"], capsys,
    )  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "runs" / "tune-result.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


@pytest.mark.parametrize(
    "argv, committed",
    [
        (["reproduce", "--check"], "reports/paper"),
        (["campaign", "--check", "--name", "paper-30"], "reports/campaign/paper-30"),
    ],
)
def test_check_still_checks_the_committed_reports(argv, committed, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing committed here: the check must look and fail
    code, out, err = _run(argv, capsys)
    assert code == 1
    assert committed in err
