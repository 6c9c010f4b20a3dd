"""``armsmc export --check DIR``: is an export what armsmc makes from its inputs, does it
build with the strict flags, does it pass its golden test, and how fast is it.

:func:`check_export` reads ``DIR/manifest.json`` and finds

- ``edited``: files whose digest differs from the manifest's (a hand edit), or missing;
- ``stale``: files that differ from a fresh export of the inputs the manifest records
  (another armsmc version, a changed arm file, a changed generator); ``golden.csv`` is
  compared number by number (to ``1e-12`` relative), the others byte for byte;
- the host build with ``-std=c99 -Wall -Wextra -Werror -pedantic`` and the golden test,
  with the time per call; the library object's symbols (no writable data, nothing called
  outside ``<math.h>``);
- where the cross tools are installed, the Cortex-M7 code size and the golden test for
  32-bit ARM Linux under QEMU (else the reason they were skipped).

The check passes when nothing is edited or stale, the build and every golden test pass
and the object is clean.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import ArmsmcError, BuildError, ParameterError
from .build import inputs_from_manifest, render, sha256
from .toolchain import armhf_available, cortex_m7_size, golden_run, symbols

#: ``golden.csv`` values agree with a fresh export to this (relative).
GOLDEN_RTOL = 1e-12


@dataclass
class CheckReport:
    """What :func:`check_export` found (see the module docstring)."""

    folder: str
    prefix: str
    precision: str
    edited: list[str] = field(default_factory=list)
    stale: list[str] = field(default_factory=list)
    host: dict = field(default_factory=dict)
    objects: dict = field(default_factory=dict)
    cortex_m7: dict = field(default_factory=dict)
    qemu_arm: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        obj = self.objects
        clean = not obj.get("writable") and not obj.get("foreign") and "error" not in obj
        cross = self.qemu_arm.get("passed", True) and "error" not in self.cortex_m7
        return (not self.edited and not self.stale and bool(self.host.get("passed"))
                and clean and bool(cross))  # fmt: skip

    def to_dict(self) -> dict:
        return {"check": "pass" if self.passed else "fail", "folder": self.folder,
                "prefix": self.prefix, "precision": self.precision, "edited": self.edited,
                "stale": self.stale, "host": self.host, "objects": self.objects,
                "cortex_m7": self.cortex_m7, "qemu_arm": self.qemu_arm}  # fmt: skip


def read_manifest(folder: Path) -> dict:
    """``folder/manifest.json`` (one line if it is missing or not JSON)."""
    path = Path(folder) / "manifest.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{folder} is not an armsmc export (no manifest.json)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{path} cannot be read as JSON: {exc}") from None


def _read(folder: Path, names) -> dict[str, str | None]:
    out = {}
    for name in names:
        try:
            out[name] = (folder / name).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            out[name] = None
    return out


def golden_equal(a: str, b: str, rtol: float = GOLDEN_RTOL) -> bool:
    """Whether two ``golden.csv`` texts have the same header and rows, numbers equal to
    ``rtol`` (``|x − y| <= rtol (1 + |y|)``)."""
    la, lb = a.splitlines(), b.splitlines()
    if not la or not lb or la[0] != lb[0] or len(la) != len(lb):
        return False
    try:
        x = np.array([[float(v) for v in line.split(",")] for line in la[1:]])
        y = np.array([[float(v) for v in line.split(",")] for line in lb[1:]])
    except ValueError:
        return False
    if x.shape != y.shape:
        return False
    return bool(np.all(np.abs(x - y) <= rtol * (1 + np.abs(y))))


def _host(files: dict[str, str], prefix: str) -> dict:
    try:
        run = golden_run(files, prefix, time=True)
    except ArmsmcError as exc:
        return {"passed": False, "error": str(exc)}
    last = [ln for ln in run.output.splitlines() if ln.startswith(("golden:", "time per"))]
    return {"passed": run.passed, "worst": run.worst, "ns_per_call": run.ns_per_call,
            "command": " ".join(run.command), "summary": last,
            **({} if run.passed else {"output": run.output[-2000:]})}  # fmt: skip


def _qemu(files: dict[str, str], prefix: str) -> dict:
    why = armhf_available()
    if why:
        return {"skipped": why}
    try:
        run = golden_run(files, prefix, cross=True)
    except ArmsmcError as exc:
        return {"passed": False, "error": str(exc)}
    return {"passed": run.passed, "worst": run.worst, "command": " ".join(run.command),
            **({} if run.passed else {"output": run.output[-2000:]})}  # fmt: skip


def check_export(folder: str | Path, *, cross: bool = True) -> CheckReport:
    """Check the export in ``folder`` (module docstring); ``cross=False`` skips the ARM
    targets."""
    from ..codegen import compiler

    folder = Path(folder)
    man = read_manifest(folder)
    if compiler() is None:
        raise BuildError("--check builds the export: no C compiler found (tried $CC, cc, gcc, "
                         "clang)")  # fmt: skip
    listed = man.get("files")
    if not isinstance(listed, dict) or not listed:
        raise ParameterError(f"{folder}/manifest.json lists no files")
    inp = inputs_from_manifest(man)
    rep = CheckReport(str(folder), inp.prefix, inp.precision)
    have = _read(folder, listed)
    rep.edited = sorted(k for k, v in have.items() if v is None or sha256(v) != listed[k])
    fresh = render(inp, man.get("measured")).files
    for name in sorted(set(fresh) | set(listed)):
        old, new = have.get(name), fresh.get(name)
        if old is None or new is None:
            rep.stale.append(name)
        elif name == "golden.csv":
            if not golden_equal(old, new):
                rep.stale.append(name)
        elif old != new:
            rep.stale.append(name)
    files = {k: v for k, v in have.items() if v is not None}
    rep.host = _host(files, inp.prefix)
    rep.objects = symbols(files, inp.prefix) if f"{inp.prefix}.c" in files else {}
    if cross:
        rep.cortex_m7 = cortex_m7_size(files, inp.prefix)
        rep.qemu_arm = _qemu(files, inp.prefix)
    return rep
