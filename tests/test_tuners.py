"""``armsmc campaign --tuners``: a tuner comparison at equal budget, its files and --check."""

from __future__ import annotations

import json

from armsmc.cli.main import main


def test_small_comparison_runs_checks_and_notices_tampering(tmp_path, capsys):
    args = ["campaign", "--tuners", "gwo,egwo-polish,random", "--runs", "2", "--wolves", "5",
            "--iterations", "3", "--horizon", "0.3", "--name", "t", "--out-dir", str(tmp_path),
            "--workers", "1", "--quiet"]  # fmt: skip
    assert main(args) == 0
    folder = tmp_path / "t"
    runs = [json.loads(line) for line in (folder / "runs.jsonl").read_text().splitlines()]
    assert len(runs) == 6
    for r in runs:  # the same budget of rollout equivalents for every tuner
        assert r["rollout_equivalents"] <= 5 * 4
        assert r["nfev_history"] == sorted(r["nfev_history"])
    summary = json.loads((folder / "summary.json").read_text())
    stats = summary["results"]["stats"]
    best = min(r["J"] for r in runs)
    assert stats["best"] == best
    for t in ("gwo", "egwo-polish", "random"):
        d = stats["tuners"][t]
        mine = [r["J"] for r in runs if r["tuner"] == t]
        assert d["successes"] == sum(j <= best * 1.001 for j in mine)
    assert "Friedman" in (folder / "README.md").read_text()
    check = ["campaign", "--check", "--name", "t", "--out-dir", str(tmp_path)]
    assert main(check) == 0
    assert main(args) == 0  # a rerun skips the finished runs and is still fresh
    assert len((folder / "runs.jsonl").read_text().splitlines()) == 6
    assert main(check) == 0
    readme = (folder / "README.md").read_bytes()
    (folder / "README.md").write_bytes(b"\xff\n")  # not UTF-8: stale, not a traceback
    capsys.readouterr()
    assert main(check) == 1
    assert "README.md" in capsys.readouterr().err
    (folder / "README.md").write_bytes(readme)
    lines = (folder / "runs.jsonl").read_text().splitlines()
    rec = json.loads(lines[0])
    rec["J"] = rec["J"] * 0.5  # a tampered result
    (folder / "runs.jsonl").write_text("\n".join([json.dumps(rec), *lines[1:]]) + "\n")
    capsys.readouterr()
    assert main(check) == 1
    assert "summary.json does not match" in capsys.readouterr().err


def test_unknown_tuner_is_one_line(tmp_path, capsys):
    rc = main(["campaign", "--tuners", "gwo,pso", "--runs", "1", "--out-dir", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "pso" in err and len(err.strip().splitlines()) == 1
