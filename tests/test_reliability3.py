"""Limits, outputs, paths and malformed inputs (issue 22, items 2–7).

Every case of the issue's probe that ended in a traceback, a clobbered file, a file outside
its folder or a wrong answer: each is now one line on stderr with exit 2 (or a correct
result), before anything is allocated or written. The memory limit is set explicitly
(``ARMSMC_MEMORY_LIMIT``) where a test depends on it, so the tests do not depend on the
machine's memory.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from armsmc import limits
from armsmc.cli.main import main
from armsmc.errors import BuildError, OutputError, ParameterError

REGION_EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "region-paper.toml"
REPLAY_EXAMPLE = (
    Path(__file__).resolve().parents[1] / "reports" / "audit" / "region-nsmc-egwo-decoupled.json"
)
SHIPPED = Path(__file__).resolve().parents[1] / "src" / "armsmc" / "arms"


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("armsmc: error: "), err
    return err[0]


@pytest.fixture
def memory_16gb(monkeypatch):
    """A machine with 16 GB available, whatever this one has."""
    monkeypatch.setenv(limits.MEMORY_ENV, "16")


def _chain_urdf(path: Path, n: int) -> Path:
    """A serial chain of ``n`` revolute joints, alternating axes, 1 kg per link."""
    lines = [f'<robot name="chain{n}">', '<link name="l0"/>']
    for i in range(1, n + 1):
        lines.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1.0"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
            "</link>"
        )
        axis = "0 1 0" if i % 2 else "1 0 0"
        lines.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
            '<limit effort="100" velocity="3" lower="-3" upper="3"/></joint>'
        )
    lines.append("</robot>")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


# =========================================================================== item 2: limits


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["tune", "--wolves", "1000000000", "--horizon", "0.01"], "tuning 1000000000 wolves"),
        (["tune", "--wolves", "20", "--iterations", "1000000000000", "--horizon", "0.01"],
         "x 1000000000000 iterations"),
        (["campaign", "--runs", "1000000000", "--horizon", "0.01"], "--runs 1000000000"),
        (["campaign", "--seeds", "0-99999999999", "--horizon", "0.01"], "100000000000 seeds"),
        (["campaign", "--runs", "2", "--mc", "1000000000", "--horizon", "0.01"],
         "1000000000 Monte Carlo cases"),
        (["campaign", "--runs", "2", "--wolves", "1000000000", "--horizon", "0.01"],
         "1000000000 wolves"),
    ],
)  # fmt: skip
def test_huge_requests_are_refused_before_allocating(argv, needle, tmp_path, capsys, memory_16gb):
    out = ["--out", str(tmp_path / "r.json")] if argv[0] == "tune" else []
    out += ["--out-dir", str(tmp_path / "c")] if argv[0] == "campaign" else []
    t0 = time.perf_counter()
    assert main([*argv, *out]) == 2
    assert time.perf_counter() - t0 < 60
    line = _one_line(capsys)
    assert needle in line and "needs about" in line and "16 GB" in line, line
    assert "--memory-limit" in line
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(
    "old, new",
    [
        ("samples = 4096", "samples = 1000000000"),
        ("budget = 20000", "budget = 1000000000000"),
        ("budget = 20000", "budget = 100000000000\nbatch = 100000000000"),
    ],
)
def test_huge_region_searches_are_refused_before_allocating(
    old, new, tmp_path, capsys, memory_16gb
):
    rf = tmp_path / "r.toml"
    rf.write_text(REGION_EXAMPLE.read_text(encoding="utf-8").replace(old, new), encoding="utf-8")
    out = tmp_path / "o"
    t0 = time.perf_counter()
    assert main(["audit", "--region", str(rf), "--preset", "nsmc-egwo", "--out-dir", str(out)]) == 2
    assert time.perf_counter() - t0 < 60
    line = _one_line(capsys)
    assert new.splitlines()[-1] in line and "needs about" in line, line
    assert not out.exists()


def test_the_memory_limit_option_and_variable(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(limits.MEMORY_ENV, "16")  # restored after the test
    argv = ["simulate", "--preset", "pd", "--horizon", "100"]  # 10⁵ steps, about 20 MB
    assert main(["--memory-limit", "0.001", *argv]) == 2
    line = _one_line(capsys)
    assert "a run of 100000 steps of 2 joints needs about" in line and "1 MB" in line
    assert main([*argv, "--memory-limit=abc"]) == 2
    assert "--memory-limit must be a number of GB > 0" in _one_line(capsys)
    monkeypatch.setenv(limits.MEMORY_ENV, "-3")
    assert main(argv) == 2
    assert f"{limits.MEMORY_ENV} must be a number of GB > 0" in _one_line(capsys)
    monkeypatch.setenv(limits.MEMORY_ENV, "16")
    assert main(["--memory-limit", "1", "simulate", "--preset", "pd", "--horizon", "0.01"]) == 0
    assert os.environ[limits.MEMORY_ENV] == "1.0"  # inherited by the processes it starts


def test_memory_available_is_read_from_the_system(monkeypatch):
    monkeypatch.delenv(limits.MEMORY_ENV, raising=False)
    avail = limits.available_memory()
    assert avail is not None and avail > 1e8
    assert limits.memory_limit()[0] == avail or abs(limits.memory_limit()[0] - avail) < 1e9


def test_the_limits_admit_what_the_other_issues_need(memory_16gb):
    """2·10⁶ steps, growing restart populations (20 → 640), region budgets for a 6-joint
    arm and arms of 7 (up to 32) joints all pass on a 16 GB machine."""
    from armsmc.control.scenario import PAPER

    assert PAPER.replace(horizon=2000.0).n_steps == 2_000_000
    for n in (2, 7):
        limits.check_memory("run", limits.trajectory_bytes(2_000_000, n), reduce="-")
        limits.check_memory("csv", limits.trajectory_bytes(2_000_000, n, csv=True), reduce="-")
    for wolves in (20, 40, 80, 160, 320, 640):
        need = limits.population_bytes(wolves, 2 * 7 + 3, 7, 1000)
        need += limits.rollout_input_bytes(2_000_000, 7)
        assert limits.check_memory("pop", need, reduce="-") < 1e9
    # 6 joints: e, de, t, 7 plant parameters, d and the lifted q: 32 variables
    need = limits.region_bytes(32, 6, samples=65536, budget=1_000_000, batch=1024, work=20000)
    assert limits.check_memory("region", need, reduce="-") < 8e9
    for n in (7, 20, limits.MAX_JOINTS):
        assert limits.check_joints(n, "arm") == n
    with pytest.raises(limits.LimitError, match="at most 32"):
        limits.check_joints(33, "arm")


def test_a_200_joint_chain_is_refused_quickly(tmp_path, capsys):
    urdf = _chain_urdf(tmp_path / "chain200.urdf", 200)
    t0 = time.perf_counter()
    assert main(["simulate", "--arm", str(urdf), "--horizon", "0.01"]) == 2
    assert time.perf_counter() - t0 < 30
    line = _one_line(capsys)
    assert "has 200 joints; armsmc supports at most 32" in line, line
    from armsmc.models.arm import load_arm

    assert load_arm(_chain_urdf(tmp_path / "chain32.urdf", 32)).n == 32  # the limit admits 32


@pytest.mark.parametrize("command", ["simulate", "tune", "audit"])
def test_a_horizon_of_no_step_is_one_line(command, tmp_path, capsys):
    argv = [command, "--horizon", "1e-10"]
    argv += {"simulate": ["--preset", "pd"], "tune": ["--out", str(tmp_path / "r.json")],
             "audit": ["--preset", "pd", "--out-dir", str(tmp_path / "a")]}[command]  # fmt: skip
    assert main(argv) == 2
    assert "horizon must be at least one step dt" in _one_line(capsys)
    assert not any(tmp_path.iterdir())  # no checkpoint, no report


# =========================================================================== item 3: outputs


def test_tune_out_png_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "r.png"
    assert main(["tune", "--horizon", "0.01", "--wolves", "3", "--iterations", "1",
                 "--out", str(out)]) == 2  # fmt: skip
    line = _one_line(capsys)
    assert "--out and the convergence plot" in line and "same file" in line, line
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("derived", ["r.png", "r.checkpoint.json"])
def test_tune_never_follows_a_link_it_did_not_get(derived, tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep", encoding="utf-8")
    (tmp_path / derived).symlink_to(victim)
    argv = ["tune", "--horizon", "0.01", "--wolves", "3", "--iterations", "1", "--seed", "0"]
    assert main([*argv, "--out", str(tmp_path / "r.json")]) == 2
    assert "is a symbolic link; armsmc never follows" in _one_line(capsys)
    assert victim.read_text(encoding="utf-8") == "keep"
    assert not (tmp_path / "r.json").exists()


def test_simulate_outputs_must_be_distinct(tmp_path, capsys):
    sim = ["simulate", "--preset", "pd", "--horizon", "0.01"]
    same = tmp_path / "same.png"
    assert main([*sim, "--out", str(same), "--plot", str(same)]) == 2
    assert "--out and --plot are the same file" in _one_line(capsys)
    assert not same.exists()
    (tmp_path / "link.png").symlink_to(same)
    assert main([*sim, "--out", str(same), "--plot", str(tmp_path / "link.png")]) == 2
    assert "same file" in _one_line(capsys)
    same.write_text("x", encoding="utf-8")
    os.link(same, tmp_path / "hard.json")  # a hard link is the same file too
    assert main([*sim, "--out", str(same), "--save-run", str(tmp_path / "hard.json")]) == 2
    assert "--out and --save-run are the same file" in _one_line(capsys)
    assert same.read_text(encoding="utf-8") == "x"


def test_a_named_output_may_be_a_link_to_a_regular_file(tmp_path, capsys):
    """SECURITY.md: a path the user named may be a symbolic link to a regular file (the
    target is replaced, the link kept)."""
    target = tmp_path / "target.csv"
    target.write_text("old\n", encoding="utf-8")
    (tmp_path / "link.csv").symlink_to(target)
    assert main(["simulate", "--preset", "pd", "--horizon", "0.01", "--out",
                 str(tmp_path / "link.csv")]) == 0  # fmt: skip
    assert (tmp_path / "link.csv").is_symlink()
    assert target.read_text(encoding="utf-8").startswith("t,q1,q2")


def test_derived_output_and_distinct_outputs(tmp_path):
    from armsmc.io import derived_output, distinct_outputs

    assert derived_output(tmp_path, "a.md") == tmp_path / "a.md"
    for bad in ("", ".", "..", "../x", "a/b", "/abs", "x\0y"):
        with pytest.raises(OutputError, match="not a plain file name"):
            derived_output(tmp_path, bad)
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputError, match="symbolic link"):
        derived_output(tmp_path, "link")
    (tmp_path / "dir").mkdir()
    with pytest.raises(OutputError, match="a folder, not a regular file"):
        derived_output(tmp_path, "dir")
    distinct_outputs({"a": tmp_path / "x", "b": tmp_path / "y", "c": None, "d": "-", "e": "-"})
    with pytest.raises(OutputError, match="a and b are the same file"):
        distinct_outputs({"a": tmp_path / "x", "b": tmp_path / "." / "x"})


def test_audit_report_files_are_checked_before_any_is_written(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep", encoding="utf-8")
    (out / "mine.json").symlink_to(victim)
    argv = ["audit", "--preset", "pd", "--horizon", "0.05", "--name", "mine"]
    assert main([*argv, "--out-dir", str(out)]) == 2
    assert "is a symbolic link" in _one_line(capsys)
    assert victim.read_text(encoding="utf-8") == "keep"
    assert sorted(p.name for p in out.iterdir()) == ["mine.json"]  # no .md, no PNG


def test_region_report_files_are_checked_before_the_check_runs(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "mine-slice2.png").symlink_to(tmp_path / "victim.png")
    argv = ["audit", "--region", str(REGION_EXAMPLE), "--preset", "nsmc-egwo", "--name", "mine"]
    t0 = time.perf_counter()
    assert main([*argv, "--out-dir", str(out)]) == 2
    assert time.perf_counter() - t0 < 30  # refused before the check
    assert "mine-slice2.png is a symbolic link" in _one_line(capsys)
    assert not (tmp_path / "victim.png").exists()


# =========================================================================== item 4: paths


@pytest.mark.parametrize("name", ["../../escape", "/tmp/armsmc-escape-abs", "a/b", ".."])
def test_region_name_stays_inside_out_dir(name, tmp_path, capsys):
    out = tmp_path / "deep" / "o"
    argv = ["audit", "--region", str(REGION_EXAMPLE), "--preset", "nsmc-egwo", "--name", name]
    assert main([*argv, "--out-dir", str(out)]) == 2
    assert "--name must be a file stem" in _one_line(capsys)
    assert not (tmp_path / "deep").exists() and not Path("/tmp/armsmc-escape-abs.md").exists()
    assert not (tmp_path / "escape.md").exists()


def test_relative_arm_files_work_from_another_folder(tmp_path, capsys, monkeypatch):
    """``--arm ok.urdf``, ``--arm ok.toml`` and ``[arm] model = "ok.toml"`` (relative to the
    scenario file) from a folder that is not the repository; code generation never changes
    the working directory."""
    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    _chain_urdf(work / "ok.urdf", 2)
    shutil.copy(SHIPPED / "planar-rigid-2.toml", work / "ok.toml")
    shutil.copy(SHIPPED / "planar-rigid-2.toml", work / "sub" / "arm.toml")
    (work / "sub" / "scn.toml").write_text(
        '[arm]\nmodel = "arm.toml"\n\n[reference]\nqd = ["0.1*sin(t)", "0.1*cos(t)"]\n',
        encoding="utf-8",
    )
    monkeypatch.chdir(work)
    seen = []
    real_chdir = os.chdir
    monkeypatch.setattr(os, "chdir", lambda p: (seen.append(p), real_chdir(p))[1])
    for argv in (["--arm", "ok.urdf"], ["--arm", "ok.toml"], ["--config", "sub/scn.toml"]):
        rc = main(["simulate", *argv, "--preset", "pd", "--horizon", "0.01", "--json"])
        assert rc == 0, capsys.readouterr().err
        assert json.loads(capsys.readouterr().out)["J"] >= 0
    assert seen == [] and os.getcwd() == str(work)


# =========================================================================== items 5, 6: replay


def _replay_file(tmp_path: Path, change) -> Path:
    data = json.loads(REPLAY_EXAMPLE.read_text(encoding="utf-8"))
    cex = copy.deepcopy(data["region"]["counterexamples"][0])
    data = {"region": {"counterexamples": [change(cex)]}}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def _set(key, value):
    def change(c):
        c[key] = value
        return c

    return change


def _drop(*keys):
    def change(c):
        for k in keys:
            del c[k]
        return c

    return change


def test_a_recorded_counterexample_replays(tmp_path, capsys):
    assert main(["audit", "--replay", str(_replay_file(tmp_path, lambda c: c)), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["replay"]["joint"] == 2 and out["replay"]["violates"]


@pytest.mark.parametrize("joint", [0, -1, 3, 5, 1.0, True, "1", None])
def test_replay_joint_is_one_based_within_the_arm(joint, tmp_path, capsys):
    path = _replay_file(tmp_path, _set("joint", joint))
    assert main(["audit", "--replay", str(path)]) == 2
    assert "joint must be an integer in 1 … 2" in _one_line(capsys)


@pytest.mark.parametrize(
    "change, needle",
    [
        (_set("q", [0.1]), "q must be a list of 2 numbers"),
        (_set("q", [0.1, 0.2, 0.3]), "q must be a list of 2 numbers"),
        (_set("dq", "fast"), "dq must be a list of 2 numbers"),
        (_set("d", [0.0, "x"]), "d[1] must be a finite number"),
        (_set("q", [1e400, 0.0]), "q[0] must be a finite number"),
        (_drop("gains"), "lacks gains"),
        (_drop("q", "t"), "lacks q, t"),
        (_set("gains", {"kp1": 1.0}), "gains must map each of kp1"),
        (_set("gains", [1, 2]), "gains must map each of kp1"),
        (lambda c: {**c, "gains": {**c["gains"], "mu": 0.5}}, "gains.mu must be >= 1"),
        (lambda c: {**c, "arm": {**c["arm"], "M1": "heavy"}}, "arm.M1 must be a finite number"),
        (lambda c: {**c, "plant": {**c["plant"], "M2": -1.0}}, "plant: arm.M2"),
        (_set("plant", 5), "plant must map each of M1"),
        (_set("t", "now"), "t must be a finite number"),
        (_set("t", None), "reference boxes, not a time t"),
        (_set("eta", -1), "eta must be >= 0"),
        (_set("phi", 0), "phi must be > 0"),
        (_set("reaching", "fast"), "reaching must be one of decoupled"),
        (_set("switching", 3), "switching must be one of sign"),
        (_set("reference_expr", ["sin(t)"]), "reference_expr must be a list of 2"),
        (_set("reference_expr", ["__import__('os')", "0"]), "reference"),
    ],
)
def test_malformed_counterexamples_are_one_line(change, needle, tmp_path, capsys):
    path = _replay_file(tmp_path, change)
    assert main(["audit", "--replay", str(path)]) == 2
    line = _one_line(capsys)
    assert needle in line, line


@pytest.mark.parametrize(
    "content, needle",
    [
        (bytes(range(256)) * 4, "is not UTF-8 text"),
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b"{not json", "is not JSON"),
        (b"[1, 2]", "holds no counterexamples"),
        (b'{"region": 5}', "region must be an object"),
        (b'{"region": {"counterexamples": 5}}', "counterexamples must be a list"),
        (b'{"region": {"counterexamples": [5]}}', "must be a JSON object; got int"),
        (b'{"region": {"counterexamples": []}}', "holds no counterexamples"),
        (b'{"joint": 1}', "lacks q, dq"),
    ],
)
def test_malformed_replay_files_are_one_line(content, needle, tmp_path, capsys):
    path = tmp_path / "r.json"
    path.write_bytes(content)
    assert main(["audit", "--replay", str(path)]) == 2
    line = _one_line(capsys)
    assert needle in line, line


# =========================================================================== item 6: regions


def _region(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


@pytest.mark.parametrize(
    "old, new, needle",
    [
        ("D = 6.0", 'D = "abc*pi"', "region.D: expected a number (or 'pi', 'k*pi'"),
        ("D = 6.0", 'D = "2*pi*pi"', "region.D: expected a number"),
        ("D = 6.0", "D = -1.0", "region.D must be a finite number >= 0"),
        ("D = 6.0", "D = inf", "region.D must be a finite number >= 0"),
        ("[region.plant]", "[region.plantx]", "unknown key 'plantx'"),
        ("seed = 0", "seed = -5", "region.search.seed must be an integer in 0"),
        ("seed = 0", "seed = 1.5", "region.search.seed must be an integer in 0"),
        ("seed = 0", "seed = 0\nfoo = 1", "region.search: unknown key 'foo'"),
        ("ks_rtol = 0.02", 'ks_rtol = "a"', "ks_rtol must lie in (0, 1)"),
        ("samples = 4096", "samples = 0", "samples must be an integer >= 1"),
        ("samples = 4096", "samples = true", "samples must be an integer >= 1"),
        ("eta = 0.1", "eta = [1]", "region.eta: expected a number"),
        ('M1 = "±20%"', 'M1 = "±abc%"', "region.plant.M1: expected '±p%'"),
        ('M1 = "±20%"', "M1 = [1, 2, 3]", "region.plant.M1 must be a pair"),
        ('M1 = "±20%"', "M1 = [1, 1e308]", "outside the physical range"),
        ('M1 = "±20%"', "M1 = inf", "region.plant.M1"),
        ('M1 = "±20%"', "Q = 1", "'Q' is not a parameter"),
        ('e = [["-pi", "pi"], ["-pi", "pi"]]', 'e = "x"', "region.e needs 2 pairs"),
        ('e = [["-pi", "pi"], ["-pi", "pi"]]', "e = [[1, 2], [1, 2], [1, 2]]", "needs 2 pairs"),
        ('e = [["-pi", "pi"], ["-pi", "pi"]]', "e = [[1, 2, 3], [1, 2]]", "must be a pair"),
        ('e = [["-pi", "pi"], ["-pi", "pi"]]', "e = [[2, 1], [1, 2]]", "finite lo <= hi"),
        ('e = [["-pi", "pi"], ["-pi", "pi"]]', "e = [[nan, 1], [1, 2]]", "finite lo <= hi"),
        ('e = [["-pi", "pi"], ["-pi", "pi"]]', "", "region.e is missing"),
        ("t = [0.0, 10.0]", 't = "x"', "region.t must be a pair"),
        ("t = [0.0, 10.0]", "t = [0.0, 10.0]\nqd = [[0, 1], [0, 1]]", "give either t"),
    ],
)
def test_malformed_region_files_are_one_line(old, new, needle, tmp_path, capsys):
    text = _region(REGION_EXAMPLE.read_text(encoding="utf-8"), old, new)
    rf = tmp_path / "r.toml"
    rf.write_text(text, encoding="utf-8")
    out = tmp_path / "o"
    assert main(["audit", "--region", str(rf), "--preset", "nsmc-egwo", "--out-dir", str(out)]) == 2
    line = _one_line(capsys)
    assert needle in line, line
    assert not out.exists()


_BOXES = b'[region]\ne = [["-pi", "pi"], ["-pi", "pi"]]\nde = [[-1, 1], [-1, 1]]\n'


@pytest.mark.parametrize(
    "content, needle",
    [
        (_BOXES + b"plant = 5\n", "region.plant must be a table"),
        (_BOXES + b"search = [1]\n", "region.search must be a table"),
        (bytes(range(256)) * 4, "is not UTF-8 text"),
        (b"[region]\ne = " + b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b"region = 5\n", "region: expected a table [region]"),
        (b"x = 1\n", "has no [region] table"),
        (b"[region\n", "is not valid TOML"),
    ],
)
def test_unreadable_region_files_are_one_line(content, needle, tmp_path, capsys):
    rf = tmp_path / "r.toml"
    rf.write_bytes(content)
    assert main(["audit", "--region", str(rf), "--preset", "nsmc-egwo",
                 "--out-dir", str(tmp_path / "o")]) == 2  # fmt: skip
    assert needle in _one_line(capsys)


@pytest.mark.parametrize("arm", ["planar-3", "planar-2", "planar-rigid-2"])
def test_region_check_on_another_arm_is_one_line(arm, tmp_path, capsys):
    argv = ["audit", "--region", str(REGION_EXAMPLE), "--arm", arm, "--preset", "nsmc"]
    assert main([*argv, "--out-dir", str(tmp_path / "o")]) == 2
    line = _one_line(capsys)
    assert f"the region check is not supported yet for arm '{arm}'" in line, line
    assert "region checks run on the paper's arm" in line


@pytest.mark.parametrize(
    "exc, needle", [(MemoryError, "out of memory"), (RecursionError, "nested too deeply")]
)
def test_last_resort_errors_are_one_line(exc, needle, capsys, monkeypatch):
    import armsmc.cli.simulate as cs

    def boom(args):
        raise exc()

    monkeypatch.setattr(cs, "_cmd_simulate", boom)
    assert main(["simulate", "--preset", "pd"]) == 2
    assert needle in _one_line(capsys)


# =========================================================================== item 7: messages


def test_a_huge_mass_is_outside_the_physical_range_not_singular(tmp_path, capsys):
    urdf = _chain_urdf(tmp_path / "big.urdf", 3)
    urdf.write_text(urdf.read_text().replace('mass value="1.0"', 'mass value="1e308"', 1))
    assert main(["simulate", "--arm", str(urdf), "--horizon", "0.01"]) == 2
    line = _one_line(capsys)
    assert "mass = 1e+308 is outside the physical range" in line and "singular" not in line
    for argv in (["--arm", "ur5", "--plant-param", "m6=1e308"], ["--arm-param", "M1=1e308"],
                 ["--arm", "planar-3", "--plant-param", "L2=1e300"]):  # fmt: skip
        assert main(["simulate", *argv, "--horizon", "0.01"]) == 2
        assert "outside the physical range" in _one_line(capsys)


def test_a_mass_matrix_that_overflows_is_named():
    from armsmc.models.arm_file import check_mass_matrix

    class Joint:
        def __init__(self, name):
            self.name = name

    class Desc:  # B = [[inf, 0], [0, 1]] at q = 0, whatever the values
        n, parameters, param_names = 2, {}, ()
        joints = (Joint("shoulder"), Joint("elbow"))

        def casadi_functions(self):
            import casadi as ca

            x, par = ca.SX.sym("x", 4), ca.SX.sym("p", 0)
            return (ca.Function("B", [x, par], [ca.diag(ca.vertcat(ca.inf, 1.0))]),)

    with pytest.raises(ParameterError, match=r"mass matrix at q = 0 is not finite .*'shoulder'"):
        check_mass_matrix(Desc(), "arm.toml")


def test_a_folder_at_the_library_name_falls_back_to_the_vm(tmp_path, monkeypatch):
    from armsmc.control.laws import LawSpec
    from armsmc.control.scenario import PAPER
    from armsmc.sim import codegen

    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen, "_LIBS", {})
    monkeypatch.setattr(codegen, "_WARNED", False)
    key = codegen.BuildKey(LawSpec.for_scenario(PAPER, "pd"))
    cc = codegen.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    from armsmc.io import private_cache_dir

    private_cache_dir(create=True)
    lib = codegen.library_path(codegen.generate_source(key), cc)
    lib.mkdir()
    from armsmc.io import read_private_bytes

    assert read_private_bytes(lib) is None  # a folder is not a cache file (no Errno 21)
    with pytest.raises(BuildError, match=f"the cache entry {lib} is a folder"):
        codegen.load(key, "c")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = codegen.load(key, "auto")
    assert got.backend == "vm"
    assert any(str(lib) in str(w.message) and "virtual machine" in str(w.message) for w in caught)
    assert lib.is_dir()  # left alone
    J = got.call("armsmc_rollout", *_paper_inputs(PAPER.replace(horizon=0.01)))[0]
    assert np.isfinite(J).all()


def _paper_inputs(scn):
    from armsmc.control.scenario import preset
    from armsmc.sim.simulate import _inputs

    return _inputs(scn, preset("pd"), None)
