"""The tutorial notebook (``examples/tutorial.py``, Jupytext percent format) runs as a script
from a clean folder, writes only where it is told, and prints what it promises."""

from __future__ import annotations

import os
import subprocess
import sys


def _cells(text: str) -> list[tuple[str, list[str]]]:
    cells: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        if line.startswith("# %%"):
            cells.append(("markdown" if "[markdown]" in line else "code", []))
        elif cells:
            cells[-1][1].append(line)
    return cells


def test_tutorial_is_a_percent_format_notebook(repo_root):
    text = (repo_root / "examples" / "tutorial.py").read_text(encoding="utf-8")
    assert "format_name: percent" in text.split("# %%")[0]  # the Jupytext header
    cells = _cells(text)
    kinds = [k for k, _ in cells]
    assert kinds.count("markdown") >= 5 and kinds.count("code") >= 5
    for kind, lines in cells:
        if kind == "markdown":  # Markdown cells are comment lines only
            assert all(ln.startswith("#") or not ln.strip() for ln in lines), lines[:3]


def test_tutorial_runs_as_a_script(repo_root, tmp_path):
    cwd = tmp_path / "cwd"
    out = tmp_path / "out"
    cwd.mkdir()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(repo_root / "src"), *filter(None, [env.get("PYTHONPATH")])]
    )
    env["MPLBACKEND"] = "Agg"
    env["ARMSMC_TUTORIAL_OUT"] = str(out)
    proc = subprocess.run(
        [sys.executable, str(repo_root / "examples" / "tutorial.py")],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = proc.stdout
    assert "Cqdot2  DIFFERS" in text  # the derivation finds Appendix A's wrong term
    assert "pass — surface not reached within T = 2 s" in text  # the audit's verdict line
    assert "eq. 22 as printed: fail" in text
    assert "stiff" in text and "CVODES J = " in text
    for name in ("tutorial.png", "table1.png", "table1.csv", "symbolic/arm2dof.json"):
        assert (out / name).is_file(), name
    assert list((out / "audit").glob("*.md"))
    assert list(cwd.iterdir()) == []  # nothing written into the working folder
