"""Atomic file output: write to a temporary name beside the target, then rename.

A run killed at any moment leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import stat
import tempfile
from pathlib import Path


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (same-directory temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: object) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, ensure_ascii=False) + "\n")


def cache_dir() -> Path:
    """``$ARMSMC_CACHE``, or the user cache folder (``$XDG_CACHE_HOME/armsmc``)."""
    env = os.environ.get("ARMSMC_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "armsmc"


def _cache_name(path: Path) -> str:
    """How the user chose the cache folder, for error messages."""
    if os.environ.get("ARMSMC_CACHE"):
        return f"ARMSMC_CACHE={path}"
    return f"the cache folder {path} ($XDG_CACHE_HOME/armsmc, else ~/.cache/armsmc)"


def _writable_by_others(mode: int) -> bool:
    return bool(mode & (stat.S_IWGRP | stat.S_IWOTH))


def private_cache_dir(create: bool = True) -> Path:
    """The cache folder (:func:`cache_dir`), created private and checked; every cache user
    calls this before reading anything from the cache.

    Missing folders (the cache folder and any missing parent) are created with mode 0700,
    set with ``chmod`` whatever the umask. Then, on the folder with symbolic links
    resolved:

    - the cache folder must be owned by the current user and not writable by its group or
      by others;
    - every parent up to ``/`` must be owned by the current user or by root and either not
      writable by group or others, or sticky (like ``/tmp``: others cannot rename or
      delete what is ours there).

    Parameters
    ----------
    create : bool
        Create the folder if it is missing; with ``create=False`` a missing folder is
        returned as it is (nothing can be loaded from it).

    Returns
    -------
    Path
        The cache folder, symbolic links resolved.

    Raises
    ------
    CacheError
        The path (or a parent) is not a folder, or a check above fails: one line naming
        the folder, its owner and mode, and what to do.
    OSError
        The folder could not be created (read-only file system, no permission): callers
        run without the cache.
    """
    from .errors import CacheError

    path = Path(os.path.abspath(cache_dir()))
    name = _cache_name(path)
    for p in (path, *path.parents):  # the first existing path must be a folder
        if p.exists():
            if not p.is_dir():
                what = "is" if p == path else f"is below {p}, which is"
                raise CacheError(
                    f"{name} {what} not a folder; set ARMSMC_CACHE to a folder of your own"
                )
            break
    if create and not path.is_dir():
        missing = [p for p in (path, *path.parents) if not p.exists()]
        for p in reversed(missing):
            try:
                os.mkdir(p, 0o700)
            except FileExistsError:  # made by a concurrent process: checked below
                continue
            os.chmod(p, 0o700)
    if not path.is_dir():
        return path
    real = path.resolve(strict=True)
    uid = os.getuid()
    st = os.stat(real)
    if st.st_uid != uid:
        raise CacheError(
            f"{name}: the cache folder {real} is owned by uid {st.st_uid}, not by you (uid "
            f"{uid}), so its code cannot be trusted; set ARMSMC_CACHE to a folder of your own"
        )
    if _writable_by_others(st.st_mode):
        mode = stat.S_IMODE(st.st_mode)
        raise CacheError(
            f"{name}: the cache folder {real} has mode {mode:04o} (writable by others, who "
            f"could plant code in it); run 'chmod 700 {real}' or set ARMSMC_CACHE to a "
            f"private folder"
        )
    for parent in real.parents:
        pst = os.stat(parent)
        mode = stat.S_IMODE(pst.st_mode)
        if pst.st_uid not in (0, uid):
            why = f"is owned by uid {pst.st_uid} (not you, uid {uid}, nor root)"
        elif _writable_by_others(mode) and not mode & stat.S_ISVTX:
            why = f"has mode {mode:04o} (writable by others, not sticky)"
        else:
            continue
        raise CacheError(
            f"{name}: {parent}, a parent of the cache folder, {why}, so others could "
            f"replace the cache folder; set ARMSMC_CACHE to a folder inside one only you "
            f"(or root) can write"
        )
    return real


def _private_stat(st: os.stat_result) -> bool:
    return (
        stat.S_ISREG(st.st_mode)
        and st.st_uid == os.getuid()
        and not _writable_by_others(st.st_mode)
    )


def read_private_bytes(path: str | os.PathLike) -> bytes | None:
    """The bytes of a cache file, or None when it is missing or is not a regular file
    (symbolic links are not followed) owned by the current user and not writable by group
    or others (such a file is treated as absent, and overwritten)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    with os.fdopen(fd, "rb") as fh:
        if not _private_stat(os.fstat(fh.fileno())):
            return None
        return fh.read()


def write_private_bytes(path: str | os.PathLike, data: bytes, mode: int = 0o600) -> Path:
    """Write a cache file atomically with ``mode`` (default 0600), whatever the umask."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def jsonable(obj: object, *, nan: object = None) -> object:
    """JSON-safe copy of ``obj``: numpy scalars and arrays → Python, ``±inf`` → ``"inf"`` /
    ``"-inf"``, NaN → ``nan`` (default ``None``), tuples → lists, paths → strings."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): jsonable(v, nan=nan) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, nan=nan) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist(), nan=nan)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if math.isnan(x):
            return nan
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(obj, Path):
        return str(obj)
    return obj


def output_problem(path: str | os.PathLike, *, folder: bool) -> str | None:
    """Why ``path`` cannot be written as an output file (``folder=False``) or an output
    folder (``folder=True``), or None when it can: an existing path of the wrong kind, or a
    first existing ancestor that is not a folder or not writable. Nothing is created."""
    path = Path(path)
    if path.exists():
        if folder and not path.is_dir():
            return f"{path} exists and is not a folder"
        if not folder and path.is_dir():
            return f"{path} is a folder, not a file"
        if not folder and not os.access(path, os.W_OK):
            return f"{path} is not writable"
        return None
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a folder, so {path} cannot be created"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"{parent} is not writable, so {path} cannot be created"
    return None


def _output_type(folder: bool):
    import argparse

    def convert(text: str) -> Path:
        problem = output_problem(text, folder=folder)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return Path(text)

    convert.__name__ = "output folder" if folder else "output file"
    return convert


#: ``argparse`` types of output paths: checked when the command line is read (before any
#: work is done), so a run never ends in an unwritable path.
output_file = _output_type(folder=False)
output_folder = _output_type(folder=True)
