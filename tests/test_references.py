"""References that are not smooth expressions (issue 28, item 5): ``min``, ``max``,
conditionals (``a if c else b``, ``piecewise``) and ``heaviside``, with a note where the
derivatives the law needs are piecewise; and a CSV table ``t,q1,…,qn`` interpolated by a
cubic or quintic spline, checked against the expression it was sampled from."""

from __future__ import annotations

import ast
import json
import pickle
import random
import warnings

import casadi as ca
import numpy as np
import pytest

from armsmc.cli import main
from armsmc.control.scenario import PAPER, preset
from armsmc.control.scenario_file import load_scenario, scenario_from_dict
from armsmc.errors import ArmsmcError, ArmsmcNote, ExpressionError
from armsmc.expr import _tree, canonical, non_smooth, parse, reference_functions
from armsmc.reftable import Table, TableColumn, read_table
from armsmc.sim.simulate import rollout, simulate

T = np.linspace(-1.0, 4.0, 251)


def _values(text: str, times=T) -> np.ndarray:
    t = ca.SX.sym("t")
    f = ca.Function("f", [t], [parse(text, t)])
    return np.array(f.map(len(times))(times), float).ravel()


# --------------------------------------------------------------------------- the language


@pytest.mark.parametrize(
    "text,want",
    [
        ("min(t, 1)", lambda t: np.minimum(t, 1)),
        ("Max(sin(t), 0.5, t - 2)", lambda t: np.maximum(np.maximum(np.sin(t), 0.5), t - 2)),
        ("heaviside(t - 1)", lambda t: (t >= 1).astype(float)),
        ("Heaviside(t-1)*(t-1)**2", lambda t: np.where(t >= 1, (t - 1) ** 2, 0.0)),
        ("0 if t < 1 else t - 1", lambda t: np.where(t < 1, 0.0, t - 1)),
        ("1 if 0 <= t < 2 else -1", lambda t: np.where((0 <= t) & (t < 2), 1.0, -1.0)),
        ("piecewise((0, t < 1), (t - 1, t <= 2), (1, True))",
         lambda t: np.where(t < 1, 0.0, np.where(t <= 2, t - 1, 1.0))),
        ("Piecewise((sin(t), t > 3 or not t > 0), (0.5, True))",
         lambda t: np.where((t > 3) | ~(t > 0), np.sin(t), 0.5)),
        ("2 if t >= 1 and t < 3 else (3 if t > 3 else 4)",
         lambda t: np.where((t >= 1) & (t < 3), 2.0, np.where(t > 3, 3.0, 4.0))),
    ],
)  # fmt: skip
def test_min_max_conditionals_and_heaviside_evaluate_as_written(text, want):
    np.testing.assert_array_equal(_values(text), want(T))
    c = canonical(text)
    assert canonical(c) == c
    np.testing.assert_array_equal(_values(c), want(T))


def test_canonical_text_of_the_new_syntax():
    assert canonical("min( t ,1 ) # x") == "min(t,1)"
    assert canonical("Max(t, 2)") == "max(t,2)" and canonical("Heaviside(t)") == "heaviside(t)"
    assert canonical("Piecewise((0, t<1), (t, True))") == "piecewise((0,t<1),(t,True))"
    assert canonical("(0 if t < 1 else 1) * 2") == "(0 if t<1 else 1)*2"
    assert canonical("0 if (t < 1 or t > 2) and t < 5 else 1") == (
        "0 if (t<1 or t>2) and t<5 else 1"
    )
    assert canonical("1 if t < 1 else (2 if t < 2 else 3)") == "1 if t<1 else 2 if t<2 else 3"
    assert canonical("(1 if t < 1 else 2) if t < 5 else 3") == "(1 if t<1 else 2) if t<5 else 3"
    assert canonical("-(t if t > 0 else 0)**2") == "-(t if t>0 else 0)**2"


