"""``armsmc export`` (issue 27): the exported C law against the compiled closed loop, the
golden test, ``--check`` of stale and hand-edited exports, hostile names, non-finite
inputs, two exports in one program, the float law in the loop.

The golden rows are the compiled closed loop's own torques (``armsmc_signals``, or the held
torque a sampled-data rollout recorded); ``check_export`` builds the export with
``-std=c99 -Wall -Wextra -Werror -pedantic`` and runs ``test_golden.c`` on every row, so
"the golden test passes in double" is "the exported law equals the compiled closed loop's
torque to 1e-12 at every golden row".
"""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.cli import main
from armsmc.control.family import Gains
from armsmc.control.scenario import PAPER, preset
from armsmc.control.scenario_file import load_scenario
from armsmc.errors import ParameterError
from armsmc.sim.codegen import compiler
from armsmc.sim.export import ExportInputs, check_export, export, simulate_exported
from armsmc.sim.export.emit import check_prefix, identifier, identifiers, literal
from armsmc.sim.export.golden import KINDS, MIN_ROWS
from armsmc.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
CC = compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler")
SHORT = PAPER.replace(horizon=2.0)

#: The controllers of the issue, each on the paper's arm (2 s of its scenario).
CONTROLLERS = {
    "nsmc": (SHORT, PAPER.gains),
    "smc": (SHORT, preset("smc")),
    "pdsmc": (SHORT, preset("pdsmc")),
    "pd": (SHORT, preset("pd")),
    "ctlqr": (SHORT, preset("ctlqr")),
    "stsmc": (SHORT, Gains("stsmc", n=2)),
    "nsmc_held": (SHORT.replace(control_period=0.004), PAPER.gains),
    "nsmc_tanh": (SHORT.replace(switching="tanh", torque_limit=(60.0, 40.0)), PAPER.gains),
}


def _export(tmp_path: Path, scn, gains, precision="double", name="ctl"):
    out = tmp_path / name
    written, rendered, man = export(ExportInputs(scn, gains, precision, name), out)
    return out, rendered, man


def _golden(out: Path) -> tuple[list[str], np.ndarray]:
    lines = (out / "golden.csv").read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


# --------------------------------------------------------------------------- units


def test_literals_read_back_and_names_become_identifiers():
    for v in (345.16, 1e-300, -0.0031000000000001027, 2.0**60, 1 / 3, 5e-324):
        assert float(literal(v, "double")) == v
        assert np.float32(literal(v, "float")[:-1]) == np.float32(v)
    assert literal(float("inf"), "float") == "INFINITY" and literal(1e39, "float") == "INFINITY"
    assert identifier('*/ system("x"); /*', "j") == "___system__x______"
    assert identifier("9lives", "j") == "_9lives" and identifier("!!", "j") == "j"
    assert identifiers(["a-b", "a_b", ""], "joint") == ("a_b", "a_b_2", "joint3")
    for bad in ("1x", "int", "a-b", "__x", "_Abc", "x" * 32, ""):
        with pytest.raises(ParameterError, match="--name"):
            check_prefix(bad)


# --------------------------------------------------------------------------- the law


