"""CasADi code generation: one RK4 step, the N-step rollout, compile, cache, load.

Stage 3 of the pipeline (``armsmc codegen``). For a :class:`~armsmc.laws.LawSpec`, a horizon
of ``N`` steps and a batch size, :func:`build_functions` makes these CasADi functions:

``armsmc_step(X[8], p[7], arm[5], plant[5], cfg[3], sc[2], u[3]) -> X+[8]``
    One RK4 step of the state ``X = (q1, q2, dq1, dq2, z1, z2, diverged, t_div)`` where
    ``ż = e∘e`` are the quadrature states of the objective (eq. 27); ``sc = [dt, bound]``;
    ``u = [t_k, d1_k, d2_k]`` (time and the disturbance held over the step). After the
    step, if any of ``q, q̇`` is non-finite or above ``bound`` in magnitude (``fabs(x) <
    bound`` is false for NaN), the state is frozen, ``diverged`` latches to 1 and
    ``t_div`` records ``t_k + dt``.
``armsmc_rollout(x0[4], p, arm, plant, cfg, sc, U[3xN]) -> (J, ise[2], diverged, t_div, xN[4])``
    ``fold`` of the step over N steps (MX; the step itself is SX, expanded); ``J =
    sqrt(z1) + sqrt(z2)``, or ``inf`` if the rollout diverged — never NaN for valid
    inputs. A library of a ``nominal_plant`` spec (the closed loop with
    ``B⁻¹ B`` cancelled, :func:`armsmc.laws.nominal_accel`) returns NaN everywhere when
    called with ``plant != arm`` or a finite torque limit, for which it is not valid.
``armsmc_traj(...) -> X[8 x N]``
    The same with every intermediate state (``mapaccum``).
``armsmc_batch(x0, P[7 x n], ...) -> (J[1 x n], ise[2 x n], diverged[1 x n], t_div[1 x n])``
    The rollout mapped over a population, with ``thread`` parallelism inside the C code.
``armsmc_signals(Xs[4 x M], ts[1 x M], p, arm, cfg) -> (tau[2 x M], s[2 x M])``
    Torque and surface at trajectory samples (for CSV files and plots).

The C source is compiled with the system compiler into a cache folder under a name that is
the SHA-256 of the source and the flags, written to a temporary name and renamed; a sidecar
file holds the library's own hash so that a truncated or corrupted library is detected and
rebuilt. Without a compiler (or when a build fails) the CasADi virtual machine runs the
same functions, with one warning.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import BuildError, ParameterError, check_choice
from .io import atomic_write_text, private_cache_dir, read_private_bytes, write_private_bytes
from .laws import N_ARM, N_CFG, N_P, LawSpec, closed_loop

BACKENDS = ("auto", "c", "vm")
#: Compiler flags of every library. ``-fno-semantic-interposition`` lets gcc inline CasADi's
#: small helpers (``casadi_sq``, ``casadi_fabs``, ``casadi_sign``, ``casadi_copy``), which
#: are not ``static`` and would otherwise be called through the PLT in a ``-fPIC`` build
#: (about 15 % of a rollout). No ``-ffast-math`` (it removes the NaN/inf tests of the
#: divergence latch) and no ``-march=native`` (portable, bit-reproducible builds).
CFLAGS = ("-O3", "-fPIC", "-shared", "-pthread", "-fno-semantic-interposition")
N_X = 8


@dataclass(frozen=True)
class BuildKey:
    """What determines one generated library."""

    spec: LawSpec
    n_steps: int
    batch: int = 20
    threads: int = 0  # 0: as many as the machine has (at most the batch size)

    def __post_init__(self) -> None:
        if not isinstance(self.n_steps, int) or self.n_steps < 1:
            raise ParameterError(f"n_steps must be an integer >= 1; got {self.n_steps!r}")
        if not isinstance(self.batch, int) or self.batch < 1:
            raise ParameterError(f"batch must be an integer >= 1; got {self.batch!r}")

    @property
    def n_threads(self) -> int:
        n = self.threads or (os.cpu_count() or 1)
        return max(1, min(n, self.batch))

    @property
    def name(self) -> str:
        return f"armsmc_{self.spec.tag}_n{self.n_steps}_b{self.batch}_t{self.n_threads}"


def step_function(spec: LawSpec) -> ca.Function:
    """The SX function of one RK4 step with quadrature and the divergence latch."""
    cl = closed_loop(spec)
    X = ca.SX.sym("X", N_X)
    sc = ca.SX.sym("sc", 2)
    u = ca.SX.sym("u", 3)
    dt, bound = sc[0], sc[1]
    tk, d = u[0], u[1:3]
    f = ca.Function(
        "f",
        [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d],
        [ca.vertcat(cl.xdot, cl.e * cl.e)],
    )
    args = (cl.p, cl.arm, cl.plant, cl.cfg, d)
    y = X[0:6]
    k1 = f(y[0:4], tk, *args)
    y2 = y + dt / 2 * k1
    k2 = f(y2[0:4], tk + dt / 2, *args)
    y3 = y + dt / 2 * k2
    k3 = f(y3[0:4], tk + dt / 2, *args)
    y4 = y + dt * k3
    k4 = f(y4[0:4], tk + dt, *args)
    ynew = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    flag, tdiv = X[6], X[7]
    inside = 1
    for i in range(4):
        inside = ca.logic_and(inside, ca.fabs(ynew[i]) < bound)
    ok = ca.logic_and(inside, flag == 0)
    newly = ca.logic_and(flag == 0, ca.logic_not(inside))
    Xn = ca.vertcat(
        ca.if_else(ok, ynew, y),
        ca.if_else(ok, 0, 1),
        ca.if_else(newly, tk + dt, tdiv),
    )
    return ca.Function(
        "armsmc_step",
        [X, cl.p, cl.arm, cl.plant, cl.cfg, sc, u],
        [Xn],
        ["X", "p", "arm", "plant", "cfg", "sc", "u"],
        ["Xnext"],
        {"cse": True},
    )


def signals_function(spec: LawSpec) -> ca.Function:
    """SX function ``(x[4], t, p, arm, cfg) -> (τ applied, s)`` at one sample."""
    cl = closed_loop(spec)
    return ca.Function(
        "signals1", [cl.x, cl.t, cl.p, cl.arm, cl.cfg], [cl.tau, cl.s], {"cse": True}
    )


def build_functions(key: BuildKey) -> dict[str, ca.Function]:
    """All CasADi functions of one library (see the module docstring)."""
    step = step_function(key.spec)
    N = key.n_steps
    x0 = ca.MX.sym("x0", 4)
    p = ca.MX.sym("p", N_P)
    arm = ca.MX.sym("arm", N_ARM)
    plant = ca.MX.sym("plant", N_ARM)
    cfg = ca.MX.sym("cfg", N_CFG)
    sc = ca.MX.sym("sc", 2)
    U = ca.MX.sym("U", 3, N)
    X0 = ca.vertcat(x0, ca.MX.zeros(4, 1))
    XN = step.fold(N)(X0, p, arm, plant, cfg, sc, U)
    if key.spec.nominal_plant:
        # The specialised loop is only valid for plant == arm and no torque limit: any
        # other input makes every output NaN (checked once per call, not per step).
        ok = ca.sum1(ca.vertcat(plant != arm, cfg[1:3] != ca.inf)) == 0
        XN = ca.if_else(ok, XN, math.nan)
    J = ca.if_else(XN[6] > 0, ca.inf, ca.sqrt(XN[4]) + ca.sqrt(XN[5]))
    ise = ca.if_else(XN[6] > 0, ca.DM([ca.inf, ca.inf]), XN[4:6])
    ins = [x0, p, arm, plant, cfg, sc, U]
    names = ["x0", "p", "arm", "plant", "cfg", "sc", "U"]
    rollout = ca.Function(
        "armsmc_rollout", ins, [J, ise, XN[6], XN[7], XN[0:4]], names,
        ["J", "ise", "diverged", "t_div", "xN"],
    )  # fmt: skip
    Xall = step.mapaccum(N)(X0, p, arm, plant, cfg, sc, U)
    if key.spec.nominal_plant:
        Xall = ca.if_else(ok, Xall, math.nan)
    traj = ca.Function("armsmc_traj", ins, [Xall], names, ["X"])

    P = ca.MX.sym("P", N_P, key.batch)
    if key.n_threads > 1:
        mapped = rollout.map(key.batch, "thread", key.n_threads)
    else:
        mapped = rollout.map(key.batch, "serial")
    Jb, iseb, divb, tdb, _ = mapped(x0, P, arm, plant, cfg, sc, U)
    batch = ca.Function(
        "armsmc_batch", [x0, P, arm, plant, cfg, sc, U], [Jb, iseb, divb, tdb],
        ["x0", "P", "arm", "plant", "cfg", "sc", "U"], ["J", "ise", "diverged", "t_div"],
    )  # fmt: skip

    sig1 = signals_function(key.spec)
    M = N + 1
    Xs = ca.MX.sym("Xs", 4, M)
    ts = ca.MX.sym("ts", 1, M)
    tau_m, s_m = sig1.map(M, "serial")(Xs, ts, p, arm, cfg)
    signals = ca.Function(
        "armsmc_signals", [Xs, ts, p, arm, cfg], [tau_m, s_m],
        ["Xs", "ts", "p", "arm", "cfg"], ["tau", "s"],
    )  # fmt: skip
    return {
        "armsmc_step": step,
        "armsmc_rollout": rollout,
        "armsmc_traj": traj,
        "armsmc_batch": batch,
        "armsmc_signals": signals,
    }


def generate_source(key: BuildKey) -> str:
    """The C source of one library, as text."""
    fns = build_functions(key)
    with tempfile.TemporaryDirectory(prefix="armsmc-gen-") as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            cg = ca.CodeGenerator(f"{key.name}.c", {"with_header": False})
            for f in fns.values():
                cg.add(f)
            cg.generate()
            text = Path(f"{key.name}.c").read_text(encoding="utf-8")
        finally:
            os.chdir(cwd)
    header = (
        f"/* Generated by armsmc {_version()} with CasADi {ca.__version__}; do not edit.\n"
        f" * law={key.spec.law} reaching={key.spec.reaching} switching={key.spec.switching}\n"
        f" * reference=({key.spec.reference[0]}, {key.spec.reference[1]})\n"
        f" * n_steps={key.n_steps} batch={key.batch} threads={key.n_threads}\n */\n"
    )
    return header + text


def _version() -> str:
    from . import __version__

    return __version__


# --------------------------------------------------------------------------- cache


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
        return lib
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
    return lib


def _load_compiled(source: str) -> tuple[Path, dict[str, ca.Function]]:
    """Compile (or reuse) ``source`` and load its functions. A cached library that does
    not load (a valid file without our functions) is a bad cache entry: it is removed and
    rebuilt once; if that fails too, :class:`BuildError`."""
    path = compile_library(source)
    try:
        return path, {n: ca.external(n, str(path)) for n in _FUNCTION_NAMES}
    except RuntimeError:
        pass
    for bad in (path, path.with_suffix(".sha256")):
        try:
            bad.unlink()
        except OSError:
            pass
    path = compile_library(source)
    try:
        return path, {n: ca.external(n, str(path)) for n in _FUNCTION_NAMES}
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[-1][:300] if str(exc).strip() else ""
        raise BuildError(f"loading the compiled library {path} failed: {first}") from None


# --------------------------------------------------------------------------- library


class Library:
    """The functions of one :class:`BuildKey`, compiled (``backend='c'``) or in the VM.

    Attributes
    ----------
    key : BuildKey
    backend : str
        ``"c"`` or ``"vm"`` (what actually runs).
    path : Path or None
        The compiled library, if any.
    functions : dict
        Name → callable ``casadi.Function``.
    """

    def __init__(self, key: BuildKey, backend: str, functions: dict, path: Path | None):
        self.key = key
        self.backend = backend
        self.functions = functions
        self.path = path
        self._layouts: dict[str, _Layout] = {}
        self._local = threading.local()  # per thread: name -> (buffer, trigger)

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]

    def call(self, name: str, *args) -> list[np.ndarray]:
        """Evaluate function ``name`` on NumPy inputs without converting them to ``DM``.

        The inputs are handed to a ``Function.buffer()`` as memory views (a 2-D input of
        shape ``(rows, cols)`` is copied once into CasADi's column-major order), which
        avoids the per-call conversion cost of ``DM`` (about 1.5 ms for a ``3 x 10000``
        input); the buffer and its work memory are kept per function and thread (up to
        :data:`KEEP_WORK_BYTES`), so that repeated calls do not fault in fresh pages (about
        0.2 ms for a paper rollout).
        Same values as ``self[name](*args)``; safe to call from several threads.

        Parameters
        ----------
        name : str
            One of the library's function names.
        *args : array_like
            One array per input, with the input's number of entries; 2-D arrays must have
            the input's shape.

        Returns
        -------
        list of ndarray
            One array per output, shaped ``(rows, cols)`` like ``numpy.array(DM)``.
        """
        fn = self.functions[name]
        lay = self._layouts.get(name)
        if lay is None:
            lay = self._layouts[name] = _Layout.of(fn)
        if len(args) != len(lay.shape_in):
            raise ParameterError(f"{name} takes {len(lay.shape_in)} inputs; got {len(args)}")
        if lay.work_bytes <= KEEP_WORK_BYTES:  # one buffer per function and thread
            buffers = self._local.__dict__.setdefault("buffers", {})
            if name not in buffers:
                buffers[name] = fn.buffer()
            buf, trigger = buffers[name]
        else:  # a large work vector is not kept alive between calls
            buf, trigger = fn.buffer()
        keep = [lay.column_major(i, a) for i, a in enumerate(args)]
        for i, a in enumerate(keep):
            buf.set_arg(i, memoryview(a))
        outs = [np.empty(r * c) for r, c in lay.shape_out]
        for i, o in enumerate(outs):
            buf.set_res(i, memoryview(o))
        trigger()
        if buf.ret():
            raise BuildError(f"evaluating {name} failed (return flag {buf.ret()})")
        return [o.reshape(c, r).T for o, (r, c) in zip(outs, lay.shape_out, strict=True)]


@dataclass(frozen=True)
class _Layout:
    """Names and dense shapes of a function's inputs and outputs (queried once)."""

    name: str
    names_in: tuple[str, ...]
    shape_in: tuple[tuple[int, int], ...]
    shape_out: tuple[tuple[int, int], ...]
    work_bytes: int

    @classmethod
    def of(cls, fn: ca.Function) -> _Layout:
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ParameterError(f"input {fn.name_in(i)} of {fn.name()} is not dense")
        return cls(
            fn.name(),
            tuple(fn.name_in()),
            tuple((fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())),
            tuple((fn.size1_out(i), fn.size2_out(i)) for i in range(fn.n_out())),
            8 * fn.sz_w() + 8 * fn.sz_iw(),
        )

    def column_major(self, i: int, a) -> np.ndarray:
        """Input ``i`` as a contiguous float array in CasADi's (column-major) order."""
        a = np.asarray(a, dtype=float)
        shape = self.shape_in[i]
        if a.ndim == 2 and min(shape) > 1:
            if a.shape != shape:
                raise ParameterError(
                    f"input {self.names_in[i]} of {self.name} must have shape {shape}; "
                    f"got {a.shape}"
                )
            return np.ascontiguousarray(a.T).ravel()
        if a.size != shape[0] * shape[1]:
            raise ParameterError(
                f"input {self.names_in[i]} of {self.name} needs {shape[0] * shape[1]} "
                f"entries; got {a.size}"
            )
        return np.ascontiguousarray(a).ravel()


#: :meth:`Library.call` keeps a function's buffer (with its work memory) between calls of a
#: thread when the work memory is at most this large (a paper batch of 20 needs ~9 MB).
KEEP_WORK_BYTES = 64 * 2**20

_LIBS: dict[tuple, Library] = {}
_WARNED = False


def load(key: BuildKey, backend: str = "auto") -> Library:
    """Build (or reuse) and load the library for ``key``.

    Parameters
    ----------
    backend : {"auto", "c", "vm"}
        ``auto``: compiled C, falling back to the CasADi VM with one warning when no
        compiler is found or the build fails; ``c``: compiled C or an error; ``vm``: the VM.
    """
    global _WARNED
    check_choice("backend", backend, BACKENDS)
    memo = (key, backend)
    if memo in _LIBS:
        return _LIBS[memo]
    fns = None
    if backend in ("auto", "c"):
        try:
            source = generate_source(key)
            path, fns = _load_compiled(source)
            lib = Library(key, "c", fns, path)
        except BuildError as exc:
            if backend == "c":
                raise
            if not _WARNED:
                warnings.warn(
                    f"{exc}; running the CasADi virtual machine instead (slower)",
                    RuntimeWarning,
                    stacklevel=2,
                )
                _WARNED = True
            fns = None
    if fns is None:
        lib = Library(key, "vm", build_functions(key), None)
    _LIBS[memo] = lib
    return lib


_FUNCTION_NAMES = ("armsmc_step", "armsmc_rollout", "armsmc_traj", "armsmc_batch",
                   "armsmc_signals")  # fmt: skip


# --------------------------------------------------------------------------- generated/


def paper_keys() -> list[BuildKey]:
    """The libraries committed under ``generated/``: the paper scenario's three laws, each
    in its general form (any plant, torque limits) and, where it exists, in the specialised
    form the paper scenario's rollouts run (plant = nominal model, no limit; see
    :meth:`LawSpec.for_rollout`)."""
    from .params import PAPER

    n = PAPER.n_steps
    keys = []
    for c in ("nsmc", "pd", "ctlqr"):
        general = LawSpec.for_scenario(PAPER, c)
        fast = LawSpec.for_rollout(PAPER, c)
        keys += [BuildKey(s, n, batch=20, threads=2) for s in dict.fromkeys([general, fast])]
    return keys


def render_generated() -> dict[str, str]:
    """File name → text of everything ``armsmc codegen`` writes to ``generated/``."""
    files: dict[str, str] = {}
    manifest = {"generator": f"armsmc codegen {_version()} (casadi {ca.__version__})",
                "libraries": []}  # fmt: skip
    for key in paper_keys():
        src = generate_source(key)
        fname = f"paper_{key.spec.tag}.c"
        files[fname] = src
        manifest["libraries"].append(
            {
                "file": fname,
                "law": key.spec.law,
                "reaching": key.spec.reaching,
                "switching": key.spec.switching,
                "reference": list(key.spec.reference),
                "n_steps": key.n_steps,
                "batch": key.batch,
                "threads": key.n_threads,
                "functions": list(_FUNCTION_NAMES),
                "sha256": _sha256(src.encode()),
            }
        )
    files["MANIFEST.json"] = json.dumps(manifest, indent=2) + "\n"
    return files


def write_generated(outdir: Path) -> list[Path]:
    outdir.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in render_generated().items():
        atomic_write_text(outdir / name, text)
        out.append(outdir / name)
    return out


def check_generated(outdir: Path) -> list[str]:
    """Names of files under ``outdir`` that differ from fresh code generation."""
    stale = []
    fresh = render_generated()
    for name, text in fresh.items():
        path = outdir / name
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            stale.append(name)
    if outdir.is_dir():
        stale += sorted(p.name for p in outdir.glob("*.c") if p.name not in fresh)
    return stale


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
