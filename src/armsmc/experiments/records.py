"""The results files of campaigns and tuner comparisons: append-only JSON Lines.

One JSON object per finished task, appended, flushed and fsynced as the task finishes
(:class:`_Store`, which holds an exclusive lock on the file for the whole session); a torn
last line (a kill while writing) is cut off and its task done again; any other bad line is
an error naming it. The files of a campaign folder must be regular files (a symbolic link is
never followed). :func:`duplicates` finds tasks recorded more than once.
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..errors import ArmsmcError
from ..io import try_lock


class CampaignError(ArmsmcError, ValueError):
    """A campaign cannot start or continue as asked (bad results file, other settings)."""


RUN_FORMAT = "armsmc.campaign.run/1"


ROBUSTNESS_FORMAT = "armsmc.campaign.robustness/1"


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _inf(v: float | None) -> float:
    return math.inf if v is None else float(v)


def _run_key(line: Mapping[str, Any]) -> tuple[str, str, int, str]:
    return (line["variant"], line["optimizer"], line["seed"], line["settings"])


def _rob_key(line: Mapping[str, Any]) -> tuple:
    return (*_run_key(line), line["mc"])


#: Fields every record of a results file has (besides ``format``).
_REQUIRED = {
    RUN_FORMAT: ("variant", "optimizer", "seed", "settings", "J", "initial_J", "gains",
                 "history", "nfev", "wall_time"),
    ROBUSTNESS_FORMAT: ("variant", "optimizer", "seed", "settings", "mc", "J", "wall_time"),
    "armsmc.tuners.run/1": ("tuner", "seed", "J", "gains", "history", "nfev_history",
                            "wall_time"),
}  # fmt: skip


def _parse_lines(path: Path, data: bytes, fmt: str) -> list[dict[str, Any]]:
    out = []
    for i, raw in enumerate(data.splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            obj = None
        ok = isinstance(obj, dict) and obj.get("format") == fmt
        ok = ok and all(k in obj for k in _REQUIRED[fmt])
        if not ok:
            raise CampaignError(
                f"{path} line {i} is not a {fmt} record; repair or delete the file (a torn "
                "last line is repaired automatically, other lines are not)"
            )
        out.append(obj)
    return out


#: The files of a campaign folder: each must be a regular file (not a symbolic link, device
#: or FIFO) or not exist yet.
RESULTS_FILES = ("runs.jsonl", "robustness.jsonl", "campaign.json", "summary.json",
                 "README.md", "convergence.png", "robustness.png")  # fmt: skip


def _check_regular(path: Path) -> bool:
    """Whether ``path`` exists (False: it does not); raises :class:`CampaignError` when it is
    anything but a regular file (a symbolic link included: it is never followed)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise CampaignError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        what = "a symbolic link" if stat.S_ISLNK(st.st_mode) else "not a regular file"
        raise CampaignError(
            f"{path} is {what}; the results files of a campaign must be regular files in its "
            "folder (move it away, or use another --name)"
        )
    return True


def check_results_files(folder: str | Path) -> None:
    """Refuse (:class:`CampaignError`) a campaign folder with a file of
    :data:`RESULTS_FILES` that is not a regular file; nothing is changed."""
    for name in RESULTS_FILES:
        _check_regular(Path(folder) / name)


def read_jsonl(path: str | Path, fmt: str = RUN_FORMAT) -> tuple[list[dict[str, Any]], int]:
    """Read a results file without changing it: ``(records, bytes of a torn last line)``.

    A last line without its newline is a write that a kill interrupted; it is not returned.
    A symbolic link or another non-regular file is refused (:class:`CampaignError`).
    """
    path = Path(path)
    if not _check_regular(path):
        return [], 0
    data = path.read_bytes()
    cut = data.rfind(b"\n") + 1
    return _parse_lines(path, data[:cut], fmt), len(data) - cut


class _Store:
    """An append-only JSON Lines file owned by one campaign process (``flock``)."""

    def __init__(self, path: Path, fmt: str):
        self.path, self.fmt = path, fmt
        self.fh: Any = None
        self.repaired = 0

    def open(self) -> list[dict[str, Any]]:
        """Lock the file, cut off a torn last line, and return its records."""
        _check_regular(self.path)
        # O_NOFOLLOW: a symbolic link put there since the check is not followed either.
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
        try:
            fd = os.open(self.path, flags, 0o666)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                _check_regular(self.path)  # raises: a symbolic link
            raise CampaignError(f"cannot open {self.path}: {exc.strerror or exc}") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise CampaignError(
                f"{self.path} is not a regular file; the results files of a campaign must be "
                "regular files in its folder (move it away, or use another --name)"
            )
        self.fh = open(fd, "a+b")  # noqa: SIM115 - held for the whole session
        if not try_lock(self.fh.fileno()):
            self.fh.close()
            self.fh = None
            raise CampaignError(
                f"{self.path} is in use by another 'armsmc campaign'; wait for it to finish "
                "or use another --name"
            ) from None
        self.fh.seek(0)
        data = self.fh.read()
        cut = data.rfind(b"\n") + 1
        records = _parse_lines(self.path, data[:cut], self.fmt)
        if cut < len(data):
            self.repaired = len(data) - cut
            self.fh.truncate(cut)
            self.fh.flush()
            os.fsync(self.fh.fileno())
        return records

    def append(self, record: Mapping[str, Any]) -> None:
        line = json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n"
        self.fh.write(line.encode("utf-8"))
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()  # releases the lock
            self.fh = None


def _index(records: list[dict[str, Any]], key: Callable) -> dict[tuple, dict[str, Any]]:
    out: dict[tuple, dict[str, Any]] = {}
    for r in records:
        out.setdefault(key(r), r)  # the first record of a key wins
    return out


#: Fields of a record that may differ between two computations of one task (timing).
_TIMING = ("wall_time",)


def duplicates(records: list[dict[str, Any]], key: Callable, name: str) -> tuple[list, list]:
    """``(repeated, conflicting)``: one message per task recorded more than once in the
    results file ``name``, with the same results (timing aside) or with different ones."""
    seen: dict[tuple, list[dict[str, Any]]] = {}
    for r in records:
        seen.setdefault(key(r), []).append(r)
    repeated, conflicting = [], []
    for k, group in seen.items():
        if len(group) < 2:
            continue
        first = {f: v for f, v in group[0].items() if f not in _TIMING}
        same = all({f: v for f, v in r.items() if f not in _TIMING} == first for r in group)
        what = f"{name} records run {'/'.join(str(p) for p in k[:3])} {len(group)} times"
        if same:
            repeated.append(f"{what} (the same results)")
        else:
            conflicting.append(f"{what} with different results")
    return repeated, conflicting
