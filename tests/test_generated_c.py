"""The generated C: compiler warnings, sanitizers, and the compiled-library cache."""

from __future__ import annotations

import multiprocessing as mp
import os
import re
import subprocess
from pathlib import Path

import pytest

from armsmc.control.laws import LawSpec
from armsmc.control.scenario import PAPER, preset
from armsmc.sim import build, codegen
from armsmc.sim.codegen import BuildKey, compile_library, generate_source, library_path
from armsmc.sim.simulate import rollout

DATA = Path(__file__).parent / "data"
N_SMALL = 300

#: Warnings that CasADi's fixed function signature produces and that we accept: every
#: generated function takes (arg, res, iw, w, mem) whether it uses them or not.
ACCEPTED = re.compile(r"unused parameter ‘(arg|res|iw|w|mem)’ \[-Wunused-parameter\]")


def _cc():
    cc = codegen.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    return cc


@pytest.fixture(scope="module")
def small_source():
    key = BuildKey(LawSpec.for_scenario(PAPER, "nsmc"))
    return generate_source(key)


def test_generated_code_compiles_without_unexplained_warnings(small_source, tmp_path):
    cc = _cc()
    src = tmp_path / "lib.c"
    src.write_text(small_source)
    res = subprocess.run(
        [cc, "-Wall", "-Wextra", "-O2", "-fPIC", "-shared", "-pthread", str(src), "-o",
         str(tmp_path / "lib.so"), "-lm"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if "warning:" in ln]
    unexplained = [w for w in warnings if not ACCEPTED.search(w)]
    assert unexplained == []


def _sanitizers_work(cc: str, tmp: Path) -> bool:
    probe = tmp / "probe.c"
    probe.write_text("int main(void){return 0;}\n")
    exe = tmp / "probe"
    r = subprocess.run([cc, "-fsanitize=address,undefined", str(probe), "-o", str(exe)],
                       capture_output=True)  # fmt: skip
    return r.returncode == 0 and subprocess.run([str(exe)], capture_output=True).returncode == 0


def _sanitizers_required() -> bool:
    """``ARMSMC_REQUIRE_SANITIZERS=1`` (set by ``.ci/run``) turns the skip into a failure."""
    return os.environ.get("ARMSMC_REQUIRE_SANITIZERS", "") not in ("", "0")


def test_rollout_runs_clean_under_asan_and_ubsan(small_source, tmp_path):
    cc = _cc()
    if not _sanitizers_work(cc, tmp_path):
        if _sanitizers_required():
            pytest.fail("ARMSMC_REQUIRE_SANITIZERS is set but the ASan/UBSan runtime is missing")
        pytest.skip("AddressSanitizer/UBSan runtime not installed")
    src = tmp_path / "lib.c"
    src.write_text(small_source)
    exe = tmp_path / "driver"
    build = subprocess.run(
        [cc, "-g", "-O1", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
         "-fno-sanitize-recover=all", "-pthread", str(DATA / "sanitize_driver.c"), str(src),
         "-o", str(exe), "-lm"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    run = subprocess.run(
        [str(exe), str(N_SMALL), "4"],
        capture_output=True,
        text=True,
        env={"ASAN_OPTIONS": "detect_leaks=1", "PATH": "/usr/bin:/bin"},
    )
    assert run.returncode == 0, run.stderr
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    J, Jb0, _ = (float(v) for v in run.stdout.split())
    expect = rollout(PAPER.replace(horizon=N_SMALL * PAPER.dt), preset("nsmc-egwo")).J
    assert J == pytest.approx(expect, rel=1e-12)
    assert Jb0 == pytest.approx(expect, rel=1e-12)


def test_corrupted_cached_library_is_detected_and_rebuilt(small_source, tmp_path, monkeypatch):
    _cc()
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "cache"))
    lib = compile_library(small_source)
    good = lib.read_bytes()
    lib.write_bytes(good[: len(good) // 2])  # truncated
    again = compile_library(small_source)
    assert again == lib and again.read_bytes() == good
    data = bytearray(good)
    data[len(data) // 3] ^= 0xFF  # one flipped byte
    lib.write_bytes(bytes(data))
    assert compile_library(small_source).read_bytes() == good
    lib.with_suffix(".sha256").unlink()  # sidecar lost
    assert compile_library(small_source).read_bytes() == good


def test_cache_name_depends_on_source_and_flags(small_source):
    cc = _cc()
    a = library_path(small_source, cc)
    assert library_path(small_source + "\n", cc) != a
    assert library_path(small_source, cc, ("-O2", "-fPIC", "-shared")) != a


def _build(args):
    source, cache = args
    import os

    os.environ["ARMSMC_CACHE"] = cache
    from armsmc.sim.codegen import compile_library as build

    return str(build(source))


def test_two_processes_building_the_same_library_both_succeed(small_source, tmp_path):
    _cc()
    cache = str(tmp_path / "cache")
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        paths = pool.map(_build, [(small_source, cache)] * 4)
    assert len(set(paths)) == 1
    lib = Path(paths[0])
    assert codegen._valid(lib)
    leftovers = [p for p in lib.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_no_compiler_falls_back_to_vm_with_one_warning(monkeypatch):
    monkeypatch.setattr(build, "compiler", lambda: None)
    monkeypatch.setattr(codegen, "_WARNED", False)
    monkeypatch.setattr(codegen, "_LIBS", {})
    scn = PAPER.replace(horizon=0.05)
    with pytest.warns(RuntimeWarning, match="virtual machine"):
        r = rollout(scn, preset("pd"))
    assert r.J > 0
    monkeypatch.setattr(codegen, "_LIBS", {})
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rollout(scn.replace(horizon=0.06), preset("pd"))  # no second warning
    with pytest.raises(codegen.BuildError):
        codegen.load(BuildKey(LawSpec.for_scenario(scn, "pd")), "c")
