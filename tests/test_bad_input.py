"""Bad input, table-driven: each case exits 2 with one line on stderr naming the input."""

from __future__ import annotations

import time

import pytest

from armsmc.cli.main import main
from armsmc.errors import ExpressionError
from armsmc.expr import parse

GOOD_TOML = """
name = "t"
horizon = 0.2
"""

TOML_CASES = [
    ("horizn = 1.0", "horizn"),  # unknown key, with a suggestion
    ("[arm]\nM3 = 1.0", "M3"),
    ("[arm]\nM1 = -1.0", "arm.M1"),
    ("[plant]\nL2 = 0.0", "plant.L2"),
    ("horizon = 'ten'", "horizon"),
    ("dt = 0.0", "dt"),
    ("phi = -0.1", "phi"),
    ("noise_std = nan", "noise_std"),
    ("seed = -3", "seed"),
    ("seed = 1.5", "seed"),
    ("torque_limit = [-1.0, 2.0]", "torque_limit"),
    ("horizon = 10.0\ndt = 0.003", "whole number"),
    ("horizon = 1e6", "steps"),
    ("this is not toml", "TOML"),
    ("[reference]\nqd1 = \"__import__('os')\"", "reference.qd1"),
    ("[reference]\nqd3 = 'sin(t)'", "qd3"),
    ("[initial]\nq = [1.0]", "initial.q"),
    ("[initial]\nq = ['pi', 't']", "initial.q"),
    ("[bounds]\nkp1 = [5.0, 1.0]", "bounds.kp1"),
    ("[bounds]\nkx1 = [1.0, 5.0]", "kx1"),
    ("[bounds]\nmu = [0.5, 2.0]", "bounds.mu"),
    ("[bounds]\nkd1 = [1.0]", "bounds.kd1"),
    ("[gains]\nmu = 0.5", "mu"),
    ("preset = 'nsmc-foo'", "preset"),
    ("reaching = 'up'", "reaching"),
    ("controller = 'mpc'", "controller"),
    ("arm = 3", "arm"),
]

CLI_CASES = [
    (["simulate", "--preset", "nsmc-foo"], "preset"),
    (["simulate", "--config", "/nonexistent/s.toml"], "config"),
    (["simulate", "--horizon", "-1"], "horizon"),
    (["simulate", "--horizon", "inf"], "horizon"),
    (["simulate", "--dt", "abc"], "--dt"),
    (["simulate", "--torque-limit", "0"], "torque_limit"),
    (["simulate", "--gains", "kp1"], "--gains"),
    (["simulate", "--preset", "pd", "--controller", "nsmc"], "--controller"),
    (["simulate", "--preset", "pd", "--out", "/etc/passwd/x.csv"], "passwd"),
    (["simulate", "--phi", "0", "--switching", "tanh"], "phi"),
    (["frobnicate"], "frobnicate"),
    (["derive", "--out"], "--out"),
    (["codegen", "--nope"], "--nope"),
]


