"""Compilers for an export: the host's (build, run the golden test, time it, look at the
object's symbols) and, where installed, a Cortex-M7 cross compiler (code size) and 32-bit
ARM Linux under QEMU (the golden test again).

Every tool is started with an argument list, never through a shell, in a temporary folder
with copies of the export's files; nothing is written into the export folder.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import BuildError
from ..codegen import compiler
from .render import STRICT_FLAGS

#: Host build of the golden test.
HOST_FLAGS = ("-O2", *STRICT_FLAGS)
#: Cortex-M7 (issue: size only — a bare-metal target cannot read the CSV).
M7_CC = "arm-none-eabi-gcc"
M7_FLAGS = ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb", "-Os",
            *STRICT_FLAGS)  # fmt: skip
#: 32-bit ARM Linux (hard float), run under QEMU's user mode.
ARMHF_CC, QEMU = "arm-linux-gnueabihf-gcc", "qemu-arm"
#: Symbols the library may call: C99's <math.h> (and what compilers emit for it).
MATH = frozenset(
    "sin cos tan asin acos atan atan2 sinh cosh tanh exp expm1 log log1p sqrt pow fabs floor "
    "ceil fmod hypot copysign erf fmin fmax".split()
)
#: Calls a compiler may emit for plain C: array initialisers (even in freestanding code),
#: and GCC's merge of ``sin(x)`` and ``cos(x)`` into glibc's ``sincos``.
COMPILER_SUPPORT = frozenset(("memset", "memcpy", "memmove", "sincos", "sincosf"))
_TIMEOUT = 300


def _math(sym: str) -> bool:
    return sym in MATH or (sym.endswith("f") and sym[:-1] in MATH)


@dataclass
class Run:
    """One run of the golden test: whether it passed, the worst relative errors (torque,
    reference, state), the time per call [ns] when asked, and its output."""

    passed: bool
    worst: tuple[float, float, float] | None
    ns_per_call: float | None
    output: str
    command: list[str] = field(default_factory=list)


def _run(cmd: list[str], cwd: Path, what: str) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=_TIMEOUT)
    except (OSError, subprocess.SubprocessError) as exc:
        raise BuildError(f"{what}: {exc}") from None


def compiler_name(cc: str) -> str:
    """The compiler's first ``--version`` line, shortened (``gcc 12.2.0``)."""
    res = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    first = (res.stdout.splitlines() or [cc])[0]
    versions = re.findall(r"\b\d+\.\d+\.\d+\b", first)
    name = Path(first.split()[0]).name if first.split() else cc
    return f"{name} {versions[-1]}" if versions else first[:60]


def _stage(files: dict[str, str], tmp: Path) -> None:
    for name, text in files.items():
        (tmp / name).write_text(text, encoding="utf-8")


def _parse(out: str) -> tuple[tuple[float, float, float] | None, float | None]:
    worst = ns = None
    for line in out.splitlines():
        if line.startswith("worst "):
            worst = tuple(float(x) for x in line.split()[1:4])
        m = re.match(r"time per call: \S+ ([0-9.eE+-]+) ns", line)
        if m:
            ns = float(m.group(1))
    return worst, ns


def golden_run(files: dict[str, str], prefix: str, *, cc: str | None = None, time: bool = False,
               defines: tuple[str, ...] = (), cross: bool = False) -> Run:  # fmt: skip
    """Compile the library and ``test_golden.c`` of ``files`` with the strict flags and run
    the test on ``golden.csv`` (``cross``: for 32-bit ARM Linux, statically, under QEMU).

    Raises
    ------
    BuildError
        No compiler, or the code does not compile with ``-Werror`` (the message has the
        compiler's first lines).
    """
    cc = ARMHF_CC if cross else (cc or compiler())
    if cc is None or shutil.which(cc) is None:
        raise BuildError("no C compiler found (tried $CC, cc, gcc, clang)")
    with tempfile.TemporaryDirectory(prefix="armsmc-export-") as name:
        tmp = Path(name)
        _stage(files, tmp)
        exe = "test_golden"
        flags = [*HOST_FLAGS, *(f"-D{d}" for d in defines)] + (["-static"] if cross else [])
        cmd = [cc, *flags, f"{prefix}.c", "test_golden.c", "-lm", "-o", exe]
        res = _run(cmd, tmp, "compiling the export")
        if res.returncode != 0:
            raise BuildError(f"the export does not compile with {' '.join(cmd[:-4])}: "
                             f"{res.stderr.strip()[:1500]}")  # fmt: skip
        run = [QEMU, f"./{exe}"] if cross else [f"./{exe}"]
        run += ["golden.csv"] + (["--time"] if time else [])
        res = _run(run, tmp, "running the golden test")
        out = res.stdout + res.stderr
        worst, ns = _parse(res.stdout)
        return Run(res.returncode == 0 and "PASS" in res.stdout, worst, ns, out, cmd)


