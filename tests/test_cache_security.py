"""The cache is private: folders 0700 and checked before use, nothing in it evaluated.

We run as root in CI containers, so "another user" is simulated with ``os.chown`` to an
unused uid, and "not writable" by dropping the capabilities that let root write anywhere.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from armsmc.cli.main import main
from armsmc.control.laws import LawSpec
from armsmc.control.scenario import PAPER
from armsmc.errors import BuildError, CacheError
from armsmc.models import paper as model
from armsmc.sim import codegen

ROOT = Path(__file__).resolve().parents[1]
OTHER_UID = 12345
TINY = "int armsmc_tiny(void) { return 1; }\n"
CLI = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; sys.exit(main())"]
SIMULATE = ["simulate", "--preset", "pd", "--horizon", "0.1", "--json"]


def _cc():
    cc = codegen.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    return cc


def _env(cache: Path) -> dict:
    env = dict(os.environ, ARMSMC_CACHE=str(cache), MPLBACKEND="Agg")
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _run(args, cache: Path, prefix=()):
    return subprocess.run(
        [*prefix, *CLI, *args], capture_output=True, text=True, env=_env(cache), timeout=600
    )


def _mode(p: Path) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def _model_cache_file(cache: Path) -> Path:
    key = hashlib.sha256(Path(model.__file__).read_bytes() + sp.__version__.encode())
    return cache / f"model-{key.hexdigest()[:24]}.json"


@pytest.fixture
def fresh_derive():
    model.derive.cache_clear()
    yield
    model.derive.cache_clear()


@pytest.fixture(scope="module")
def derived():
    """What SymPy derives (once per module: it takes seconds)."""
    return model.derive_uncached()


@pytest.fixture
def rederive(derived, monkeypatch, fresh_derive):
    """Count the derivations :func:`model.derive` starts (each returns ``derived``)."""
    calls = []

    def fake():
        calls.append(1)
        return derived

    monkeypatch.setattr(model, "derive_uncached", fake)
    return calls


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory):
    """A cache folder in which `armsmc simulate` (the SIMULATE command) has run once."""
    _cc()
    cache = tmp_path_factory.mktemp("warm") / "cache"
    seed = _model_cache_file(Path(os.environ.get("ARMSMC_CACHE", "/nonexistent")))
    if seed.is_file():  # saves a derivation
        cache.mkdir(mode=0o700)
        shutil.copy(seed, cache / seed.name)
    r = _run(SIMULATE, cache)
    assert r.returncode == 0, r.stderr
    assert list(cache.glob("armsmc-*.so"))
    return cache


@pytest.fixture
def evil_so(tmp_path):
    """A valid shared library whose load-time constructor creates a marker file."""
    cc = _cc()
    marker = tmp_path / "PLANTED-CODE-RAN"
    src = tmp_path / "evil.c"
    src.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void planted(void) {\n"
        f'  FILE *f = fopen("{marker}", "w"); if (f) fclose(f);\n'
        "}\n"
        "double foo(double x) { return x; }\n"
    )
    so = tmp_path / "evil.so"
    subprocess.run([cc, "-shared", "-fPIC", str(src), "-o", str(so)], check=True)
    return so, marker


def _plant(cache: Path, so: Path, uid: int | None = None) -> None:
    """Replace every cached library by ``so``, with a matching sidecar (as an attacker
    who can write to the folder would), optionally owned by ``uid``."""
    libs = list(cache.glob("armsmc-*.so"))
    assert libs
    for lib in libs:
        shutil.copy(so, lib)
        side = lib.with_suffix(".sha256")
        side.write_text(hashlib.sha256(lib.read_bytes()).hexdigest() + "\n")
        for p in (lib, side):
            os.chmod(p, 0o666)
            if uid is not None:
                os.chown(p, uid, -1)


# --------------------------------------------------------------------------- folder modes


def test_cache_folders_and_files_are_private_whatever_the_umask(tmp_path):
    """Under umask 000 the folders (and a missing parent) are 0700, the files 0600/0700."""
    _cc()
    cache = tmp_path / "parent" / "cache"
    code = (
        "import os; os.umask(0)\n"
        "from armsmc.models import paper as model\n"
        "from armsmc.sim import codegen\n"
        f"codegen.compile_library({TINY!r})\n"
        "import sympy as sp; s = model.symbols(); z = sp.ImmutableMatrix.eye(2)\n"
        "g = sp.ImmutableMatrix([s['q1'], 0])\n"
        "model.derive_uncached = lambda: model.ArmModel(z, z, g, s['q1'], s['q2'], s)\n"
        "model.derive()\n"
    )
    r = subprocess.run([sys.executable, "-c", code], env=_env(cache), capture_output=True,
                       text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert _mode(cache.parent) == 0o700 and _mode(cache) == 0o700
    (lib,) = cache.glob("armsmc-*.so")
    assert _mode(lib) == 0o700
    assert _mode(lib.with_suffix(".sha256")) == 0o600
    assert _mode(_model_cache_file(cache)) == 0o600
    assert [p.name for p in cache.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o722, 0o702])
def test_cache_folder_writable_by_others_is_refused(tmp_path, monkeypatch, fresh_derive, mode):
    _cc()
    cache = tmp_path / "cache"
    cache.mkdir()
    os.chmod(cache, mode)
    monkeypatch.setenv("ARMSMC_CACHE", str(cache))
    with pytest.raises(CacheError, match=f"{cache}.*mode {mode:04o}.*chmod 700 {cache}"):
        codegen.compile_library(TINY)
    with pytest.raises(CacheError, match="ARMSMC_CACHE"):
        model.derive()
    assert list(cache.iterdir()) == []  # nothing written to it either


def test_cache_folder_of_another_user_is_refused(tmp_path, monkeypatch, fresh_derive):
    _cc()
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    os.chown(cache, OTHER_UID, -1)
    monkeypatch.setenv("ARMSMC_CACHE", str(cache))
    with pytest.raises(CacheError, match=f"{cache} is owned by uid {OTHER_UID}"):
        codegen.compile_library(TINY)
    with pytest.raises(CacheError, match=f"uid {OTHER_UID}"):
        model.derive()


def test_cache_below_a_parent_others_can_write_is_refused(tmp_path, monkeypatch):
    """A writable parent lets others swap the cache folder; a sticky one (like /tmp) or one
    owned by us or root is fine; a parent owned by another user is not."""
    _cc()
    parent = tmp_path / "shared"
    cache = parent / "cache"
    cache.mkdir(parents=True, mode=0o700)
    monkeypatch.setenv("ARMSMC_CACHE", str(cache))
    os.chmod(parent, 0o777)
    with pytest.raises(CacheError, match=f"{parent}, a parent.*mode 0777"):
        codegen.compile_library(TINY)
    os.chmod(parent, 0o1777)  # sticky: others cannot rename what is ours
    assert codegen.compile_library(TINY).parent == cache
    os.chmod(parent, 0o755)
    os.chown(parent, OTHER_UID, -1)
    with pytest.raises(CacheError, match=f"{parent}, a parent.*uid {OTHER_UID}"):
        codegen.compile_library(TINY)


def test_cache_through_a_symlink_checks_the_real_folder(tmp_path, monkeypatch):
    _cc()
    real = tmp_path / "real"
    real.mkdir(mode=0o777)
    os.chmod(real, 0o777)
    (tmp_path / "link").symlink_to(real)
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "link"))
    with pytest.raises(CacheError, match=f"{real} has mode 0777"):
        codegen.compile_library(TINY)


# --------------------------------------------------------------------------- planted code


def test_planted_library_in_a_shared_cache_is_not_loaded(warm_cache, evil_so, tmp_path):
    """The attack of the issue: a world-writable cache, a library and a matching sidecar
    dropped in it. The command stops with one line naming the folder; nothing is loaded."""
    so, marker = evil_so
    cache = tmp_path / "cache"
    shutil.copytree(warm_cache, cache)
    _plant(cache, so)
    os.chmod(cache, 0o777)
    r = _run(SIMULATE, cache)
    assert not marker.exists(), "the planted library was loaded"
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1, r.stderr
    assert str(cache) in err[0] and "0777" in err[0] and f"chmod 700 {cache}" in err[0]


def test_planted_files_of_another_user_are_rebuilt_not_loaded(warm_cache, evil_so, tmp_path):
    """Files left by another user in a cache that is private now (after `chmod 700`) are
    not trusted: the library is rebuilt over them."""
    so, marker = evil_so
    cache = tmp_path / "cache"
    shutil.copytree(warm_cache, cache)
    _plant(cache, so, uid=OTHER_UID)
    for p in cache.iterdir():
        if p.suffix in (".so", ".sha256"):
            os.chmod(p, 0o644 if p.suffix == ".sha256" else 0o755)  # not writable by others
    os.chmod(cache, 0o700)
    r = _run(SIMULATE, cache)
    assert not marker.exists(), "the planted library was loaded"
    assert r.returncode == 0, r.stderr
    for lib in cache.glob("armsmc-*.so"):
        assert os.stat(lib).st_uid == os.getuid() and codegen._valid(lib)
        assert lib.read_bytes() != so.read_bytes()


# --------------------------------------------------------------------------- model cache


def _plant_model(cache: Path, mdl: dict) -> Path:
    """Write a model cache file with a matching embedded hash (which only covers itself)."""
    path = _model_cache_file(cache)
    body = json.dumps(mdl, sort_keys=True)
    path.write_text(json.dumps({"model": mdl, "sha256": hashlib.sha256(body.encode()).hexdigest()}))
    os.chmod(path, 0o600)
    return path


def _tree(e: sp.Basic) -> list:
    """The cache's tree form, written independently of :func:`model.expr_to_tree`."""
    if e.is_Symbol:
        return ["Symbol", e.name]
    if e.is_Integer:
        return ["Integer", int(e)]
    if e.is_Rational:
        return ["Rational", int(e.p), int(e.q)]
    return [type(e).__name__, *(_tree(a) for a in e.args)]