@pytest.mark.parametrize("toml,needle", TOML_CASES)
def test_bad_scenario_files(tmp_path, capsys, toml, needle):
    f = tmp_path / "s.toml"
    f.write_text(toml + "\n")
    assert main(["simulate", "--config", str(f), "--horizon", "0.1", "--preset", "pd"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert needle in err[0]
    assert "Traceback" not in err[0]


@pytest.mark.parametrize("args,needle", CLI_CASES)
def test_bad_command_lines(capsys, args, needle):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert needle in err[0]


def test_unknown_key_suggests_the_closest(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("horizn = 1.0\n")
    assert main(["simulate", "--config", str(f)]) == 2
    assert "did you mean 'horizon'" in capsys.readouterr().err


def test_debug_shows_the_traceback(capsys):
    assert main(["--debug", "simulate", "--preset", "nsmc-foo"]) == 2
    assert "Traceback" in capsys.readouterr().err
    assert main(["simulate", "--preset", "nsmc-foo", "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_good_file_runs(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(GOOD_TOML)
    assert main(["simulate", "--config", str(f), "--preset", "pd"]) == 0


HOSTILE = [
    "__import__('os').system('echo pwned')",
    "t.__class__",
    "t.real",
    "().__class__.__bases__[0].__subclasses__()",
    "[x for x in (1, 2)]",
    "{t: 1}",
    "lambda: 1",
    "exec('1')",
    "eval('t')",
    "globals()",
    "__builtins__",
    "open('/etc/passwd')",
    "import os",
    "sin(t) if t else t",
    "t @ t",
    "t // 2",
    "t % 2",
    "t << 2",
    "not t",
    "t < 1",
    "f'{t}'",
    "b'x'",
    "'str'",
    "None",
    "True + t",
    "sin(x=t)",
    "sin(*[t])",
    "t[0]",
    "9**9**9",
    "t**1e6",
    "2**t",
    "1e999",
    "(" * 100 + "t" + ")" * 100,
    "-" * 300 + "t",
    "+".join(["t"] * 400),
    "sin(" * 50 + "t" + ")" * 50,
    "t" * 100_000,
    "\x00",
    "t\n__import__('os')",
    "t; t",
    "",
    "   ",
    "(t := 3)",
    "await t",
    "yield t",
    "...",
]


@pytest.mark.parametrize("text", HOSTILE)
def test_hostile_expressions_are_rejected_quickly(text):
    import casadi as ca

    t = ca.SX.sym("t")
    start = time.perf_counter()
    with pytest.raises(ExpressionError):
        parse(text, t, what="reference.qd1")
    # A safety bound, not a benchmark: rejection must not do real work.
    assert time.perf_counter() - start < 2.0


@pytest.mark.parametrize(
    "text,value",
    [("1.2*sin(5.11*t)", 1.2 * __import__("math").sin(5.11 * 0.3)), ("-t**2", -0.09),
     ("exp(-t)*cos(pi*t)", __import__("math").exp(-0.3) * __import__("math").cos(
         __import__("math").pi * 0.3)), ("abs(t - 1)", 0.7), ("2**-1 * t", 0.15)],
)  # fmt: skip
def test_allowed_expressions_evaluate(text, value):
    import casadi as ca

    t = ca.SX.sym("t")
    f = ca.Function("f", [t], [parse(text, t)])
    assert float(f(0.3)) == pytest.approx(value, rel=1e-14)


def test_example_scenario_file_is_the_paper_scenario(repo_root):
    from armsmc.control.scenario import PAPER
    from armsmc.control.scenario_file import load_scenario

    scn = load_scenario(repo_root / "examples" / "paper.toml")
    assert scn.digest() == PAPER.digest()
    assert scn.gains == PAPER.gains and scn == PAPER


@pytest.mark.parametrize(
    "args,needle",
    [
        (["simulate", "--preset", "pd", "--out", "{file}/x.csv"], "--out"),
        (["simulate", "--preset", "pd", "--plot", "{dir}"], "--plot"),
        (["tune", "--out", "{file}/r.json"], "--out"),
        (["tune", "--checkpoint", "{dir}"], "--checkpoint"),
        (["audit", "--preset", "pd", "--out-dir", "{file}"], "--out-dir"),
        (["reproduce", "--quick", "--out", "{file}"], "--out"),
        (["campaign", "--runs", "1", "--out-dir", "{file}/sub"], "--out-dir"),
        (["bench", "--quick", "--out-dir", "{file}"], "--out-dir"),
        (["derive", "--out", "{file}"], "--out"),
    ],
)
def test_unwritable_outputs_are_refused_before_any_work(tmp_path, capsys, args, needle):
    """An output path that cannot be written is one line and exit 2 when the command line
    is read: no run ends in a failed write, and the existing file is left as it was."""
    f = tmp_path / "a-file"
    f.write_text("keep me\n")
    argv = [a.format(file=f, dir=tmp_path) for a in args]
    t0 = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - t0 < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and str(tmp_path) in err[0], err
    assert f.read_text() == "keep me\n"