def test_canonical_keeps_the_tree_of_random_conditional_expressions():
    """As for the smooth language: printing with the fewest parentheses gives back the same
    syntax tree and is a fixed point, on random expressions with the new nodes."""
    rng = random.Random(11)

    def cond(depth: int) -> str:
        k = rng.choice(["cmp", "cmp", "chain", "and", "or", "not"])
        if depth > 3 or k == "cmp":
            return f"({val(depth + 1)}){rng.choice(['<', '<=', '>', '>='])}({val(depth + 1)})"
        if k == "chain":
            return f"({val(depth + 1)})<({val(depth + 1)})<=({val(depth + 1)})"
        if k == "not":
            return f"not ({cond(depth + 1)})"
        return f"({cond(depth + 1)}) {k} ({cond(depth + 1)})"

    def val(depth: int) -> str:
        if depth > 3 or rng.random() < 0.3:
            return rng.choice(["t", "pi", "2", "0.5", "1e-3"])
        k = rng.choice(["bin", "if", "min", "max", "pw", "h", "neg"])
        if k == "bin":
            return f"({val(depth + 1)}){rng.choice('+-*/')}({val(depth + 1)})"
        if k == "if":
            return f"({val(depth + 1)}) if ({cond(depth + 1)}) else ({val(depth + 1)})"
        if k in ("min", "max"):
            return f"{k}({', '.join(val(depth + 1) for _ in range(rng.randint(2, 3)))})"
        if k == "pw":
            return f"piecewise(({val(depth + 1)}, {cond(depth + 1)}), ({val(depth + 1)}, True))"
        if k == "h":
            return f"heaviside({val(depth + 1)})"
        return f"-({val(depth + 1)})"

    checked = 0
    for _ in range(2000):
        text = val(0)
        try:
            c = canonical(text)
        except ExpressionError:  # too deep, too long or too many nodes
            continue
        assert ast.dump(_tree(c, "x")) == ast.dump(_tree(text, "x")), text
        assert canonical(c) == c
        checked += 1
    assert checked > 1000


@pytest.mark.parametrize(
    "text,needle",
    [
        ("(t < 1)*2", "a comparison is a condition, not a value"),
        ("1 if t == 1 else 0", "compares with <, <=, > or >="),
        ("1 if t else 0", "a condition must be a comparison"),
        ("piecewise((0, t < 1))", "the last one (value, True)"),
        ("piecewise((0, t < 1), (1, t > 1))", "the last one (value, True)"),
        ("piecewise(0, True)", "(value, condition) pairs"),
        ("min(t)", "min() takes two or more arguments"),
        ("heaviside(t, 1)", "heaviside() takes exactly one argument"),
        ("max(t, key=1)", "takes no keyword arguments"),
        ("True", "only numbers are allowed as constants"),
        ("mix(t, 1)", "did you mean 'min'"),
        ("1 if t < 1 else __import__('os')", "not allowed"),
    ],
)
def test_bad_conditionals_are_one_line_naming_the_input(text, needle):
    with pytest.raises(ExpressionError, match=None) as exc:
        canonical(text, what="reference.qd1")
    msg = str(exc.value)
    assert needle in msg and msg.startswith("reference.qd1") and "\n" not in msg


def test_derivatives_are_taken_piecewise():
    t, qd, dqd, ddqd = reference_functions(("t**3 if t > 1 else t", "max(t**2, 2*t)"))
    f = ca.Function("f", [t], [qd, dqd, ddqd])
    q, dq, ddq = (np.array(v, float).ravel() for v in f(1.5))
    np.testing.assert_allclose(q, [3.375, 3.0])
    np.testing.assert_allclose(dq, [6.75, 2.0])
    np.testing.assert_allclose(ddq, [9.0, 0.0])


def test_a_non_smooth_reference_notes_it_once():
    assert non_smooth("sin(t)") == [] and non_smooth("abs(t)") == ["abs"]
    assert non_smooth("max(0, t) if t < 2 else heaviside(t)") == ["if-else", "max", "heaviside"]
    ref = ("min(sin(t), 0.25)", "0.5*sin(3*t)")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        PAPER.replace(reference=ref)
        PAPER.replace(reference=ref, horizon=2.0)  # the same expression: no second note
        PAPER.replace(reference=("sin(t)", "cos(t)"))
    notes = [str(x.message) for x in w if issubclass(x.category, ArmsmcNote)]
    assert len(notes) == 1
    assert notes[0].startswith("reference.qd1 = 'min(sin(t),0.25)' is not smooth (min)")
    assert "the law uses q̈_d" in notes[0]


