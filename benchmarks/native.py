"""Build and run the native references of ``armsmc bench`` (issue 26).

- :func:`paper_loop`: ``paper_loop.c``, a hand-written scalar C loop of the paper's closed
  loop (plain C, ``-O3 -march=native``), one rollout of the paper scenario with given gains;
- :func:`pinocchio_loop`: ``pinocchio_loop.cpp``, the same closed loop of a URDF arm in
  Pinocchio's C++ (``rnea`` law, ``aba`` plant, RK4, ``-O3``), where a C++ compiler and the
  headers of Pinocchio, Eigen and urdfdom are installed (the pip packages ``pin``,
  ``cmeel-eigen``, ``cmeel-urdfdom-headers``).

Independent of armsmc (standard library only). Executables are built once into ``cache``
under a name that is a hash of the source, the compiler and the flags, and reused.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent
C_FLAGS = ("-O3", "-march=native")
#: Pinocchio 4's compile definitions (from its CMake package), without its template
#: instantiation, so that rnea/aba are compiled here with our flags.
PIN_DEFS = (
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
    "-DPINOCCHIO_WITH_URDFDOM", "-DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3",
    "-DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0", "-DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0",
)  # fmt: skip
#: ``-O3`` without ``-march=native``: Pinocchio's shared libraries (the URDF parser) are built
#: for the baseline, and Eigen's alignment must agree with them.
PIN_FLAGS = ("-O3", "-DNDEBUG", "-std=c++17")


def _build(cmd_head: list[str], src: Path, tail: list[str], cache: Path, tag: str) -> Path:
    cc = cmd_head[0]
    ident = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    h = hashlib.sha256("\0".join([src.read_text(), ident, *cmd_head, *tail]).encode())
    exe = Path(cache) / f"{tag}-{h.hexdigest()[:20]}"
    if exe.is_file() and os.access(exe, os.X_OK):
        return exe
    Path(cache).mkdir(parents=True, exist_ok=True)
    tmp = exe.with_name(f".{exe.name}.{os.getpid()}")
    res = subprocess.run([*cmd_head, str(src), "-o", str(tmp), *tail], capture_output=True,
                         text=True, timeout=1800)  # fmt: skip
    if res.returncode != 0:
        raise RuntimeError(f"building {src.name} failed: {res.stderr.strip()[:1500]}")
    os.replace(tmp, exe)
    return exe


def _run(exe: Path, args: list[str]) -> dict:
    out = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f"{exe.name} failed ({out.returncode}): {out.stderr.strip()[:500]}")
    J, med, mn = out.stdout.split()
    return {"J": float(J), "median_ms": float(med), "min_ms": float(mn)}


def paper_loop(
    cache: Path, repeats: int = 15, gains=None, steps: int = 10_000, cc: str | None = None
) -> dict:
    """One rollout of the paper scenario (``steps`` RK4 steps of 1 ms) in the hand-written C
    loop, ``repeats`` times:
    ``{"J", "median_ms", "min_ms", "flags", "compiler"}`` (gains default: Table 1's
    NSMC-EGWO; ``[kp1, kd1, kp2, kd2, Ks, gamma, mu]``)."""
    cc = cc or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler")
    exe = _build([cc, *C_FLAGS], HERE / "paper_loop.c", ["-lm"], cache, "paper_loop")
    args = [str(int(repeats)), str(int(steps))]
    args += [repr(float(g)) for g in gains] if gains is not None else []
    return {**_run(exe, args), "flags": list(C_FLAGS), "compiler": cc}


def cmeel_prefix() -> Path | None:
    """The ``cmeel.prefix`` folder of the installed ``pin`` package, if its headers and
    those of Eigen and urdfdom are there."""
    spec = importlib.util.find_spec("pinocchio")
    if spec is None or not spec.origin:
        return None
    for parent in Path(spec.origin).parents:
        if parent.name == "cmeel.prefix":
            inc = parent / "include"
            need = ("pinocchio/algorithm/aba.hpp", "eigen3/Eigen/Core",
                    "urdfdom_headers/urdf_model/model.h")  # fmt: skip
            return parent if all((inc / p).is_file() for p in need) else None
    return None


def pinocchio_available() -> bool:
    """A C++ compiler and Pinocchio's, Eigen's and urdfdom's headers are installed."""
    return shutil.which("g++") is not None and cmeel_prefix() is not None


def pinocchio_loop(urdf: str, cache: Path, repeats: int = 5) -> dict:
    """One rollout of ``urdf``'s closed loop in Pinocchio's C++ (see ``pinocchio_loop.cpp``):
    ``{"J", "median_ms", "min_ms", "flags"}``. The first build takes minutes (Pinocchio's
    templates); it is cached."""
    prefix = cmeel_prefix()
    cxx = shutil.which("g++")
    if prefix is None or cxx is None:
        raise RuntimeError("needs g++ and the pip packages pin, cmeel-eigen, cmeel-urdfdom-headers")
    inc = prefix / "include"
    dirs = (inc, inc / "eigen3", inc / "urdfdom_headers", inc / "urdfdom")
    head = [cxx, *PIN_FLAGS, *PIN_DEFS, *(f"-I{p}" for p in dirs)]
    lib = prefix / "lib"
    tail = [f"-L{lib}", "-lpinocchio_parsers", "-lpinocchio_default", "-lurdfdom_model",
            f"-Wl,-rpath,{lib}"]  # fmt: skip
    exe = _build(head, HERE / "pinocchio_loop.cpp", tail, cache, "pinocchio_loop")
    return {**_run(exe, [urdf, str(int(repeats))]), "flags": list(PIN_FLAGS)}
