"""``armsmc derive --arm planar-N``: the committed symbolic/planar-3 files, their JSON
contract (every entry parses with sympify back to the derivation) and the check."""

import json
from pathlib import Path

import sympy as sp

from armsmc.cli import main
from armsmc.models.planar import derive_planar, symbols
from armsmc.text import finite_or_none, num

ROOT = Path(__file__).resolve().parents[1]


def test_committed_planar3_json_is_the_derivation():
    data = json.loads((ROOT / "symbolic" / "planar-3.json").read_text(encoding="utf-8"))
    m, s = derive_planar(3), symbols(3)
    assert set(data["symbols"]) == set(s)
    for key, M in (("B", m.B), ("C", m.C)):
        for i in range(3):
            for j in range(3):
                assert sp.simplify(sp.sympify(data[key][i][j], locals=s) - M[i, j]) == 0
    for key, V in (("G", m.G), ("Cqdot", m.Cqdot)):
        for i in range(3):
            assert sp.simplify(sp.sympify(data[key][i], locals=s) - V[i]) == 0


def test_derive_planar_writes_and_checks(tmp_path, capsys):
    assert main(["derive", "--arm", "planar-2", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["planar-2.json", "planar-2.md"]
    assert main(["derive", "--arm", "planar-2", "--out", str(tmp_path), "--check"]) == 0
    md = tmp_path / "planar-2.md"
    md.write_text(md.read_text(encoding="utf-8") + "edited\n", encoding="utf-8")
    assert main(["derive", "--arm", "planar-2", "--out", str(tmp_path), "--check"]) == 1
    assert "planar-2.md" in capsys.readouterr().err
    assert main(["derive", "--arm", "planar-9", "--out", str(tmp_path)]) == 2


def test_number_format():
    assert num(3.14159) == "3.142" and num(None) == "—" and num(float("nan")) == "—"
    assert num(float("inf")) == "∞" and num(float("-inf"), neg_inf="-∞") == "-∞"
    assert num(1234.5, spec=".3g") == "1.23e+03" and num("x") == "x"
    assert finite_or_none(float("inf")) is None and finite_or_none(2) == 2.0


def test_codegen_arm_writes_that_arms_libraries(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["codegen", "--arm", "planar-2", "--out", str(out), "--json"]) == 0
    names = sorted(p.name for p in out.glob("*.c"))
    assert names and all(n.endswith("_planar2.c") for n in names)
    manifest = json.loads((out / "MANIFEST.json").read_text(encoding="utf-8"))
    assert {lib["file"] for lib in manifest["libraries"]} == set(names)
    capsys.readouterr()
    assert main(["codegen", "--arm", "planar-2", "--out", str(out), "--check"]) == 0
    (out / names[0]).write_text("/* edited */\n", encoding="utf-8")
    assert main(["codegen", "--arm", "planar-2", "--out", str(out), "--check"]) == 1
