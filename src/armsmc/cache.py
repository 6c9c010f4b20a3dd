"""The cache folder's size: a cap with least-recently-used eviction, shared by its two users.

The cache folder (:func:`armsmc.io.private_cache_dir`, ``$ARMSMC_CACHE``) holds

* SymPy derivations (:mod:`armsmc.models.expr_cache`): ``model-*.json`` (the paper's arm),
  ``planar-N-*.json``, ``rigid-*.json`` (described arms);
* compiled libraries (:mod:`armsmc.sim.codegen`): ``armsmc-*.so`` with their ``.sha256``
  sidecars.

An *entry* is the files that share a stem (a library and its sidecar are one entry). Its
last use is the newest modification time of its files: a cache hit marks it (:func:`touch`),
so the time is the last use, whatever the file system does with access times. After each
write the cache is trimmed (:func:`evict`) to :func:`cap_bytes` (``$ARMSMC_CACHE_MAX_MB``,
default :data:`DEFAULT_CAP_MB`), oldest entries first, never the one just written. A single
derivation larger than :data:`MAX_ENTRY_BYTES` is not stored at all (its caller says so).
Nothing else in the folder is touched: only files named as above count or are removed.

Removing a library that another process has loaded is safe (the loaded copy stays mapped);
one that another process is about to load is rebuilt by it.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

#: The cache's default cap [MiB] (``$ARMSMC_CACHE_MAX_MB`` overrides it).
DEFAULT_CAP_MB = 1024
#: The largest single entry stored [bytes]: a derivation bigger than this is not cached.
MAX_ENTRY_BYTES = 64 * 1024 * 1024
#: The file names that belong to armsmc's cache (anything else is left alone).
OURS = re.compile(r"(armsmc-[0-9a-f]+\.(so|sha256)|(model|rigid|planar-[0-9]+)-[0-9a-f]+\.json)")
#: Entry kinds by their file names, for :func:`info`.
KINDS = (
    ("SymPy derivations", re.compile(r"(model|rigid|planar-[0-9]+)-.*\.json")),
    ("compiled libraries", re.compile(r"armsmc-.*")),
)


@dataclass(frozen=True)
class Entry:
    """Files sharing a stem: their total size [bytes] and last use (newest mtime)."""

    stem: str
    files: tuple[Path, ...]
    size: int
    last_used: float

    @property
    def kind(self) -> str:
        return next((k for k, rx in KINDS if rx.fullmatch(self.files[0].name)), "other")


def cap_bytes() -> int:
    """The cap [bytes]: ``$ARMSMC_CACHE_MAX_MB`` (MiB; 0 keeps nothing but the entry just
    written), else :data:`DEFAULT_CAP_MB`. A value that is not a number is ignored."""
    raw = os.environ.get("ARMSMC_CACHE_MAX_MB", "").strip()
    try:
        mb = float(raw) if raw else DEFAULT_CAP_MB
    except ValueError:
        mb = DEFAULT_CAP_MB
    if not mb >= 0 or mb == float("inf"):
        mb = DEFAULT_CAP_MB
    return int(mb * 1024 * 1024)


def _folder(folder: str | os.PathLike | None) -> Path:
    if folder is not None:
        return Path(folder)
    from .io import cache_dir

    return Path(cache_dir())


def entries(folder: str | os.PathLike | None = None) -> list[Entry]:
    """The cache's entries, least recently used first."""
    root = _folder(folder)
    groups: dict[str, list[tuple[Path, os.stat_result]]] = {}
    try:
        names = os.listdir(root)
    except OSError:
        return []
    for name in names:
        if not OURS.fullmatch(name):
            continue
        p = root / name
        try:
            st = p.lstat()
        except OSError:
            continue
        if not p.is_file() or p.is_symlink():
            continue
        groups.setdefault(name.rsplit(".", 1)[0], []).append((p, st))
    out = [
        Entry(stem, tuple(sorted(p for p, _ in fs)), sum(st.st_size for _, st in fs),
              max(st.st_mtime for _, st in fs))
        for stem, fs in groups.items()
    ]  # fmt: skip
    return sorted(out, key=lambda e: (e.last_used, e.stem))


def touch(path: str | os.PathLike) -> None:
    """Mark the entry of ``path`` as used now (a cache hit)."""
    try:
        os.utime(path)
    except OSError:
        pass


def evict(
    folder: str | os.PathLike | None = None, cap: int | None = None, keep: tuple = ()
) -> list[Path]:
    """Remove least recently used entries until the cache holds at most ``cap`` bytes
    (default :func:`cap_bytes`); the entries of the paths in ``keep`` stay. Returns the
    files removed."""
    cap = cap_bytes() if cap is None else cap
    keep_stems = {Path(p).name.rsplit(".", 1)[0] for p in keep}
    all_entries = entries(folder)
    total = sum(e.size for e in all_entries)
    removed: list[Path] = []
    for e in all_entries:
        if total <= cap:
            break
        if e.stem in keep_stems:
            continue
        for f in e.files:
            try:
                f.unlink()
                removed.append(f)
            except OSError:
                pass
        total -= e.size
    return removed


def info(folder: str | os.PathLike | None = None) -> dict:
    """What the cache holds: ``folder``, ``bytes``, ``entries``, ``cap_bytes``,
    ``max_entry_bytes``, and per kind ``{"entries", "bytes"}``."""
    root = _folder(folder)
    es = entries(root)
    kinds: dict[str, dict] = {k: {"entries": 0, "bytes": 0} for k, _ in KINDS}
    for e in es:
        d = kinds.setdefault(e.kind, {"entries": 0, "bytes": 0})
        d["entries"] += 1
        d["bytes"] += e.size
    return {
        "folder": str(root),
        "exists": root.is_dir(),
        "entries": len(es),
        "bytes": sum(e.size for e in es),
        "cap_bytes": cap_bytes(),
        "max_entry_bytes": MAX_ENTRY_BYTES,
        "kinds": kinds,
        "oldest_use": min((e.last_used for e in es), default=None),
        "checked_at": time.time(),
    }


def clear(folder: str | os.PathLike | None = None) -> list[Path]:
    """Remove every entry (only files named as armsmc names them)."""
    return evict(folder, cap=-1)


__all__ = [
    "DEFAULT_CAP_MB",
    "MAX_ENTRY_BYTES",
    "Entry",
    "cap_bytes",
    "clear",
    "entries",
    "evict",
    "info",
    "touch",
]