def _same(a: model.ArmModel, b: model.ArmModel) -> bool:
    left = [*a.B, *a.C, *a.G, a.T, a.P]
    right = [*b.B, *b.C, *b.G, b.T, b.P]
    return len(left) == len(right) and all(x == y for x, y in zip(left, right, strict=True))


def test_model_cache_is_a_tree_and_loads_exactly(tmp_path, monkeypatch, rederive, derived):
    """The cached model holds no text to parse (only node and symbol names), rebuilds equal
    to the derivation entry by entry, and renders symbolic/ byte for byte."""
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path))
    model.derive()  # derives and writes the cache
    assert len(rederive) == 1
    data = json.loads(_model_cache_file(tmp_path).read_text())

    def strings(x):
        if isinstance(x, str):
            yield x
        elif isinstance(x, list):
            for y in x:
                yield from strings(y)
        elif isinstance(x, dict):
            for y in x.values():
                yield from strings(y)

    allowed = {"Add", "Mul", "Pow", "Symbol", "Integer", "Rational", "sin", "cos",
               *model.STATE_NAMES, *model.PARAM_NAMES}  # fmt: skip
    texts = set(strings(data["model"]))
    assert texts <= allowed, texts - allowed
    assert data["model"]["T"] == _tree(derived.T)
    assert data["model"]["B"][0][0] == _tree(derived.B[0, 0])
    model.derive.cache_clear()
    cached = model.derive()
    assert len(rederive) == 1  # loaded, not derived
    assert cached is not derived and _same(cached, derived)
    for name, text in model.render_symbolic().items():
        assert (ROOT / "symbolic" / name).read_text(encoding="utf-8") == text


