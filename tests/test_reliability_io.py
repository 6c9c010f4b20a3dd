"""Outputs and results files under hostile conditions (issue 12, items 1, 2 and 8).

Device nodes, FIFOs and symbolic links at output paths are never replaced or followed into
something else; standard output is streamed; write errors name the file; temporaries of
killed processes are cleaned up; a huge user value is never echoed whole; duplicate
results records are noticed; two ``armsmc tune`` on one checkpoint do not both run.
Device nodes are made in a temporary folder (``mknod`` of /dev/null's numbers, as root);
no real device is touched.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armsmc import io as aio
from armsmc.cli.campaign import spec_from_args
from armsmc.cli.main import build_parser, main
from armsmc.errors import ArmsmcError, OutputError, shorten
from armsmc.experiments.campaign import check_campaign, run_campaign
from armsmc.io import atomic_write_bytes, atomic_write_text, output_problem
from armsmc.tuning.tune import default_checkpoint, read_checkpoint

_ARMSMC = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; sys.exit(main())"]
SIM = ["simulate", "--preset", "pd", "--horizon", "0.01"]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _chardev(path: Path) -> Path:
    """A character device with /dev/null's numbers (harmless), made in a temporary folder."""
    try:
        os.mknod(path, 0o600 | stat.S_IFCHR, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("mknod needs root")
    return path


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# --------------------------------------------------------------------------- item 1


@pytest.mark.parametrize("kind", ["fifo", "chardev", "link-to-chardev"])
@pytest.mark.parametrize(
    "args",
    [
        [*SIM, "--out", "{p}"],
        [*SIM, "--plot", "{p}"],
        ["tune", "--horizon", "0.1", "--out", "{p}"],
        ["tune", "--horizon", "0.1", "--checkpoint", "{p}"],
    ],
)
def test_non_regular_outputs_are_refused_before_any_work(tmp_path, capsys, kind, args):
    if kind == "fifo":
        p = _fifo(tmp_path / "p")
    else:
        p = _chardev(tmp_path / "d")
        if kind == "link-to-chardev":
            (tmp_path / "link").symlink_to(p)
            p = tmp_path / "link"
    t0 = time.perf_counter()
    assert main([a.format(p=p) for a in args]) == 2
    assert time.perf_counter() - t0 < 5.0
    line = _one_line(capsys)
    assert str(p) in line and "not a regular file" in line, line
    real = os.stat(p).st_mode
    assert stat.S_ISFIFO(real) if kind == "fifo" else stat.S_ISCHR(real)
    assert kind != "link-to-chardev" or p.is_symlink()


def test_tune_refuses_a_fifo_where_its_plot_or_checkpoint_would_go(tmp_path, capsys):
    out = tmp_path / "r.json"
    for beside in (out.with_suffix(".png"), default_checkpoint(out)):
        _fifo(beside)
        t0 = time.perf_counter()
        assert main(["tune", "--horizon", "0.1", "--out", str(out)]) == 2
        assert time.perf_counter() - t0 < 5.0
        assert str(beside) in _one_line(capsys)
        assert stat.S_ISFIFO(os.stat(beside).st_mode)
        beside.unlink()
    assert not out.exists()


def test_atomic_write_never_replaces_a_non_regular_file(tmp_path):
    fifo, dev = _fifo(tmp_path / "p"), _chardev(tmp_path / "d")
    for p in (fifo, dev, tmp_path):
        with pytest.raises(OutputError, match="not a regular file|a folder") as info:
            atomic_write_bytes(p, b"x")
        assert isinstance(info.value, OSError) and isinstance(info.value, ArmsmcError)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and stat.S_ISCHR(os.stat(dev).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "p"]  # no temporary left
    # A link is followed: its target (a regular file) is replaced, the link is kept.
    target, link = tmp_path / "target.txt", tmp_path / "link.txt"
    target.write_text("old\n")
    link.symlink_to(target)
    atomic_write_text(link, "new\n")
    assert link.is_symlink() and target.read_text() == "new\n"
    (tmp_path / "to-dev").symlink_to(dev)
    with pytest.raises(OutputError, match="a link to"):
        atomic_write_text(tmp_path / "to-dev", "x")
    assert (tmp_path / "to-dev").is_symlink() and stat.S_ISCHR(os.stat(dev).st_mode)


def test_dash_and_dev_stdout_stream_the_csv(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    link = os.readlink("/dev/stdout")
    ref = tmp_path / "ref.csv"
    assert main([*SIM, "--out", str(ref)]) == 0
    capsys.readouterr()
    for name in ("-", "/dev/stdout"):  # "-" first: the code before the fix fails there
        assert main([*SIM, "--out", name]) == 0
        assert capsys.readouterr().out == ref.read_text()
    # stdout a regular file, which /dev/stdout then resolves to: still written as a stream
    f = tmp_path / "redirected.csv"
    with open(f, "wb") as fh:
        run = subprocess.run([*_ARMSMC, *SIM, "--out", "/dev/stdout"], stdout=fh, timeout=300)
    assert run.returncode == 0 and f.read_bytes() == ref.read_bytes()
    assert os.path.islink("/dev/stdout") and os.readlink("/dev/stdout") == link
    assert sorted(p.name for p in tmp_path.iterdir()) == ["redirected.csv", "ref.csv"]


def test_stdout_is_refused_where_it_cannot_be_streamed(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args in ([*SIM, "--out", "-", "--json"], [*SIM, "--plot", "-"],
                 [*SIM, "--plot", "/dev/stdout"], ["tune", "--out", "-"]):  # fmt: skip
        assert main(args) == 2, args
        assert "standard output" in _one_line(capsys)
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------- item 8


def test_existing_file_in_an_unwritable_folder_is_refused(tmp_path, capsys, monkeypatch):
    """The atomic rename needs the folder: as root every folder is writable, so the answer
    of os.access for the folder is replaced."""
    f = tmp_path / "sub" / "traj.csv"
    f.parent.mkdir()
    f.write_text("keep me\n")
    real_access, folder = os.access, os.path.realpath(f.parent)
    monkeypatch.setattr(
        aio.os, "access", lambda p, mode: os.path.realpath(p) != folder and real_access(p, mode)
    )
    problem = output_problem(f, folder=False)
    assert problem and str(f.parent) in problem and "not writable" in problem
    assert main([*SIM, "--out", str(f)]) == 2
    assert str(f.parent) in _one_line(capsys)
    assert f.read_text() == "keep me\n"


def test_disk_full_names_the_file(tmp_path, capsys, monkeypatch):
    f = tmp_path / "traj.csv"
    f.write_text("old\n")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    assert main(SIM) == 0  # the compiled code is in the cache (its sidecar is written then)
    capsys.readouterr()
    monkeypatch.setattr(aio.os, "fsync", full)
    with pytest.raises(OutputError) as info:
        atomic_write_text(f, "new\n")
    assert str(f) in str(info.value) and "No space left" in str(info.value)
    assert info.value.errno == errno.ENOSPC
    assert main([*SIM, "--out", str(f)]) == 2
    line = _one_line(capsys)
    assert str(f) in line and "No space left" in line, line
    assert f.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["traj.csv"]


def test_temporaries_of_dead_processes_are_removed_at_the_next_write(tmp_path):
    dead, alive = _dead_pid(), os.getppid()
    names = {
        f".ck.json.{dead}.0123abcd.tmp": False,  # ours, of a dead process: removed
        f".ck.json.{dead}.tmp": False,
        f".ck.json.{alive}.0123abcd.tmp": True,  # its process is alive
        f".other.json.{dead}.0123abcd.tmp": True,  # another target
        f".ck.json.{dead}.notours.tmp": True,  # not armsmc's pattern
        f"ck.json.{dead}.0123abcd.tmp": True,
    }
    for n in names:
        (tmp_path / n).write_text("partial")
    os.mkdir(tmp_path / f".ck.json.{dead}.89abcdef.tmp")  # not a regular file: kept
    atomic_write_text(tmp_path / "ck.json", "{}\n")
    left = {p.name for p in tmp_path.iterdir()}
    assert left == {n for n, keep in names.items() if keep} | {
        "ck.json",
        f".ck.json.{dead}.89abcdef.tmp",
    }


def test_killed_tune_leaves_no_temporary_after_the_next_checkpoint(tmp_path):
    """A checkpoint temporary of a ``kill -9``-ed tune is gone after the resumed run."""
    out = tmp_path / "r.json"
    ck = default_checkpoint(out)
    args = ["tune", "--horizon", "0.1", "--wolves", "4", "--iterations", "3", "--seed", "1",
            "--executor", "serial", "--quiet", "--out", str(out),
            "--checkpoint", str(ck)]  # fmt: skip
    assert main(args) == 0
    stale = tmp_path / f".{ck.name}.{_dead_pid()}.deadbeef.tmp"  # as kill -9 leaves it
    stale.write_text('{"format": "half')
    assert main(args) == 0  # a new run over the finished one: its first checkpoint
    assert not stale.exists()
    assert {p.name for p in tmp_path.iterdir()} == {"r.json", "r.png", ck.name}


@pytest.mark.parametrize(
    "args",
    [
        ["tune", "--bounds", "kp1=1:" + ":".join(["2"] * 3_000_000)],
        ["tune", "--bounds", "x" * 3_000_000],
        ["tune", "--bounds", "kp1=1:" + "x" * 3_000_000],
        ["tune", "--emphasis", "1," * 3_000_000],
        ["tune", "--optimizer", "x" * 3_000_000],
        ["campaign", "--bounds", "kp1=1:" + ":".join(["2"] * 3_000_000)],
        [*SIM, "--gains", "kp=" + "x" * 3_000_000],
        [*SIM, "--gains", "x" * 3_000_000 + "=1"],
        [*SIM, "--gains", "x" * 3_000_000],
        [*SIM, "--controller", "x" * 3_000_000],
        [*SIM, "--dt", "x" * 3_000_000],
    ],
    ids=lambda a: " ".join(x[:12] for x in a[:4]),
)
def test_huge_values_are_not_echoed_whole(args, capsys):
    t0 = time.perf_counter()
    assert main(args) == 2
    assert time.perf_counter() - t0 < 10.0
    line = _one_line(capsys)
    assert len(line) < 700 and "characters)" in line, line[:300]


def test_shorten():
    assert shorten("abc") == "'abc'"
    assert shorten("abc", quote=False) == "abc"
    assert shorten(list(range(3))) == "[0, 1, 2]"
    s = shorten("y" * 10_000, limit=50)
    assert s.startswith("'yyy") and s.endswith("... (10000 characters)") and len(s) < 80


# --------------------------------------------------------------------------- campaign

CAMPAIGN = ["campaign", "--horizon", "0.1", "--runs", "1", "--wolves", "3", "--iterations", "1",
            "--mc", "1", "--workers", "1", "--quiet", "--name", "c"]  # fmt: skip


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A finished tiny campaign (two runs, one Monte Carlo case each)."""
    out = tmp_path_factory.mktemp("campaign")
    args = build_parser().parse_args([*CAMPAIGN, "--out-dir", str(out)])
    run_campaign(spec_from_args(args), out, executor="inline")  # in this process: quicker
    return out / "c"


def _copy(done: Path, tmp_path: Path) -> Path:
    shutil.copytree(done, tmp_path / "c")
    return tmp_path / "c"


@pytest.mark.parametrize("name", ["runs.jsonl", "robustness.jsonl", "campaign.json",
                                  "summary.json"])  # fmt: skip
def test_symlinked_results_files_are_refused_and_their_target_untouched(
    done, tmp_path, capsys, name
):
    folder = _copy(done, tmp_path)
    target = tmp_path / f"elsewhere-{name}"
    data = (folder / name).read_bytes()
    if name.endswith(".jsonl"):
        data += b'{"format": "armsmc.campaign'  # a torn last line, which would be "repaired"
    target.write_bytes(data)
    (folder / name).unlink()
    (folder / name).symlink_to(target)
    for args in (CAMPAIGN, ["campaign", "--check", "--name", "c"]):
        assert main([*args, "--out-dir", str(tmp_path)]) == 2
        line = _one_line(capsys)
        assert str(folder / name) in line and "symbolic link" in line, line
        assert target.read_bytes() == data and (folder / name).is_symlink()


def test_a_device_as_runs_file_is_refused(done, tmp_path, capsys):
    folder = _copy(done, tmp_path)
    (folder / "runs.jsonl").unlink()
    _chardev(folder / "runs.jsonl")
    assert main([*CAMPAIGN, "--out-dir", str(tmp_path)]) == 2
    assert "not a regular file" in _one_line(capsys)
    assert stat.S_ISCHR(os.stat(folder / "runs.jsonl").st_mode)


def test_duplicate_and_conflicting_records_are_noticed(done, tmp_path, capsys):
    folder = _copy(done, tmp_path)
    assert check_campaign(folder) == []
    runs = folder / "runs.jsonl"
    good = runs.read_text()
    first = json.loads(good.splitlines()[0])
    # The same run twice, with the same results (another wall time): tolerated, but stale.
    again = {**first, "wall_time": first["wall_time"] + 1.0}
    runs.write_text(good + json.dumps(again) + "\n")
    stale = check_campaign(folder)
    assert len(stale) == 1 and "2 times (the same results)" in stale[0], stale
    assert main([*CAMPAIGN[:-3], "--name", "c", "--out-dir", str(tmp_path)]) == 0
    assert "2 times" in capsys.readouterr().err
    # The same run with another J: an error for the campaign, stale for --check.
    runs.write_text(good + json.dumps({**first, "J": first["J"] * 2}) + "\n")
    assert any("different results" in s for s in check_campaign(folder))
    assert main(["campaign", "--check", "--name", "c", "--out-dir", str(tmp_path)]) == 1
    capsys.readouterr()
    before = runs.read_bytes()
    assert main([*CAMPAIGN, "--out-dir", str(tmp_path)]) == 2
    assert "different results" in _one_line(capsys)
    assert runs.read_bytes() == before


# --------------------------------------------------------------------------- tune lock


def test_a_second_tune_on_one_checkpoint_is_refused(tmp_path, capsys):
    out = tmp_path / "r.json"
    ck = default_checkpoint(out)
    args = ["tune", "--horizon", "0.2", "--wolves", "10", "--iterations", "400", "--seed", "3",
            "--executor", "serial", "--quiet", "--out", str(out)]  # fmt: skip
    first = subprocess.Popen([*_ARMSMC, *args], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not ck.exists():
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        assert main([*args, "--resume"]) == 2  # this process is the second one
        assert "in use by another 'armsmc tune'" in _one_line(capsys)
        assert first.poll() is None  # the first one runs on
    finally:
        first.kill()
        first.wait()
        first.stderr.close()
    # The lock died with its process (kill -9): a resumed run goes on from the checkpoint.
    nit = read_checkpoint(ck)["solver"]["nit"]
    assert nit < 400 and not out.exists()
    third = subprocess.Popen([*_ARMSMC, *args, "--resume"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while read_checkpoint(ck)["solver"]["nit"] <= nit:
            assert third.poll() is None, third.stderr.read()
            assert time.monotonic() < deadline
            time.sleep(0.01)
    finally:
        third.kill()
        third.wait()
        third.stderr.close()
