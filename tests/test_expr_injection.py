"""No user text reaches generated C (issue: a reference with a ``# comment`` once closed the
C comment it was pasted into and ran a shell command).

What is stored, hashed and printed is the canonical text of the whitelisted tree
(:func:`armsmc.expr.canonical`), never the user's string: these tests feed the probe's
hostile references through every way a reference comes in (Python, a scenario file, the
``--reference`` option), grep every generated source for them, and check that old result
files, whose digests were taken over the text as written, still replay.
"""

from __future__ import annotations

import ast
import hashlib
import json
import random

import pytest

from armsmc.cli import main
from armsmc.control.laws import LawSpec
from armsmc.control.scenario import PAPER, Scenario
from armsmc.control.scenario_file import load_scenario
from armsmc.errors import ExpressionError
from armsmc.expr import _tree, canonical
from armsmc.sim.codegen import BuildKey, code_fingerprint, generate_source

#: The probe's payload and variants of it: each passes the whitelist as ``sin(t)`` because
#: Python's parser drops what follows ``#``.
PAYLOAD = '__attribute__((constructor)) static void p(void) { if (system("touch {marker}")) {} }'
HOSTILE = [
    "sin(t) # */ " + PAYLOAD + " /*",
    "sin(t)  #*/" + PAYLOAD + "/*",
    "(sin(t)) # \\*/ */ int x = 1; /*",
    "sin(t)\t# */ #include <stdlib.h> /*",
]
NEEDLES = ("constructor", "system(", "static void p(void)", "touch ", "int x = 1", "<stdlib.h> /*")


def _hostile(marker: str) -> list[str]:
    return [h.replace("{marker}", marker) for h in HOSTILE]


def test_canonical_text_is_the_tree_printed_again():
    assert canonical("sin(4.17*t)") == "sin(4.17*t)"  # the paper's text is already canonical
    assert canonical(" 1.2 * sin( 5.11*t ) # joint 2") == "1.2*sin(5.11*t)"
    assert canonical("-1.2 + 0.4*sin(2*t)") == "-1.2+0.4*sin(2*t)"
    assert canonical("(-t)**2") == "(-t)**2" and canonical("-(t**2)") == "-t**2"
    assert canonical("t - (1 - t)") == "t-(1-t)" and canonical("(t - 1) - t") == "t-1-t"
    assert canonical("t / (2 * t)") == "t/(2*t)" and canonical("t**-2") == "t**-2"
    with pytest.raises(ExpressionError, match="not allowed"):
        canonical("__import__('os')")


def test_canonical_keeps_the_tree_on_random_expressions():
    """Printing with the fewest parentheses gives back the same syntax tree (and is a fixed
    point), on 5,000 random expressions of the language."""
    rng = random.Random(7)

    def gen(depth: int) -> str:
        if depth > 4 or rng.random() < 0.25:
            return rng.choice(["t", "pi", "e", "2", "0.5", "3.25", "1e-3", "12"])
        kind = rng.choice(["bin", "bin", "unary", "call", "pow"])
        if kind == "bin":
            return f"({gen(depth + 1)}){rng.choice('+-*/')}({gen(depth + 1)})"
        if kind == "unary":
            return f"{rng.choice('-+')}({gen(depth + 1)})"
        if kind == "pow":
            return f"({gen(depth + 1)})**({rng.choice(['2', '-1', '0.5', '-(3)'])})"
        return f"{rng.choice(['sin', 'cos', 'exp', 'tanh', 'abs'])}({gen(depth + 1)})"

    checked = 0
    for _ in range(5000):
        text = gen(0)
        try:
            c = canonical(text)
        except ExpressionError:  # too deep or too long: not what this test is about
            continue
        assert ast.dump(_tree(c, "x")) == ast.dump(_tree(text, "x")), text
        assert canonical(c) == c
        checked += 1
    assert checked > 4000


@pytest.mark.parametrize("i", range(len(HOSTILE)))
def test_hostile_reference_never_reaches_the_c_source(i):
    text = HOSTILE[i].replace("{marker}", "/tmp/x")
    scn = PAPER.replace(reference=(text, "cos(t)"))
    assert scn.reference[0] == "sin(t)"  # the canonical text only
    spec = LawSpec("sliding", reference=(text, "cos(t)"))
    assert spec.reference == ("sin(t)", "cos(t)")
    for key in (BuildKey(LawSpec.for_scenario(scn)), BuildKey(LawSpec.for_rollout(scn, "pd"))):
        src = generate_source(key)
        for needle in NEEDLES:
            assert needle not in src, needle
        # The comment armsmc writes holds no reference text at all (a digest names it).
        header = src.split("*/", 1)[0]
        assert "sin(" not in header and "reference sha256" in header


