"""Atomic file output: write to a temporary name beside the target, then rename.

A run killed at any moment leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
import secrets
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
