"""``derive`` bounded (issue 28): the SymPy closed form within a budget, and the cache's cap.

``tests/data/rotated7.urdf`` is a 7-joint arm with an arbitrary rotation in every joint
origin and inertial frame (full inertias): its closed form would take hours and gigabytes
(its kinetic energy grows ~5× per link), so ``derive`` skips it in seconds and still
compares the two CasADi derivations. The default budget keeps the shipped arms' forms.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from armsmc import cache
from armsmc.cli.main import main
from armsmc.errors import ArmsmcNote, ParameterError
from armsmc.models import expr_cache, rigid
from armsmc.models.arm import describe
from armsmc.models.rigid import DEFAULT_BUDGET, SympyBudget, SympyBudgetExceeded
from armsmc.models.urdf import read_urdf

ROTATED7 = Path(__file__).parent / "data" / "rotated7.urdf"


def test_rotated_seven_joints_derive_returns_in_seconds(tmp_path):
    """In a child process (its peak memory measured): exit 0 in seconds, well under 1 GB,
    the skip said in one line, the CasADi derivations compared, nothing cached."""
    env = {**os.environ, "ARMSMC_CACHE": str(tmp_path / "cache")}
    t0 = time.perf_counter()
    code = (
        "import resource, sys; from armsmc.cli.main import main; rc = main(sys.argv[1:]); "
        "print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)"
    )
    res = subprocess.run(
        [sys.executable, "-c", code, "derive", "--arm", str(ROTATED7), "--out", str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    rss_mb = int(lines[-1].split()[1]) / 1e3
    skip = [x for x in lines if "no SymPy closed form" in x]
    assert len(skip) == 1, res.stdout
    assert "(its kinetic energy heads for ~" in skip[0] and "budget 120 s, 2000 MB" in skip[0]
    assert "the derivations agree to 1e-10" in res.stdout
    assert wall < 60 and rss_mb < 1000, (wall, rss_mb)
    assert not list((tmp_path / "cache").glob("rigid-*.json"))


def test_derive_json_says_why_and_budget_option(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "cache"))
    assert main(["derive", "--arm", "ur5", "--sympy-budget", "0", "--json", "--out",
                 str(tmp_path)]) == 0  # fmt: skip
    rep = json.loads(capsys.readouterr().out)
    assert rep["sympy"] is False and "sympy" not in rep["max_rel_diff"]
    assert rep["sympy_skipped"] == (
        "arm ur5: no SymPy closed form (the budget is 0 s; budget 0 s, 2000 MB, --sympy-budget)"
    )
    assert rep["agree"] and rep["sympy_budget"] == {"seconds": 0.0, "megabytes": 2000.0}
    assert main(["derive", "--arm", "ur5", "--sympy-budget", "60,x"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("armsmc: error: --sympy-budget must be ")


@pytest.mark.parametrize("arm", ["planar-rigid-2", "ur5", "panda"])
def test_the_default_budget_keeps_the_shipped_arms(arm):
    """The estimate of each shipped arm stays within the default budget (the Panda's:
    ~73 s estimated, ~17 s measured), checked on the energies alone (cheap)."""
    desc = describe(arm)
    tracker = rigid._Tracker(DEFAULT_BUDGET, desc)
    T, _, _ = rigid.energies(desc, tracker)
    sec, mb = DEFAULT_BUDGET.estimate(desc.n, len(T))
    assert sec < DEFAULT_BUDGET.seconds and mb < DEFAULT_BUDGET.megabytes


def test_prefixes_of_the_rotated_arm_fall_back_from_six_joints():
    """Which chains fall back: the rotated arm's first 5 joints stay within the default
    budget (estimated), its first 6 do not."""
    from dataclasses import replace

    desc = read_urdf(ROTATED7)

    def prefix(k):
        params = {f"m{i}": desc.parameters[f"m{i}"] for i in range(1, k + 1)}
        return replace(desc, joints=desc.joints[:k], parameters={**params, "g": 9.81})

    rigid.energies(prefix(5), rigid._Tracker(DEFAULT_BUDGET, prefix(5)))
    t0 = time.perf_counter()
    with pytest.raises(SympyBudgetExceeded, match=r"^arm rotated7: no SymPy closed form \(its "
                       r"kinetic energy (has|heads for) ~"):  # fmt: skip
        rigid.derive_rigid_uncached(prefix(6), budget=DEFAULT_BUDGET)
    assert time.perf_counter() - t0 < 30


def test_the_clock_stops_a_derivation_the_estimate_let_through(monkeypatch):
    monkeypatch.setattr(rigid, "SECONDS_PER_TERM", 0.0)  # an estimate that says "free"
    with pytest.raises(SympyBudgetExceeded, match=r"no SymPy closed form \(stopped after "):
        rigid.derive_rigid_uncached(describe("ur5"), budget=SympyBudget(seconds=0.05))


def test_budget_values():
    assert SympyBudget.parse("90") == SympyBudget(90.0, 2000.0)
    assert SympyBudget.parse(" 30 , 500 ") == SympyBudget(30.0, 500.0)
    for bad in ("", "-1", "1,2,3", "inf", "nan", "a"):
        with pytest.raises(ParameterError, match=r"^--sympy-budget must be SECONDS or "):
            SympyBudget.parse(bad)
    with pytest.raises(ParameterError, match=r"SympyBudget: seconds must be a number >= 0"):
        SympyBudget(-1.0)


# --------------------------------------------------------------------------- cache


def _entry(folder: Path, name: str, size: int, age: float) -> Path:
    p = folder / name
    p.write_bytes(b"x" * size)
    t = time.time() - age
    os.utime(p, (t, t))
    return p


def test_eviction_is_least_recently_used_and_keeps_what_is_not_ours(tmp_path):
    old = _entry(tmp_path, "rigid-aaaa.json", 400, 300)
    lib = _entry(tmp_path, "armsmc-bbbb.so", 300, 200)
    side = _entry(tmp_path, "armsmc-bbbb.sha256", 65, 200)
    new = _entry(tmp_path, "planar-3-cccc.json", 200, 100)
    mine = _entry(tmp_path, "notes.txt", 10_000, 1000)
    cache.touch(old)  # a hit: now the most recently used
    removed = cache.evict(tmp_path, cap=700)
    assert sorted(p.name for p in removed) == ["armsmc-bbbb.sha256", "armsmc-bbbb.so"]
    assert old.exists() and new.exists() and mine.exists() and not lib.exists()
    assert not side.exists()
    assert cache.evict(tmp_path, cap=0, keep=(new,)) == [old]
    info = cache.info(tmp_path)
    assert info["entries"] == 1 and info["bytes"] == 200
    assert info["kinds"]["SymPy derivations"] == {"entries": 1, "bytes": 200}
    assert cache.clear(tmp_path) == [new] and mine.exists()


def test_cap_from_the_environment(monkeypatch):
    monkeypatch.setenv("ARMSMC_CACHE_MAX_MB", "2")
    assert cache.cap_bytes() == 2 * 2**20
    for bad in ("x", "-3", "inf"):
        monkeypatch.setenv("ARMSMC_CACHE_MAX_MB", bad)
        assert cache.cap_bytes() == cache.DEFAULT_CAP_MB * 2**20


def test_a_derivation_over_the_entry_limit_is_not_cached(tmp_path, monkeypatch):
    import sympy as sp

    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path))
    monkeypatch.setattr(cache, "MAX_ENTRY_BYTES", 100)
    path = expr_cache.cache_file("rigid", b"key")
    big = sp.ImmutableMatrix([sum(sp.Symbol(f"x{k}") for k in range(50))])
    with pytest.warns(ArmsmcNote, match=r"^the derivation \(0 MiB\) is not cached: one cache "
                      r"entry holds at most 0 MiB \(armsmc.cache.MAX_ENTRY_BYTES\)$"):  # fmt: skip
        expr_cache.store(path, vectors={"G": big})
    assert not path.exists()
    monkeypatch.setattr(cache, "MAX_ENTRY_BYTES", 2**20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        expr_cache.store(path, vectors={"G": big})
    assert path.exists()


def test_cache_command(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path))
    _entry(tmp_path, "rigid-aaaa.json", 1000, 10)
    _entry(tmp_path, "armsmc-bbbb.so", 3000, 10)
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"cache folder {tmp_path}"
    assert "2 entries" in out and "SymPy derivations: 1 entries" in out
    assert main(["cache", "--info", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["bytes"] == 4000
    assert main(["cache", "--clear"]) == 0
    assert capsys.readouterr().out == f"removed 2 files (0.0 MiB) from {tmp_path}\n"
    assert not any(tmp_path.iterdir())
    assert main(["cache", "--info", "--clear"]) == 2