def test_planted_model_code_is_not_executed(tmp_path, monkeypatch, rederive, derived):
    """A cache file with code in it (with a matching embedded hash) is not evaluated: it is
    ignored, the model derived afresh and the file rewritten."""
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir(mode=0o700)
    marker = tmp_path / "PLANTED-CODE-RAN"
    code = f"__import__('os').system('touch {marker}')"
    zero = sp.srepr(sp.Integer(0))
    path = _plant_model(
        tmp_path / "cache",
        {"B": [[code, zero], [zero, zero]], "C": [[zero, zero], [zero, zero]],
         "G": [zero, zero], "T": zero, "P": zero},
    )  # fmt: skip
    m = model.derive()
    assert not marker.exists(), "code in the model cache was executed"
    assert len(rederive) == 1 and m is derived
    assert isinstance(json.loads(path.read_text())["model"]["T"], list)  # rewritten as a tree


@pytest.mark.parametrize(
    "node",
    [
        ["__import__", ["Symbol", "os"]],
        ["Function", "system", ["Symbol", "q1"]],
        ["Symbol", "__builtins__"],
        ["Integer", "3"],
        ["Integer", True],
        ["Pow", ["Symbol", "q1"]],
        ["sin", ["Symbol", "q1"], ["Symbol", "q2"]],
        ["Rational", 1, 0],
        "q1 + q2",
        ["Add", ["Symbol", "q1"], ["Add", ["Symbol", "q2"], "eval('1')"]],
    ],
)
def test_model_cache_with_an_unknown_node_is_re_derived(tmp_path, monkeypatch, rederive,
                                                         derived, node):  # fmt: skip
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path))
    mdl = {
        "B": [[_tree(derived.B[i, j]) for j in range(2)] for i in range(2)],
        "C": [[_tree(derived.C[i, j]) for j in range(2)] for i in range(2)],
        "G": [node, _tree(derived.G[1])],
        "T": _tree(derived.T),
        "P": _tree(derived.P),
    }
    path = _plant_model(tmp_path, mdl)
    assert model.derive() is derived and len(rederive) == 1
    assert json.loads(path.read_text())["model"]["G"][0] == _tree(derived.G[0])


