"""Compiling generated C into the cache, and handing arrays to compiled code.

The system compiler (``$CC``, else ``cc``, ``gcc``, ``clang``) with fixed flags
(:data:`CFLAGS`); a library's file name is the SHA-256 of its source, the compiler's
identity and the flags, in the private cache folder (:func:`armsmc.io.private_cache_dir`),
written under a temporary name and renamed, with a sidecar holding the hash of its bytes.
Used by the closed loop's libraries (:mod:`armsmc.sim.codegen`) and the lanes
(:mod:`armsmc.sim.lanes`).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from .. import cache
from ..errors import BuildError
from ..io import private_cache_dir, read_private_bytes, write_private_bytes

#: Compiler flags of every library. ``-fno-semantic-interposition`` lets gcc inline CasADi's
#: small helpers (``casadi_sq``, ``casadi_fabs``, ``casadi_sign``, ``casadi_copy``), which
#: are not ``static`` and would otherwise be called through the PLT in a ``-fPIC`` build
#: (about 15 % of a rollout). No ``-ffast-math`` (it removes the NaN/inf tests of the
#: divergence latch) and no ``-march=native`` (portable, bit-reproducible builds).
CFLAGS = ("-O3", "-fPIC", "-shared", "-pthread", "-fno-semantic-interposition")


def compiler() -> str | None:
    """The system C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


@lru_cache(maxsize=8)
def _compiler_id(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return out.stdout.splitlines()[0] if out.stdout else cc
    except (OSError, subprocess.SubprocessError):
        return cc


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def library_path(source: str, cc: str, flags=CFLAGS) -> Path:
    """Cache path of the library built from ``source`` with ``cc`` and ``flags``."""
    h = _sha256("\0".join([source, cc, _compiler_id(cc), *flags]).encode())[:24]
    return private_cache_dir(create=False) / f"armsmc-{h}.so"


def _valid(lib: Path) -> bool:
    """A library and its sidecar are private files of ours and the hash matches."""
    side = read_private_bytes(lib.with_suffix(".sha256"))
    data = read_private_bytes(lib)
    if side is None or data is None:
        return False
    return side.decode("ascii", "replace").strip() == _sha256(data)


def compile_library(source: str, *, cc: str | None = None, flags=CFLAGS) -> Path:
    """Compile ``source`` into the cache (or reuse a valid cached build); return its path.

    Safe under concurrency: each process compiles to its own temporary name and renames
    the result into place; a library whose sidecar hash does not match, or that is not a
    private file of ours, is rebuilt.

    Raises
    ------
    CacheError
        The cache folder is not private (:func:`armsmc.io.private_cache_dir`).
    BuildError
        No compiler, a failed build, or a cache folder that cannot be created or written.
    """
    cc = cc or compiler()
    if cc is None:
        raise BuildError("no C compiler found (tried $CC, cc, gcc, clang)")
    try:
        private_cache_dir(create=True)  # a CacheError (not private) is not caught
    except OSError as exc:
        raise BuildError(f"cannot create the cache folder: {exc}") from None
    lib = library_path(source, cc, flags)
    if _valid(lib):
        cache.touch(lib)  # the least recently used entries go first (armsmc.cache)
        return lib
    for entry in (lib, lib.with_suffix(".sha256")):  # what a rebuild would have to replace
        try:
            st = os.lstat(entry)
        except OSError:
            continue
        if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise BuildError(
                f"the cache entry {entry} is {kind}, not a library armsmc built; remove it "
                "to use compiled code again"
            )
    # Build in a private folder under the final file name, so that the binary does not
    # depend on a temporary name (reproducible bytes) and concurrent builds never collide.
    try:
        build = Path(tempfile.mkdtemp(prefix=f".build-{os.getpid()}-", dir=lib.parent))
    except OSError as exc:  # a read-only cache
        raise BuildError(f"cannot write to the cache folder {lib.parent}: {exc}") from None
    try:
        src = build / f"{lib.stem}.c"
        tmp = build / lib.name
        src.write_text(source, encoding="utf-8")
        cmd = [cc, *flags, src.name, "-o", tmp.name, "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=build)
        if res.returncode != 0:
            raise BuildError(f"compiling generated code failed: {res.stderr.strip()[:2000]}")
        digest = _sha256(tmp.read_bytes())
        write_private_bytes(lib.with_suffix(".sha256"), (digest + "\n").encode())
        os.chmod(tmp, 0o700)
        os.replace(tmp, lib)
        if not _valid(lib):  # another process replaced it between our two writes
            digest = _sha256(lib.read_bytes())
            write_private_bytes(lib.with_suffix(".sha256"), (digest + "\n").encode())
    except (OSError, subprocess.SubprocessError) as exc:
        raise BuildError(f"compiling generated code failed: {exc}") from None
    finally:
        shutil.rmtree(build, ignore_errors=True)
    cache.evict(lib.parent, keep=(lib,))
    return lib


def _ptr(a: np.ndarray | None):
    return None if a is None else a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
