"""``armsmc bench``: the quick run end to end, its outputs, the floor arithmetic and bad input."""

from __future__ import annotations

import json
import math

import pytest

from armsmc.cli.main import main
from armsmc.control.laws import LawSpec
from armsmc.experiments import bench
from armsmc.sim import codegen


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One quick run with --json and --out-dir; returns (printed JSON, out dir)."""
    out = tmp_path_factory.mktemp("bench")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["bench", "--quick", "--json", "--out-dir", str(out)])
    assert code == 0
    return json.loads(buf.getvalue()), out


def test_quick_run_writes_json_readme_and_figure(quick):
    printed, out = quick
    written = json.loads((out / "bench.json").read_text())
    assert written["schema"] == printed["schema"] == bench.SCHEMA
    assert written["results"] == printed["results"]
    assert (out / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    readme = (out / "README.md").read_text()
    assert "Quick run" in readme and "scaling.png" in readme
    assert printed["machine"]["cpu_model"] in readme
    assert "/tmp" not in readme and str(out) not in readme  # no machine paths


def test_every_implementation_computes_the_same_objective(quick):
    """The timings are only comparable if every implementation computes the same J: C and
    VM to 1e-12, the general closed loop (other operations, other rounding) and the
    independent NumPy reference to 1e-9, and RK45 at max_step = dt (a different
    integrator) to 1e-6. The J values are compared here, not the bench's own differences."""
    r = quick[0]["results"]
    J = r["c_rollout"]["J"]
    assert math.isfinite(J) and J > 0
    assert r["casadi_vm"]["J"] == pytest.approx(J, rel=1e-12)
    assert r["c_rollout_general"]["J"] == pytest.approx(J, rel=1e-9)
    assert r["numpy_reference"]["J"] == pytest.approx(J, rel=1e-9)
    for k in ("casadi_vm", "c_rollout_general", "numpy_reference"):  # the reported column
        assert r[k]["rel_diff_J"] == pytest.approx(abs(r[k]["J"] - J) / abs(J), abs=1e-15)
    assert r["c_batch"]["one_core"]["J0"] == r["c_batch"]["all_cores"]["J0"] == J
    paper = r["solve_ivp"][0]
    assert paper["J_rk4"] == pytest.approx(J, rel=1e-12)
    fixed = paper["runs"][0]
    assert fixed["method"] == "RK45" and fixed["options"] == {"max_step": 0.001}
    assert fixed["finished"] and fixed["rel_diff_J_vs_rk4"] < 1e-6
    for flags in r["flags"].values():
        assert flags["rel_diff_J"] is not None and flags["rel_diff_J"] < 1e-9


def test_quick_run_reports_machine_ratios_and_targets(quick):
    res = quick[0]
    m = res["machine"]
    assert m["logical_cpus"] >= 1 and m["casadi"] and m["cflags"] == list(codegen.CFLAGS)
    q = res["ratios"]
    c_ms = res["results"]["c_rollout"]["median_ms"]
    assert q["c_rollout_ms"] == c_ms
    npr = res["results"]["numpy_reference"]
    assert q["numpy_over_c"] == pytest.approx(npr["median_ms"] / npr["c_in_turn_ms"])
    assert q["vm_over_c"] == pytest.approx(res["results"]["casadi_vm"]["median_ms"] / c_ms)
    names = [t["name"] for t in res["targets"]]
    assert names == [t[0] for t in bench.TARGETS]
    for t in res["targets"]:
        if t["value"] is None:  # not measured in this run (e.g. no native reference)
            assert t["met"] is None
            continue
        bound_ok = t["value"] <= t["target"] if t["kind"] == "max" else t["value"] >= t["target"]
        assert t["met"] == bound_ok
    tuning = res["results"]["tuning"]
    assert tuning["nfev"] == tuning["n_agents"] * (tuning["max_iter"] + 1)
    sc = res["results"]["scaling"]
    assert [h["n_steps"] for h in sc["horizon"]] == [50, 100, 200]
    assert [p["n"] for p in sc["population"]] == [1, 2, 4]


def test_op_counts_match_the_generated_c():
    """The operation count of the floor estimate is the generated step function's: its
    ``pow`` calls are the ``pow(`` in the C source."""
    import re

    spec = LawSpec("sliding", nominal_plant=True)
    counts = bench.op_counts(codegen.step_function(spec))
    src = codegen.generate_source(codegen.BuildKey(spec))
    body = re.search(r"/\* armsmc_step:.*?\n(static int .*?\n})", src, re.S).group(1)
    assert counts["pow"] == len(re.findall(r"\bpow\(", body)) == 8
    assert counts["sin"] == len(re.findall(r"\bsin\(", body))
    assert counts["unknown"] == 0


def test_floor_arithmetic():
    counts = {"pow": 2, "sin": 3, "cos": 2, "other_libm": 1, "div": 4, "arith": 100, "data": 9}
    costs = {"pow_ns": 10.0, "sincos_ns": 6.0, "sin_ns": 4.0, "div_ns": 1.0, "flop_ns": 0.1}
    fl = bench.floor_estimate(counts, costs)
    assert fl["libm_ns"] == pytest.approx(2 * 10 + 2 * 6 + (1 + 1) * 4)
    assert fl["arith_ns"] == pytest.approx(4 * 1 + 100 * 0.1)
    assert fl["step_ns"] == pytest.approx(fl["libm_ns"] + fl["arith_ns"])


@pytest.mark.parametrize("bad", ["0", "-3", "x"])
def test_bad_repeats_is_one_line_and_exit_2(bad, capsys):
    assert main(["bench", "--quick", "--repeats", bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "repeats" in err[0]


def test_critical_path_of_a_known_chain():
    """The latency bound follows the carried state: x+ = pow(x, m)·c + u has one pow, one
    multiply and one add on the loop-carried path; the sin of the other input is off it."""
    import casadi as ca

    x, u, m = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("m")
    step = ca.Function("f", [x, u, m], [x**m * 0.5 + ca.sin(u)])
    costs = {"pow_latency_ns": 20.0, "sincos_latency_ns": 15.0, "sin_latency_ns": 12.0,
             "div_latency_ns": 4.0, "flop_latency_ns": 1.0}  # fmt: skip
    cp = bench.critical_path(step, costs)
    assert cp["step_ns"] == pytest.approx(20.0 + 1.0 + 1.0)
    # From scratch the sin (12 + 1 for the add) is shorter than pow + mul + add (22).
    assert cp["first_step_ns"] == pytest.approx(22.0)
    slow_sin = {**costs, "sincos_latency_ns": 100.0, "sin_latency_ns": 100.0}
    cp2 = bench.critical_path(step, slow_sin)
    assert cp2["first_step_ns"] == pytest.approx(101.0)  # sin + add, off the carried path
    assert cp2["step_ns"] == pytest.approx(22.0)  # ...which costs nothing per step