def test_model_cache_file_of_another_user_is_ignored(tmp_path, monkeypatch, rederive, derived):
    """A well-formed model file that is not ours (or writable by others) is not read."""
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path))
    q1 = model.symbols()["q1"]
    wrong = {
        "B": [[["Symbol", "q1"]] * 2] * 2, "C": [[["Symbol", "q1"]] * 2] * 2,
        "G": [["Symbol", "q1"]] * 2, "T": ["Symbol", "q1"], "P": ["Symbol", "q1"],
    }  # fmt: skip
    path = _plant_model(tmp_path, wrong)
    assert model.derive().T == q1 and rederive == []  # ours, in a private folder: trusted
    for owner, mode in ((OTHER_UID, 0o600), (os.getuid(), 0o666)):
        _plant_model(tmp_path, wrong)
        os.chown(path, owner, -1)
        os.chmod(path, mode)
        model.derive.cache_clear()
        rederive.clear()
        assert model.derive() is derived and rederive == [1]


def test_expression_trees_round_trip_exactly():
    s = model.symbols()
    q1, L1 = s["q1"], s["L1"]
    for e in (
        sp.Float("0.1", 30) * q1 + sp.pi * sp.exp(-q1) + sp.Rational(-3, 7) * sp.Abs(L1),
        sp.sqrt(L1) * sp.tanh(q1) ** -1 + sp.E,
        sp.Float("-2.5e-300") + q1,
    ):
        back = model.expr_from_tree(json.loads(json.dumps(model.expr_to_tree(e))), s)
        assert back == e and sp.srepr(back) == sp.srepr(e)
    with pytest.raises(ValueError):
        model.expr_to_tree(sp.Function("f")(q1))
    deep: list = ["Symbol", "q1"]
    for _ in range(300):
        deep = ["sin", deep]
    with pytest.raises(ValueError, match="deeply"):
        model.expr_from_tree(deep, s)