@needs_cc
@pytest.mark.parametrize("case", list(CONTROLLERS))
def test_the_exported_law_equals_the_compiled_closed_loop_at_every_golden_row(tmp_path, case):
    scn, gains = CONTROLLERS[case]
    out, rendered, man = _export(tmp_path, scn, gains)
    cols, rows = _golden(out)
    assert len(rows) >= MIN_ROWS and man["golden_rows"] == len(rows)
    law = rendered.law
    if law.stateful:  # whole sequences of control instants from init
        assert set(rows[:, 0]) == {KINDS["sequence"]} and len(set(rows[:, 1])) > 1
    else:
        assert {KINDS["trajectory"], KINDS["random"]} <= set(rows[:, 0])
    if gains.family.has_surface:
        s = rows[:, [cols.index(f"s{i}") for i in (1, 2)]]
        assert np.min(np.abs(s)) >= 1e-6  # where round-off cannot flip sign(s)
        if not law.stateful:
            assert rendered.golden.count("surface") >= 300
            assert np.median(np.abs(s[rows[:, 0] == KINDS["surface"]])) < 1e-3
    assert man["measured"]["tau"] <= 1e-12 and man["tolerances"]["tau"] == 1e-12
    rep = check_export(out, cross=False)
    assert rep.passed, rep.to_dict()
    assert rep.host["worst"][0] <= 1e-12 and rep.host["ns_per_call"] > 0
    assert rep.objects["writable"] == [] and rep.objects["foreign"] == []
    text = (out / "ctl.h").read_text()
    assert ("int ctl_step(" in text) == law.stateful
    assert ("int ctl_torque(" in text) == (law.states == 0)


@needs_cc
def test_golden_torques_are_the_compiled_signals(tmp_path):
    """Independently of the C: the golden rows' torques are what the compiled closed loop's
    signals function gives at their states and times."""
    from armsmc.sim.simulate import library

    scn, gains = CONTROLLERS["nsmc"]
    out, _, _ = _export(tmp_path, scn, gains)
    cols, rows = _golden(out)
    idx = {g: [cols.index(f"{g}{i}") for i in (1, 2)] for g in ("q", "dq", "tau", "qd")}
    lib = library(scn, "nsmc", specialise=False)
    ins = scn.inputs(gains, steps=1)
    Xs = np.hstack([rows[:, idx["q"]], rows[:, idx["dq"]]]).T
    tau, _, qd, _ = lib.call("armsmc_signals", Xs, rows[:, 2], ins.p, ins.arm, ins.cfg)
    assert_allclose(tau.T, rows[:, idx["tau"]], rtol=0, atol=0)
    assert_allclose(qd.T, rows[:, idx["qd"]], rtol=0, atol=0)


# --------------------------------------------------------------------------- arms


ARMS = {
    "paper": lambda: (PAPER, PAPER.gains),
    "planar-3": lambda: (load_scenario(ROOT / "examples" / "planar-3.toml"), None),
    "ur5": lambda: (load_scenario(ROOT / "examples" / "ur5.toml"), None),
}


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("arm", list(ARMS))
def test_export_and_check_on_the_arms(tmp_path, arm, precision):
    scn, gains = ARMS[arm]()
    out, rendered, man = _export(tmp_path, scn, gains or scn.gains, precision)
    rep = check_export(out, cross=True)
    assert rep.passed, rep.to_dict()
    tol = man["tolerances"]["tau"]
    if precision == "double":
        assert tol == 1e-12 and man["measured"]["tau"] <= 1e-12
    else:  # the measured bound, stated, and the test's tolerance above it
        assert 0 < man["measured"]["tau"] < 1e-3 and tol >= 8 * man["measured"]["tau"]
        assert f"{tol:.3g} (1 + |τ_i|)" in (out / "README.md").read_text()
        assert "typedef float ctl_real;" in (out / "ctl.h").read_text()
    for r in (rep.cortex_m7, rep.qemu_arm):  # measured where the tools exist, else said so
        assert (
            ("skipped" in r)
            or ("text" in r and r["data"] == 0 and r["bss"] == 0)
            or (r.get("passed") is True)
        )


# --------------------------------------------------------------------------- --check