def symbols(files: dict[str, str], prefix: str, cc: str | None = None) -> dict:
    """What the library's object defines and needs (``nm``): ``writable`` (data, bss or
    common symbols — there must be none), ``undefined`` (what it calls) and ``foreign``
    (calls outside ``<math.h>``); ``None`` without ``nm``."""
    cc = cc or compiler()
    nm = shutil.which("nm")
    if cc is None or nm is None:
        return {"skipped": "no compiler or no nm"}
    with tempfile.TemporaryDirectory(prefix="armsmc-export-") as name:
        tmp = Path(name)
        _stage({k: v for k, v in files.items() if k.startswith(prefix)}, tmp)
        res = _run([cc, *HOST_FLAGS, "-c", f"{prefix}.c", "-o", "lib.o"], tmp, "compiling")
        if res.returncode != 0:
            return {"error": res.stderr.strip()[:500]}
        out = _run([nm, "lib.o"], tmp, "nm").stdout
    writable, undefined, defined = [], [], []
    for line in out.splitlines():
        parts = line.split()
        kind, sym = (parts[-2], parts[-1]) if len(parts) >= 2 else ("", "")
        if kind in "DdBbCcGgSs" and kind:
            writable.append(sym)
        elif kind == "U":
            undefined.append(sym)
        elif kind.isupper():
            defined.append(sym)
    foreign = [s for s in undefined if not _math(s) and s not in COMPILER_SUPPORT]
    return {"writable": writable, "undefined": sorted(undefined), "foreign": foreign,
            "defined": sorted(defined)}  # fmt: skip


def cortex_m7_size(files: dict[str, str], prefix: str) -> dict:
    """Code size of the library for a Cortex-M7 (``arm-none-eabi-gcc``, ``-Os``, hard
    float): ``text``, ``data``, ``bss`` bytes, or why it was skipped."""
    cc = shutil.which(M7_CC)
    size = shutil.which("arm-none-eabi-size")
    if cc is None or size is None:
        return {"skipped": f"{M7_CC} not found (Debian: apt-get install gcc-arm-none-eabi)"}
    with tempfile.TemporaryDirectory(prefix="armsmc-export-") as name:
        tmp = Path(name)
        _stage({k: v for k, v in files.items() if k.startswith(prefix)}, tmp)
        res = _run([cc, *M7_FLAGS, "-c", f"{prefix}.c", "-o", "lib.o"], tmp, M7_CC)
        if res.returncode != 0:
            return {"error": res.stderr.strip()[:1500], "flags": " ".join(M7_FLAGS)}
        out = _run([size, "lib.o"], tmp, "arm-none-eabi-size").stdout.splitlines()
    nums = out[-1].split() if out else []
    try:
        text, data, bss = (int(x) for x in nums[:3])
    except ValueError:
        return {"error": f"cannot read the output of arm-none-eabi-size: {out!r:.200}"}
    return {"text": text, "data": data, "bss": bss, "flags": " ".join(M7_FLAGS),
            "compiler": compiler_name(cc)}  # fmt: skip


def armhf_available() -> str | None:
    """Why the 32-bit ARM Linux test cannot run (None: it can)."""
    missing = [t for t in (ARMHF_CC, QEMU) if shutil.which(t) is None]
    if missing:
        return (f"{' and '.join(missing)} not found (Debian: apt-get install "
                "gcc-arm-linux-gnueabihf qemu-user)")  # fmt: skip
    return None