# --------------------------------------------------------------------------- fallbacks


def test_cache_path_that_is_a_file_names_armsmc_cache(tmp_path, monkeypatch, capsys, rederive):
    f = tmp_path / "not-a-folder"
    f.write_text("x")
    for value in (f, f / "sub"):
        monkeypatch.setenv("ARMSMC_CACHE", str(value))
        model.derive.cache_clear()
        assert main(["derive", "--check", "--out", str(tmp_path / "sym")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"ARMSMC_CACHE={value}" in err[0] and "not a folder" in err[0]
    assert f.read_text() == "x"


def _drop_root_write():
    """Command prefix that runs without the capabilities that let root ignore modes."""
    if os.getuid() != 0:
        return ()
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: cannot make a folder read-only")
    caps = "-dac_override,-dac_read_search"
    return (setpriv, f"--inh-caps={caps}", f"--bounding-set={caps}")


def test_read_only_cache_falls_back_to_the_vm(tmp_path, monkeypatch, rederive):
    _cc()
    cache = tmp_path / "cache"
    monkeypatch.setenv("ARMSMC_CACHE", str(cache))
    model.derive()  # the model is cached (saves the subprocess a derivation); no library is
    os.chmod(cache, 0o500)
    try:
        r = _run(SIMULATE, cache, prefix=_drop_root_write())
    finally:
        os.chmod(cache, 0o700)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert "virtual machine" in r.stderr and f"cannot write to the cache folder {cache}" in r.stderr
    assert json.loads(r.stdout)["controller"] == "pd"


@pytest.fixture
def small_key():
    _cc()
    spec = LawSpec.for_scenario(PAPER, "pd")
    return codegen.BuildKey(spec)


def _other_library(tmp_path: Path) -> Path:
    src = tmp_path / "other.c"
    src.write_text("double foo(double x) { return x; }\n")
    so = tmp_path / "other.so"
    subprocess.run([_cc(), "-shared", "-fPIC", str(src), "-o", str(so)], check=True)
    return so


def test_cached_library_without_our_functions_is_rebuilt(small_key, tmp_path, monkeypatch):
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen, "_LIBS", {})
    source = codegen.generate_source(small_key)
    lib = codegen.compile_library(source)
    good = lib.read_bytes()
    shutil.copy(_other_library(tmp_path), lib)  # a valid .so, right sidecar, wrong symbols
    lib.with_suffix(".sha256").write_text(hashlib.sha256(lib.read_bytes()).hexdigest() + "\n")
    assert codegen._valid(lib)
    loaded = codegen.load(small_key, "c")
    assert loaded.backend == "c" and lib.read_bytes() == good
    out = loaded["armsmc_step"](*[[0.0] * n for n in (8, 4, 5, 5, 3, 2, 3)])  # PD: kp, kd
    assert np.array(out).shape == (8, 1)


def test_library_that_never_loads_falls_back_to_the_vm(small_key, tmp_path, monkeypatch):
    monkeypatch.setenv("ARMSMC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen, "_LIBS", {})
    monkeypatch.setattr(codegen, "_WARNED", False)
    other = _other_library(tmp_path)
    monkeypatch.setattr(codegen, "compile_library", lambda source, **kw: other)
    with pytest.raises(BuildError, match="loading the compiled library .* failed"):
        codegen.load(small_key, "c")
    with pytest.warns(RuntimeWarning, match="virtual machine"):
        assert codegen.load(small_key, "auto").backend == "vm"
