"""Atomic file output: write to a temporary name beside the target, then rename.

A run killed at any moment leaves either the old file or the new one, never half of one.
Only regular files are ever replaced: an existing device node, FIFO, socket or folder at an
output path is refused (a symbolic link is followed, and its target must be a regular file
or not exist yet). The names in :data:`STREAMS` mean standard output for the outputs that
can be streamed (see :func:`write_output_text`).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import secrets
import stat
import sys
import tempfile
from pathlib import Path

from .errors import BusyError, OutputError

#: Output names that mean standard output: written in place as a stream, never replaced.
STREAMS = ("-", "/dev/stdout")


def is_stream(path: str | os.PathLike) -> bool:
    """Whether ``path`` is one of :data:`STREAMS` (standard output)."""
    return os.fspath(path) in STREAMS


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def _kind(mode: int) -> str:
    """What a non-regular file is, for messages."""
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return True  # not a process id armsmc writes; keep the file
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. another user's process
        return True
    return True


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Delete the temporary files of ``path`` (``.<name>.<pid>[.<hex>].tmp`` beside it) that
    a killed armsmc process left behind: only those whose process is gone, only regular
    files, only of this target. Returns what was deleted."""
    path = Path(path)
    pattern = re.compile(re.escape(f".{path.name}.") + r"(\d+)(?:\.[0-9a-f]{8})?\.tmp")
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if not m or int(m.group(1)) == os.getpid() or _pid_alive(int(m.group(1))):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


#: Why a symbolic link at a path armsmc names itself is refused (it is never followed).
_NO_FOLLOW = (
    "is a symbolic link; armsmc never follows a link at a path it names itself (remove the "
    "link, or choose another output name)"
)


def _write_target(path: Path, follow_links: bool = True) -> Path:
    """The file an atomic write of ``path`` replaces: ``path``, or the target of a symbolic
    link (the link is kept; with ``follow_links=False`` a link is refused); raises
    :class:`OutputError` when that exists and is not a regular file."""
    if os.path.islink(path) and not follow_links:
        raise OutputError(f"{path} {_NO_FOLLOW}")
    target = Path(os.path.realpath(path)) if os.path.islink(path) else path
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        shown = path if target == path else f"{path} (a link to {target})"
        raise OutputError(
            f"{shown} is {_kind(st.st_mode)}, not a regular file; armsmc does not replace it"
        )
    return target


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, follow_links: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (same-directory temporary file + rename).

    ``follow_links``: a symbolic link at ``path`` is followed (its target must be a regular
    file; the link is kept) — for the paths a user named. Paths armsmc derives itself
    (:func:`derived_output`) are written with ``follow_links=False``: a link there is
    refused, and a link put there during the write is replaced, never followed.

    Raises
    ------
    OutputError
        ``path`` exists and is not a regular file (nothing is written), or the write failed
        (the message names ``path``; the old file is left as it was).
    """
    path = Path(path)
    target = _write_target(path, follow_links)
    tmp = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(target)
        tmp = _tmp_name(target)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)
        with open(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _write_target(path, follow_links)  # still not something else (narrows a race)
        os.replace(tmp, target)
    except OutputError:
        raise
    except OSError as exc:
        err = OutputError(f"cannot write {path}: {exc.strerror or exc}")
        err.errno = exc.errno
        raise err from exc
    finally:
        if tmp is not None and os.path.lexists(tmp):
            os.unlink(tmp)
    return path


def atomic_write_text(path: str | os.PathLike, text: str, *, follow_links: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"), follow_links=follow_links)


def atomic_write_json(path: str | os.PathLike, obj: object, *, follow_links: bool = True) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (see :func:`atomic_write_bytes`)."""
    text = json.dumps(obj, indent=2, ensure_ascii=False) + "\n"
    return atomic_write_text(path, text, follow_links=follow_links)


# --------------------------------------------------------------------------- outputs


def derived_output(folder: str | os.PathLike, name: str, *, what: str = "output") -> Path:
    """The path ``folder/name`` of an output a command names itself (a report or figure in
    ``--out-dir``, the plot beside ``--out``, a default checkpoint), checked before it is
    written. Write it with ``follow_links=False`` (:func:`atomic_write_bytes`).

    - ``name`` is one plain file name: not empty, no ``/`` (nor NUL), not ``.`` or ``..``,
      so the path stays inside ``folder``;
    - the path is not a symbolic link (refused, never followed) and, if it exists, is a
      regular file.

    Raises
    ------
    OutputError
        One line naming ``what``, the path and the reason.

    Examples
    --------
    >>> derived_output("runs/audit", "pd.md")
    PosixPath('runs/audit/pd.md')
    """
    if (
        not isinstance(name, str)
        or not name
        or name in (".", "..")
        or "/" in name
        or "\0" in name
        or (os.altsep and os.altsep in name)
    ):
        from .errors import shorten

        raise OutputError(
            f"{what}: {shorten(name)} is not a plain file name; the file must stay inside "
            f"{os.fspath(folder)} (no '/', not '.' or '..')"
        )
    path = Path(folder) / name
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return path
    except OSError as exc:
        raise OutputError(f"{what}: cannot examine {path} ({exc.strerror or exc})") from None
    if stat.S_ISLNK(st.st_mode):
        raise OutputError(f"{what}: {path} {_NO_FOLLOW}")
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(
            f"{what}: {path} is {_kind(st.st_mode)}, not a regular file; armsmc does not replace it"
        )
    return path


def _same_file_key(path: str | os.PathLike) -> tuple:
    """What identifies the file a path writes: the inode of an existing file (hard links and
    symbolic links included), else the absolute path with links resolved."""
    try:
        st = os.stat(path)
        if stat.S_ISREG(st.st_mode):
            return ("inode", st.st_dev, st.st_ino)
    except OSError:
        pass
    return ("path", os.path.realpath(os.path.abspath(path)))