def test_min_max_references_run_compiled(capsys):
    """``min``/``max`` in the compiled step: ``q_d`` as NumPy computes it, and the same
    closed loop, bit for bit, as the same reference written with conditionals."""
    ref = ("min(sin(4.17*t), 0.6)", "max(1.2*sin(5.11*t), -0.8)")
    same = ("sin(4.17*t) if sin(4.17*t) <= 0.6 else 0.6",
            "1.2*sin(5.11*t) if 1.2*sin(5.11*t) >= -0.8 else -0.8")  # fmt: skip
    scn = PAPER.replace(horizon=0.5, reference=ref)
    res = simulate(scn, preset("pd"))
    np.testing.assert_allclose(res.qd[:, 0], np.minimum(np.sin(4.17 * res.t), 0.6), atol=1e-15)
    np.testing.assert_allclose(
        res.qd[:, 1], np.maximum(1.2 * np.sin(5.11 * res.t), -0.8), atol=1e-15
    )
    other = rollout(PAPER.replace(horizon=0.5, reference=same), preset("pd"))
    assert res.J == other.J and np.isfinite(res.J)
    args = ["simulate", "--preset", "pd", "--horizon", "0.5", "--reference", "; ".join(ref)]
    assert main([*args, "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["J"] == res.J


# --------------------------------------------------------------------------- CSV tables


def _write_csv(path, times, columns, header=None) -> None:
    head = header or ",".join(["t", *(f"q{i + 1}" for i in range(len(columns)))])
    rows = [",".join(repr(float(v)) for v in (x, *(c[k] for c in columns)))
            for k, x in enumerate(times)]  # fmt: skip
    path.write_text(head + "\n" + "\n".join(rows) + "\n", encoding="utf-8")


def _paper_csv(tmp_path, interpolation="quintic", h=0.01, T=1.0):
    t = np.round(np.arange(0.0, T + h / 2, h), 12)
    _write_csv(tmp_path / "traj.csv", t, [np.sin(4.17 * t), 1.2 * np.sin(5.11 * t)])
    cfg = tmp_path / "csv.toml"
    cfg.write_text(f'horizon = {T}\n[reference]\nfile = "traj.csv"\n'
                   f'interpolation = "{interpolation}"\n', encoding="utf-8")  # fmt: skip
    return cfg


def test_a_csv_reference_matches_the_expression_it_was_sampled_from(tmp_path, capsys):
    """The paper's reference sampled every 10 ms over 1 s, quintic: J equals the
    expression's to 1e-9 (NSMC-EGWO and PD), and q_d, q̇_d to the spline's accuracy."""
    cfg = _paper_csv(tmp_path)
    scn = load_scenario(cfg)
    expr = PAPER.replace(horizon=1.0)
    assert all(isinstance(r, TableColumn) for r in scn.reference)
    assert scn.reference[0] == f"table:{scn.reference[0].table.digest[:16]}:q1"
    for g in ("nsmc-egwo", "pd"):
        a, b = rollout(scn, preset(g)), rollout(expr, preset(g))
        assert abs(a.J - b.J) < 1e-9, (g, a.J, b.J)
    res = simulate(scn, preset("pd"))
    np.testing.assert_allclose(res.qd[:, 0], np.sin(4.17 * res.t), atol=2e-9)
    np.testing.assert_allclose(res.dqd[:, 1], 1.2 * 5.11 * np.cos(5.11 * res.t), atol=1e-6)
    assert main(["simulate", "--config", str(cfg), "--preset", "nsmc-egwo", "--json"]) == 0
    J = json.loads(capsys.readouterr().out)["J"]
    assert abs(J - rollout(expr, preset("nsmc-egwo")).J) < 1e-9


def test_a_cubic_table_of_a_cubic_is_the_cubic(tmp_path):
    """Not-a-knot cubic interpolation reproduces a cubic polynomial: the same J as the
    expression, to rounding."""
    t = np.linspace(0.0, 0.5, 11)
    _write_csv(tmp_path / "c.csv", t, [t**3 - t, 0.5 * t**2 + 0.1])
    table = read_table(tmp_path / "c.csv", 2, "cubic")
    tt = np.linspace(0, 0.5, 77)
    np.testing.assert_allclose(table.evaluate(tt, 2)[:, 0], 6 * tt, atol=1e-11)
    scn = PAPER.replace(horizon=0.5, reference=table.columns())
    expr = PAPER.replace(horizon=0.5, reference=("t**3-t", "0.5*t**2+0.1"))
    assert rollout(scn, preset("pd")).J == pytest.approx(rollout(expr, preset("pd")).J, rel=1e-12)


def test_the_compiled_spline_is_scipys(tmp_path):
    t = np.linspace(0.0, 2.0, 15)
    for kind in ("cubic", "quintic"):
        table = Table(t, [np.cos(3 * t), np.exp(-t)], kind, "x.csv")
        ts, qd, dqd, ddqd = reference_functions(table.columns())
        f = ca.Function("f", [ts], [qd, dqd, ddqd])
        probe = np.concatenate([np.linspace(-0.2, 2.2, 301), table.pieces[0]])
        for nu, out in enumerate(f.map(len(probe))(probe)):
            np.testing.assert_allclose(np.array(out, float).T, table.evaluate(probe, nu),
                                       rtol=1e-12, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(table.evaluate(t), np.array(table.q).T, atol=1e-14)


def test_a_recorded_csv_scenario_replays_and_a_changed_file_is_refused(tmp_path, capsys):
    cfg = _paper_csv(tmp_path, "cubic", h=0.02, T=0.4)
    scn = load_scenario(cfg)
    rec = scn.to_dict()["reference"]
    assert rec == {"file": str(tmp_path / "traj.csv"), "sha256": scn.reference[0].table.digest,
                   "interpolation": "cubic"}  # fmt: skip
    again = scenario_from_dict(json.loads(json.dumps(scn.to_dict())))
    assert again.digest() == scn.digest() and again.reference == scn.reference
    assert pickle.loads(pickle.dumps(scn)) == scn  # processes and Dask workers
    assert pickle.loads(pickle.dumps(scn)).reference[1].table.digest == rec["sha256"]
    run = tmp_path / "run.json"
    assert main(["simulate", "--config", str(cfg), "--preset", "pd", "--save-run", str(run)]) == 0
    capsys.readouterr()
    result = {"controller": "pd", "gains": preset("pd").as_dict(), "scenario": scn.to_dict(),
              "scenario_digest": scn.digest()}  # fmt: skip
    (tmp_path / "r.json").write_text(json.dumps(result), encoding="utf-8")
    assert main(["simulate", "--gains-file", str(tmp_path / "r.json"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["J"] == rollout(scn, preset("pd")).J
    (tmp_path / "traj.csv").write_text(
        (tmp_path / "traj.csv").read_text().replace("0.0,0.0,0.0", "0.0,0.001,0.0")
    )
    assert main(["simulate", "--gains-file", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "changed since the scenario was recorded" in err and err.count("\n") == 1


def test_existing_digests_do_not_move():
    """Only a table's scenario records a file: an expression's ``reference`` table is as
    before."""
    assert PAPER.to_dict()["reference"] == {"qd1": "sin(4.17*t)", "qd2": "1.2*sin(5.11*t)"}


@pytest.mark.parametrize(
    "csv,toml,needle",
    [
        ("t,q1\n0,0\n", "", "needs the header t,q1,q2"),
        ("t,q1,q2\n0,0,0\n0.1,0,0\n", "", "cubic interpolation needs at least 4"),
        ("t,q1,q2\n" + "".join(f"{k / 10},0,0\n" for k in range(5)), 'interpolation = "quintic"',
         "quintic interpolation needs at least 6"),
        ("t,q1,q2\n0,0,0\n0.2,0,0\n0.1,0,0\n0.3,0,0\n0.4,0,0\n", "", "increase strictly"),
        ("t,q1,q2\n0,0,0\n0.1,x,0\n", "", "line 3: not a number"),
        ("t,q1,q2\n0,0,0\n0.1,nan,0\n", "", "line 3: values must be finite"),
        ("t,q1,q2\n0,0\n", "", "line 2: 2 values, the header 3"),
        ("t,q1,q2\n" + "".join(f"{k / 10},0,0\n" for k in range(5)), "",
         "covers t in [0, 0.4] s; it must cover [0, 1] s"),
        ("t,q1,q2\n" + "".join(f"{k / 10},0,0\n" for k in range(11)), 'qd1 = "sin(t)"',
         "either file = ... or expressions"),
        ("t,q1,q2\n" + "".join(f"{k / 10},0,0\n" for k in range(11)), 'interpolation = "linear"',
         "reference.interpolation must be one of cubic, quintic"),
    ],
)  # fmt: skip
def test_bad_tables_are_one_line_exit_2(tmp_path, capsys, csv, toml, needle):
    (tmp_path / "traj.csv").write_text(csv, encoding="utf-8")
    cfg = tmp_path / "s.toml"
    cfg.write_text(f'horizon = 1.0\n[reference]\nfile = "traj.csv"\n{toml}\n', encoding="utf-8")
    assert main(["simulate", "--config", str(cfg), "--preset", "pd"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("armsmc: error: ") and err.count("\n") == 1 and needle in err, err


def test_a_table_must_cover_the_horizon_when_it_is_changed(tmp_path):
    cfg = _paper_csv(tmp_path, "cubic", h=0.05, T=0.5)
    scn = load_scenario(cfg)
    with pytest.raises(ArmsmcError, match=r"covers t in \[0, 0.5\] s; it must cover \[0, 1\]"):
        scn.replace(horizon=1.0)
    mixed = (scn.reference[0], "sin(t)")
    with pytest.raises(ArmsmcError, match="no mix of a file and expressions"):
        scn.replace(reference=mixed)