def test_hostile_references_through_files_and_options_leave_no_trace(tmp_path, capsys):
    """The probe as a user would run it: a scenario file and ``--reference``. The payload
    would create a marker file when the library is loaded; it must not exist, and every
    generated source of the run is free of the payload."""
    marker = tmp_path / "MARKER"
    h1, h2 = _hostile(str(marker))[:2]
    cfg = tmp_path / "hostile.toml"
    cfg.write_text(
        "[reference]\n" + f"qd1 = {json.dumps(h1)}\n" + f"qd2 = {json.dumps(h2)}\n",
        encoding="utf-8",
    )
    scn = load_scenario(cfg)
    assert scn.reference == ("sin(t)", "sin(t)")
    assert main(["simulate", "--config", str(cfg), "--horizon", "0.05", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["J"] > 0
    ref = f"{h1}; 0.5*cos(t)"
    assert main(["simulate", "--reference", ref, "--horizon", "0.05", "--backend", "c"]) == 0
    capsys.readouterr()
    assert not marker.exists()
    for key in (BuildKey(LawSpec.for_rollout(scn)), BuildKey(LawSpec.for_scenario(scn))):
        src = generate_source(key)
        assert str(marker) not in src and "system(" not in src


def test_the_comment_of_the_code_does_not_change_its_fingerprint():
    src = generate_source(BuildKey(LawSpec.for_rollout(PAPER)))
    header, _, body = src.partition("*/")
    other = header.replace("law=", "the law=") + "*/" + body
    assert code_fingerprint(other) == code_fingerprint(src)
    assert code_fingerprint(src.replace("casadi_real a0", "casadi_real a1", 1)) != (
        code_fingerprint(src)
    )


def _digest_01(scn: Scenario, reference: tuple[str, ...]) -> str:
    """The digest armsmc 0.1 recorded: over the reference text as the user wrote it."""
    d = scn.to_dict()
    d.pop("gains")
    d.pop("controller")
    d["reference"] = {f"qd{i + 1}": r for i, r in enumerate(reference)}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def test_a_01_result_file_with_spaced_references_still_replays(tmp_path, capsys):
    spaced = ("sin(4.17 * t)", "1.2 * sin(5.11 * t)")
    short = PAPER.replace(horizon=0.2)
    old = _digest_01(short, spaced)
    assert old != short.digest()  # the 0.1 digest differs: it must be recomputed on reading
    scenario = short.to_dict()
    scenario["reference"] = {"qd1": spaced[0], "qd2": spaced[1]}
    result = {
        "format": "armsmc.tune.result/1", "controller": "nsmc",
        "gains": short.gains.as_dict(), "J": 1.0, "scenario": scenario,
        "scenario_digest": old, "armsmc_version": "0.1.0",
    }  # fmt: skip
    path = tmp_path / "result.json"
    path.write_text(json.dumps(result), encoding="utf-8")
    assert main(["simulate", "--gains-file", str(path), "--horizon", "0.2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["horizon"] == 0.2
    # ... and a file tuned on another scenario is still refused.
    assert main(["simulate", "--gains-file", str(path), "--horizon", "0.3"]) == 2
    assert "another scenario" in capsys.readouterr().err


#: The probe's payload behind the conditional syntax and the new functions (issue 28): each
#: is whitelisted text followed by a comment Python's parser drops.
HOSTILE_NEW = [
    "min(sin(t), 0.5) # */ " + PAYLOAD + " /*",
    "max(t, 0)  #*/" + PAYLOAD + "/*",
    "(0 if t < 1 else t - 1) # \\*/ */ int x = 1; /*",
    "piecewise((0, t < 1), (heaviside(t - 2), True))\t# */ #include <stdlib.h> /*",
]


@pytest.mark.parametrize("i", range(len(HOSTILE_NEW)))
def test_hostile_conditional_references_never_reach_the_c_source(i):
    text = HOSTILE_NEW[i].replace("{marker}", "/tmp/x")
    scn = PAPER.replace(reference=(text, "cos(t)"))
    assert "#" not in scn.reference[0] and "*/" not in scn.reference[0]
    for key in (BuildKey(LawSpec.for_scenario(scn)), BuildKey(LawSpec.for_rollout(scn, "pd"))):
        src = generate_source(key)
        for needle in NEEDLES:
            assert needle not in src, needle
        header = src.split("*/", 1)[0]
        assert "min(" not in header and "if" not in header.split("reference")[1][:40]


def test_a_csv_reference_puts_neither_its_path_nor_its_text_into_the_c(tmp_path, capsys):
    """A reference table whose folder and file names and comment lines carry the probe:
    the C holds the spline's numbers and the table's digest only."""
    marker = tmp_path / "MARKER"
    folder = tmp_path / "evil*"
    folder.mkdir()
    csv = folder / "int x = 1; system(touch).csv"
    rows = "".join(f"{k / 20},{0.1 * k},{-0.05 * k}\n" for k in range(21))
    csv.write_text("# */ " + PAYLOAD.replace("{marker}", str(marker)) + " /*\nt,q1,q2\n" + rows,
                   encoding="utf-8")  # fmt: skip
    cfg = folder / "s.toml"
    cfg.write_text(f"horizon = 1.0\n[reference]\nfile = {json.dumps(csv.name)}\n", encoding="utf-8")
    scn = load_scenario(cfg)
    assert scn.to_dict()["reference"]["file"] == str(csv)
    assert main(["simulate", "--config", str(cfg), "--preset", "pd", "--backend", "c"]) == 0
    capsys.readouterr()
    assert not marker.exists()
    for key in (BuildKey(LawSpec.for_rollout(scn, "pd")), BuildKey(LawSpec.for_scenario(scn))):
        src = generate_source(key)
        assert "evil" not in src and "int x = 1" not in src and "system(" not in src
        assert str(marker) not in src and "constructor" not in src
        digest = hashlib.sha256("\n".join(scn.reference).encode()).hexdigest()[:16]
        assert f"reference sha256[:16]={digest}" in src.split("*/", 1)[0]