def distinct_outputs(outputs: dict[str, str | os.PathLike | None]) -> None:
    """Refuse two outputs of one command that would be the same file (``label → path``;
    ``None`` and standard output are skipped): the same name, a symbolic or hard link to the
    other, or a path that resolves to it. Call it before any work is done.

    Raises
    ------
    OutputError
        One line naming both outputs and the file.

    Examples
    --------
    >>> distinct_outputs({"--out": "a.csv", "--plot": "a.png"})
    >>> try:
    ...     distinct_outputs({"--out": "a.png", "--plot": "./a.png"})
    ... except OutputError as exc:
    ...     print(exc)
    --out and --plot are the same file (a.png = ./a.png); give each output its own name
    """
    seen: dict[tuple, tuple[str, str]] = {}
    for label, path in outputs.items():
        if path is None or is_stream(path):
            continue
        key, shown = _same_file_key(path), os.fspath(path)
        if key in seen:
            first, first_shown = seen[key]
            both = first_shown if first_shown == shown else f"{first_shown} = {shown}"
            raise OutputError(
                f"{first} and {label} are the same file ({both}); give each output its own name"
            )
        seen[key] = (label, shown)


def write_files(outdir: str | os.PathLike, files: dict[str, str]) -> list[Path]:
    """Write each ``name → text`` of ``files`` under ``outdir`` (created), atomically; the
    paths written. The one writer of the generated file sets (``symbolic/``, ``generated/``)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    return [atomic_write_text(outdir / name, text) for name, text in files.items()]


def stale_files(outdir: str | os.PathLike, files: dict[str, str]) -> list[str]:
    """The names of ``files`` missing under ``outdir`` or differing from their text: the one
    freshness check of the generated file sets."""
    out = []
    for name, text in files.items():
        path = Path(outdir) / name
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            out.append(name)
    return out


def write_output_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to standard output when ``path`` is one of :data:`STREAMS`, else to
    ``path`` atomically (:func:`atomic_write_text`)."""
    if is_stream(path):
        sys.stdout.write(text)
        sys.stdout.flush()
        return Path(path)
    return atomic_write_text(path, text)


def try_lock(fd: int) -> bool:
    """Take an exclusive ``flock`` on the open file ``fd`` without waiting: False when
    another process holds it. The lock goes with the file description (closing it, or the
    process ending in any way, releases it)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


@contextlib.contextmanager
def lock_beside(path: str | os.PathLike, busy: str):
    """Hold an exclusive lock on ``path`` for the ``with`` block, through the lock file
    ``.<name>.lock`` beside it (deleted when released).

    Raises
    ------
    BusyError
        With the message ``busy`` when another process holds the lock.
    """
    path = Path(path)
    lock = path.with_name(f".{path.name}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600)
        if not try_lock(fd):
            os.close(fd)
            raise BusyError(busy)
        try:  # the file locked is still the one at that name (not deleted by its holder)
            st, now = os.fstat(fd), os.stat(lock, follow_symlinks=False)
            same = (st.st_dev, st.st_ino) == (now.st_dev, now.st_ino)
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        yield lock
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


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
    try:
        if not _private_stat(os.fstat(fd)):  # a folder, a device, another user's file
            return None
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read()
    except OSError:
        return None
    finally:
        os.close(fd)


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


def output_problem(path: str | os.PathLike, *, folder: bool, stream: bool = False) -> str | None:
    """Why ``path`` cannot be written as an output file (``folder=False``) or an output
    folder (``folder=True``), or None when it can: an existing path of the wrong kind (for a
    file: anything but a regular file, e.g. a device or a FIFO, which is never replaced), an
    existing file whose folder is not writable (the atomic rename needs it), or a first
    existing ancestor that is not a folder or not writable. With ``stream``, the names of
    :data:`STREAMS` (standard output) are accepted; without it they are refused. Nothing is
    created."""
    if not folder and is_stream(path):
        if stream:
            return None
        return f"{os.fspath(path)}: standard output is not possible here; give a file name"
    path = Path(path)
    try:
        st = os.stat(path)  # follows a symbolic link
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        return f"{path} cannot be examined ({exc.strerror or exc})"
    if st is not None:
        if folder:
            return None if stat.S_ISDIR(st.st_mode) else f"{path} exists and is not a folder"
        if stat.S_ISDIR(st.st_mode):
            return f"{path} is a folder, not a file"
        if not stat.S_ISREG(st.st_mode):
            hint = " (use - for standard output)" if stream else ""
            return (
                f"{path} is {_kind(st.st_mode)}, not a regular file; armsmc does not replace "
                f"it{hint}"
            )
        if not os.access(path, os.W_OK):
            return f"{path} is not writable"
        parent = Path(os.path.realpath(path)).parent
        if not os.access(parent, os.W_OK | os.X_OK):
            return (
                f"{parent} is not writable, so {path} cannot be replaced (the new file is "
                "written beside it and renamed)"
            )
        return None
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a folder, so {path} cannot be created"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"{parent} is not writable, so {path} cannot be created"
    return None


def _output_type(folder: bool, stream: bool = False):
    import argparse

    def convert(text: str) -> Path:
        problem = output_problem(text, folder=folder, stream=stream)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return Path(text)

    convert.__name__ = "output folder" if folder else "output file"
    return convert


#: ``argparse`` types of output paths: checked when the command line is read (before any
#: work is done), so a run never ends in an unwritable path. ``output_stream_file`` also
#: accepts ``-`` and ``/dev/stdout`` (write with :func:`write_output_text`).
output_file = _output_type(folder=False)
output_stream_file = _output_type(folder=False, stream=True)
output_folder = _output_type(folder=True)
