"""What a first-time user does: the Quickstart in a clean clone, missing extras, scenario
flags on the command line, replaying any result file that holds gains, strict options."""

from __future__ import annotations

import sys

from armsmc.cli import main


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- the dask extra


def test_campaign_dask_without_extra_is_one_line_and_creates_nothing(tmp_path, capsys, monkeypatch):
    # Simulate an installation without the dask extra: importing it fails.
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setitem(sys.modules, "dask", None)
    code, out, err = _run(
        ["campaign", "--executor", "dask", "--runs", "1", "--iterations", "1", "--wolves", "3",
         "--mc", "0", "--horizon", "0.1", "--out-dir", str(tmp_path / "camp"), "--name", "x"],
        capsys,
    )  # fmt: skip
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "pip install" in lines[0] and ".[dask]" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "camp").exists()
