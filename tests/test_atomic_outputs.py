"""Nothing half-written: a run killed at any moment leaves the old file or the new one."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time

import pytest

from armsmc.io import atomic_write_text


def test_atomic_write_replaces_whole_file(tmp_path):
    f = tmp_path / "a.txt"
    atomic_write_text(f, "old\n")
    atomic_write_text(f, "new\n")
    assert f.read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path, monkeypatch):
    f = tmp_path / "a.txt"
    atomic_write_text(f, "old\n")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_text(f, "new\n")
    assert f.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_simulate_killed_at_random_moments_leaves_old_or_new_csv(tmp_path):
    out = tmp_path / "traj.csv"
    cmd = [sys.executable, "-m", "armsmc.cli.main", "simulate", "--preset", "pd", "--horizon", "20",
           "--out", str(out)]  # fmt: skip
    env = dict(os.environ)
    # One full run: the reference for "new", and it warms the compiled-code cache.
    subprocess.run(cmd, check=True, capture_output=True, env=env, timeout=300)
    t0 = time.perf_counter()  # a second, warm run: how long one takes on this machine now
    subprocess.run(cmd, check=True, capture_output=True, env=env, timeout=300)
    t_run = time.perf_counter() - t0
    new = out.read_text()
    n_lines = new.count("\n")
    assert n_lines == 20001 + 1
    rng = random.Random(5)
    killed_while_running = 0
    for _ in range(4):
        out.write_text("old\n")
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        time.sleep(t_run * rng.uniform(0.3, 0.97))  # at random moments of the run
        if proc.poll() is None:
            killed_while_running += 1
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        text = out.read_text()
        assert text in ("old\n", new)
    assert killed_while_running >= 1
    # Temporaries of killed runs may remain (hidden, never the target name); nothing else.
    assert {p.name for p in tmp_path.iterdir() if not p.name.startswith(".")} == {"traj.csv"}