@needs_cc
def test_a_hand_edited_or_stale_export_fails_the_check(tmp_path, capsys):
    arm = tmp_path / "arm.toml"
    arm.write_text((ROOT / "src/armsmc/arms/planar-rigid-2.toml").read_text())
    scn = load_scenario(_scenario_file(tmp_path, arm))
    out, _, _ = _export(tmp_path, scn, scn.gains)
    assert main(["export", "--check", str(out), "--no-cross"]) == 0
    assert "PASS" in capsys.readouterr().out
    c = out / "ctl.c"
    good = c.read_text()
    c.write_text(good.replace("const double a0 =", "const double a0 = 1e-300 +", 1))
    assert main(["export", "--check", str(out), "--no-cross"]) == 1
    text = capsys.readouterr().out
    assert "edited: ctl.c" in text and "stale: ctl.c" in text
    c.write_text(good)
    arm.write_text(arm.read_text().replace("viscous = 0.1", "viscous = 0.2", 1))
    assert main(["export", "--check", str(out), "--no-cross", "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    # the arm's digest is in the version stamp (a new process would also find the golden
    # rows stale: the plant's friction changed)
    assert rep["check"] == "fail" and rep["edited"] == [] and "ctl.c" in rep["stale"]
    assert rep["host"]["passed"]  # the old export still builds and passes its own rows


def _scenario_file(tmp_path: Path, arm: Path) -> Path:
    f = tmp_path / "scn.toml"
    f.write_text(f'horizon = 1.0\n[arm]\nmodel = "{arm.name}"\n[plant]\nm2 = 1.2\n')
    return f


def test_check_refuses_what_is_not_an_export(tmp_path, capsys):
    assert main(["export", "--check", str(tmp_path)]) == 2
    assert main(["export", "--check", str(tmp_path), "--preset", "pd"]) == 2
    assert main(["export", "--name", "1bad", "--horizon", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("armsmc: error: ") for e in err)
    assert "manifest.json" in err[0] and "--preset" in err[1] and "--name" in err[2]


@needs_cc
def test_the_check_says_when_the_cross_tools_are_absent(tmp_path, monkeypatch, capsys):
    import armsmc.sim.export.toolchain as tc

    out, _, _ = _export(tmp_path, SHORT, preset("pd"))
    real = shutil.which
    monkeypatch.setattr(tc.shutil, "which", lambda c: None if "arm" in c else real(c))
    assert main(["export", "--check", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Cortex-M7: skipped, arm-none-eabi-gcc not found (Debian: apt-get install" in text
    assert "qemu-arm): skipped, arm-linux-gnueabihf-gcc and qemu-arm not found" in text
    monkeypatch.setattr(tc.shutil, "which", lambda c: None)
    monkeypatch.setattr("armsmc.sim.codegen.compiler", lambda: None)
    assert main(["export", "--check", str(out)]) == 2
    assert "no C compiler" in capsys.readouterr().err


# --------------------------------------------------------------------------- hostile names


HOSTILE_JOINT = '*/_system("touch_x");/*'
HOSTILE_LINK = 'l");int_evil=1;//'


@needs_cc
def test_hostile_names_in_an_arm_file_never_reach_the_c(tmp_path):
    text = (ROOT / "src/armsmc/arms/planar-rigid-2.toml").read_text()
    text = text.replace('name = "q1"', f"name = '{HOSTILE_JOINT}'").replace(
        'name = "link2"', f"name = '{HOSTILE_LINK}'"
    )
    arm = tmp_path / "arm.toml"
    arm.write_text(text)
    ref = "sin(t) # */ int injected = 1; /*"
    scn = load_scenario(_scenario_file(tmp_path, arm)).replace(reference=(ref, "0.5*cos(t)"))
    out, rendered, _ = _export(tmp_path, scn, scn.gains)
    assert rendered.law.joint_names[0] == "___system__touch_x_____"
    for f in out.iterdir():
        body = f.read_text()
        for needle in (HOSTILE_JOINT, HOSTILE_LINK, "system(", "evil", "injected", 'touch_x"'):
            assert needle not in body, (f.name, needle)
    assert check_export(out, cross=False).passed


# --------------------------------------------------------------------------- the C contract


def _shared(out: Path, name: str, tmp_path: Path) -> ctypes.CDLL:
    so = tmp_path / f"lib{name}.so"
    subprocess.run([CC, "-std=c99", "-O2", "-fPIC", "-shared", str(out / f"{name}.c"), "-lm",
                    "-o", str(so)], check=True)  # fmt: skip
    return ctypes.CDLL(str(so))


@needs_cc
def test_a_non_finite_input_returns_non_zero_and_a_zero_torque(tmp_path):
    out, rendered, _ = _export(tmp_path, SHORT, PAPER.gains)
    lib = _shared(out, "ctl", tmp_path)
    D2 = ctypes.c_double * 2
    ok, tau = D2(0.1, 0.2), D2(7.0, 7.0)
    for bad in (float("nan"), float("inf"), -float("inf")):
        args = [D2(bad, 0.0), ok, ok, ok, ok]
        assert lib.ctl_torque(*args, tau) == 1 and list(tau) == [0.0, 0.0]
        gains = (ctypes.c_double * 7)(*PAPER.gains.values())
        arm = (ctypes.c_double * 5)(*PAPER.arm.as_vector())
        assert lib.ctl_torque_p(ok, ok, ok, ok, D2(0.0, bad), gains, arm, tau) == 1
        gains[4] = bad
        assert lib.ctl_torque_p(ok, ok, ok, ok, ok, gains, arm, tau) == 1
        assert list(tau) == [0.0, 0.0]
    assert lib.ctl_torque(ok, ok, ok, ok, ok, tau) == 0 and tau[0] != 0.0
    # a finite input whose torque is not finite: 2 (C(q, dq) dq overflows)
    big = D2(1e300, 0.0)
    assert lib.ctl_torque(ok, big, ok, ok, ok, tau) == 2 and list(tau) == [0.0, 0.0]


MAIN_C = r"""
#include <stdio.h>
#include "a.h"
#include "b.h"
int main(void) {
  double q[2] = {0.3, -0.2}, z[2] = {0.0, 0.0}, qd[2], dqd[2], ddqd[2], ta[2], tb[2];
  b_real qb[2] = {0.3f, -0.2f}, zb[2] = {0, 0}, ub[2];
  a_reference(0.5, qd, dqd, ddqd);
  if (a_torque(q, z, qd, dqd, ddqd, ta) || b_torque(qb, zb, zb, zb, zb, ub)) return 1;
  tb[0] = ub[0]; tb[1] = ub[1];
  printf("%.17g %.17g %.17g %.17g\n%s\n%s\n", ta[0], ta[1], tb[0], tb[1], a_version, b_version);
  return 0;
}
"""


@needs_cc
def test_two_exports_with_different_prefixes_link_into_one_program(tmp_path):
    a, _, _ = _export(tmp_path, SHORT, PAPER.gains, name="a")
    b, _, _ = _export(tmp_path, SHORT, preset("pd"), "float", name="b")
    src = tmp_path / "main.c"
    src.write_text(MAIN_C)
    exe = tmp_path / "both"
    cmd = [CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", f"-I{a}", f"-I{b}",
           str(src), str(a / "a.c"), str(b / "b.c"), "-lm", "-o", str(exe)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split(
        "\n"
    )
    ta = [float(x) for x in lines[0].split()]
    assert lines[1].startswith("armsmc ") and "controller nsmc" in lines[1]
    assert "controller pd" in lines[2] and "precision float" in lines[2]
    # a's torque against the compiled closed loop at the same state
    from armsmc.sim.simulate import library

    lib = library(SHORT, "nsmc", specialise=False)
    ins = SHORT.inputs(PAPER.gains, steps=1)
    tau = lib.call("armsmc_signals", np.array([[0.3], [-0.2], [0.0], [0.0]]), [0.5], ins.p,
                   ins.arm, ins.cfg)[0]  # fmt: skip
    assert_allclose(ta[:2], tau.ravel(), rtol=1e-12)
    assert_allclose(ta[2:], [-200 * 0.3, 200 * 0.2], rtol=1e-6)  # PD: -kp e, in float


@needs_cc
@pytest.mark.skipif(shutil.which("cmake") is None, reason="no cmake")
def test_the_cmake_project_builds_and_its_test_passes(tmp_path):
    out, _, _ = _export(tmp_path, SHORT, preset("pd"))
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(out), "-B", str(build)], ["cmake", "--build", str(build)],
                ["ctest", "--test-dir", str(build), "--output-on-failure"]):  # fmt: skip
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr
    assert not (out / "build").exists()


# --------------------------------------------------------------------------- in the loop


@needs_cc
@pytest.mark.parametrize("case", ["nsmc", "ctlqr", "nsmc_held", "stsmc"])
def test_the_exported_law_in_the_closed_loop(case):
    scn, gains = CONTROLLERS[case]
    d = simulate_exported(scn, gains, "double")
    f = simulate_exported(scn, gains, "float")
    # the exported double law reproduces the compiled closed loop (super-twisting: its
    # sampled-data version at T = dt, which is what the exported step is)
    ref = scn.replace(control_period=scn.dt) if case == "stsmc" else scn
    assert_allclose(d.J, simulate(ref, gains).J, rtol=1e-12)
    assert d.mode == ("step" if case in ("stsmc", "nsmc_held") else "stage")
    assert not f.diverged and abs(f.J - d.J) <= 1e-5 * d.J and f.J != d.J


@needs_cc
def test_simulate_reports_the_float_law_beside_the_double(capsys):
    rc = main(["simulate", "--preset", "pd", "--horizon", "1", "--controller-precision",
               "float", "--json"])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    x = out["exported_law"]
    assert x["precision"] == "float" and x["law_called"] == "stage"
    assert_allclose(x["J_double"], out["J"], rtol=1e-12)
    assert abs(x["J"] - out["J"]) < 1e-5 * out["J"]


@needs_cc
def test_the_cli_records_the_result_file_and_writes_under_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    res = tmp_path / "result.json"
    gains = {"kp1": 150.0, "kd1": 20.0, "kp2": 120.0, "kd2": 15.0}
    res.write_text(json.dumps({"controller": "pd", "gains": gains}))
    assert main(["export", "--gains-file", str(res), "--horizon", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    folder = Path(out["folder"])
    assert folder == Path("runs/export/armsmc_pd") and (folder / "armsmc_pd.h").is_file()
    man = json.loads((folder / "manifest.json").read_text())
    assert man["gains_file"]["path"] == str(res) and len(man["gains_file"]["sha256"]) == 64
    assert man["gains"] == gains
    assert set(man["files"]) == {"armsmc_pd.h", "armsmc_pd.c", "golden.csv", "test_golden.c",
                                 "Makefile", "CMakeLists.txt", "README.md"}  # fmt: skip
    assert not list(tmp_path.glob("runs/export/armsmc_pd/.*.tmp"))


def test_a_csv_reference_exports_as_a_constant_table(tmp_path, capsys):
    """A ``[reference] file`` becomes the spline's constants in the C (no path, no file
    text), and the export passes its golden test."""
    t = np.linspace(0.0, 1.0, 21)
    rows = "\n".join(f"{a!r},{float(np.sin(2 * a))!r},{float(0.5 * np.cos(3 * a))!r}"
                     for a in map(float, t))  # fmt: skip
    (tmp_path / "traj.csv").write_text("t,q1,q2\n" + rows + "\n", encoding="utf-8")
    cfg = tmp_path / "scn.toml"
    cfg.write_text('horizon = 1.0\n[reference]\nfile = "traj.csv"\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["export", "--config", str(cfg), "--preset", "nsmc-egwo", "--out", str(out)]) == 0
    capsys.readouterr()
    for f in out.glob("armsmc_nsmc.*"):
        text = f.read_text(encoding="utf-8")
        assert "traj" not in text and str(tmp_path) not in text
    assert main(["export", "--check", str(out), "--no-cross"]) == 0
