"""The one cache of SymPy derivations (the paper's arm, ``planar-N``, described rigid arms).

A derivation is stored in the private cache folder (:func:`armsmc.io.private_cache_dir`) as
JSON expression trees (:func:`armsmc.models.sympy_tree.expr_to_tree`) with the SHA-256 of its
body, and rebuilt from a whitelist of SymPy classes
(:func:`armsmc.models.sympy_tree.expr_from_tree`) without parsing any text. A file that is not a
private file of ours, whose hash does not match, whose shapes are wrong or that holds
anything outside the whitelist is ignored (and rewritten by the caller's fresh derivation).
Each caller keys its files by what its result depends on (its module's source, the SymPy
version, the arm). The folder's size is capped with least-recently-used eviction
(:mod:`armsmc.cache`): a hit marks its file as used, a write trims the folder, and a
derivation larger than :data:`armsmc.cache.MAX_ENTRY_BYTES` is not stored (one
:class:`~armsmc.errors.ArmsmcNote` says so).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path

import sympy as sp

from .sympy_tree import expr_from_tree, expr_to_tree


def cache_file(prefix: str, key: bytes, digits: int = 24) -> Path | None:
    """``<cache>/<prefix>-<sha256(key)[:digits]>.json``; ``None`` without a cache folder."""
    from ..io import private_cache_dir

    digest = hashlib.sha256(key).hexdigest()[:digits]
    try:
        return private_cache_dir(create=True) / f"{prefix}-{digest}.json"
    except OSError:
        return None  # no cache folder: derive every time


def load(
    path: Path | None,
    syms: Mapping[str, sp.Symbol],
    n: int,
    *,
    matrices: Iterable[str] = (),
    vectors: Iterable[str] = (),
    scalars: Iterable[str] = (),
) -> dict[str, object] | None:
    """The stored parts (n×n ``matrices``, length-n ``vectors``, ``scalars``) by name, or
    ``None`` when there is no valid file (see the module docstring)."""
    from ..io import read_private_bytes

    raw = read_private_bytes(path) if path is not None else None
    if raw is None:
        return None
    from ..cache import touch

    touch(path)
    try:
        data = json.loads(raw.decode("utf-8"))
        body = json.dumps(data["model"], sort_keys=True)
        if data["sha256"] != hashlib.sha256(body.encode()).hexdigest():
            return None
        mdl = data["model"]
        parts: dict[str, object] = {}
        for key in matrices:
            rows = mdl[key]
            if len(rows) != n or any(len(r) != n for r in rows):
                raise ValueError("wrong shape")
            parts[key] = sp.ImmutableMatrix([[expr_from_tree(x, syms) for x in r] for r in rows])
        for key in vectors:
            if len(mdl[key]) != n:
                raise ValueError("wrong shape")
            parts[key] = sp.ImmutableMatrix([expr_from_tree(x, syms) for x in mdl[key]])
        for key in scalars:
            parts[key] = expr_from_tree(mdl[key], syms)
        return parts
    except (ValueError, KeyError, TypeError, IndexError, RecursionError, UnicodeDecodeError):
        return None  # not what a derivation writes: derive afresh and overwrite it


def store(
    path: Path | None,
    *,
    matrices: Mapping[str, sp.MatrixBase] | None = None,
    vectors: Mapping[str, sp.MatrixBase] | None = None,
    scalars: Mapping[str, sp.Expr] | None = None,
) -> None:
    """Write the parts (as :func:`load` reads them) to ``path``; a node the tree format
    lacks, or a read-only cache, only costs the next run time; a file larger than
    :data:`armsmc.cache.MAX_ENTRY_BYTES` is not written (one note says so)."""
    import warnings

    from ..cache import MAX_ENTRY_BYTES, evict
    from ..errors import ArmsmcNote
    from ..io import write_private_bytes

    if path is None:
        return
    try:
        mdl = {k: [[expr_to_tree(x) for x in r] for r in v.tolist()]
               for k, v in (matrices or {}).items()}  # fmt: skip
        mdl.update({k: [expr_to_tree(x) for x in v] for k, v in (vectors or {}).items()})
        mdl.update({k: expr_to_tree(v) for k, v in (scalars or {}).items()})
    except (ValueError, RecursionError):
        return
    body = json.dumps(mdl, sort_keys=True)
    text = json.dumps({"model": mdl, "sha256": hashlib.sha256(body.encode()).hexdigest()})
    data = text.encode("utf-8")
    if len(data) > MAX_ENTRY_BYTES:
        warnings.warn(
            f"the derivation ({len(data) / 2**20:.0f} MiB) is not cached: one cache entry holds "
            f"at most {MAX_ENTRY_BYTES / 2**20:.0f} MiB (armsmc.cache.MAX_ENTRY_BYTES)",
            ArmsmcNote,
            stacklevel=3,
        )
        return
    try:
        write_private_bytes(path, data)
    except OSError:
        return
    evict(path.parent, keep=(path,))


__all__ = ["cache_file", "load", "store"]
