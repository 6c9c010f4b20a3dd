"""CasADi code generation: one RK4 step, a compiled loop over it, compile, cache, load.

Stage 3 of the pipeline (``armsmc codegen``). For a :class:`~armsmc.control.laws.LawSpec`,
:func:`build_functions` makes two CasADi SX functions, and :func:`generate_source` writes
them as C together with a small driver (:data:`armsmc.sim.driver.DRIVER_C`) that loops over them:

``armsmc_step(X, p, arm, plant, cfg, sc, u) -> X+``
    One RK4 step of the state ``X = (q, q̇, z, diverged, t_div)`` (:class:`StateLayout`;
    ``2n + n + 2`` entries for ``n`` joints) where ``ż = e∘e`` are the quadrature states of
    the objective (eq. 27); ``sc = [dt, bound]``; ``u = [t_k, d_k]`` (time and the
    disturbance held over the step). After the step, if any of ``q, q̇`` is above ``bound``
    in magnitude, or any value the step computed is not finite (the new state, the
    quadrature, the torque before the limit), the state is frozen, ``diverged`` latches to 1
    and ``t_div`` records ``t_k + dt``.
``armsmc_signals1(x, t, p, arm, cfg) -> (tau, s)``
    Applied torque and surface at one sample (for CSV files and plots).
``armsmc_run``, ``armsmc_run_batch``, ``armsmc_signals_n`` (the driver, plain C)
    ``N`` steps from ``x0`` (optionally writing every state), the same for each column of a
    population on POSIX threads, and the signals at ``M`` samples. ``N``, the population and
    the thread count are arguments, so neither the source nor the memory of a run grows with
    the horizon (beyond the trajectory a caller asks for). ``J = Σ sqrt(z_i)``, or ``inf`` if
    the rollout diverged — never NaN for valid inputs. A library of a ``nominal_plant`` spec
    (the closed loop with ``B⁻¹ B`` cancelled, :func:`armsmc.control.laws.nominal_accel`) returns
    NaN
    everywhere when called with ``plant != arm`` or a finite torque limit, for which it is
    not valid. Python calls the driver through ``ctypes`` (:meth:`Library.call`) and the two
    CasADi functions through ``casadi.external``.

The C source is compiled with the system compiler into a cache folder under a name that is
the SHA-256 of the source and the flags, written to a temporary name and renamed; a sidecar
file holds the library's own hash so that a truncated or corrupted library is detected and
rebuilt. Without a compiler (or when a build fails) the CasADi virtual machine runs the
same loops (``fold``, ``mapaccum``, ``map`` of the step, built per horizon), with one
warning.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from ..control.laws import LawSpec, closed_loop
from ..errors import BuildError, ParameterError, check_choice
from .build import (  # noqa: F401  (re-exported: the compiler and the cache are build's)
    CFLAGS,
    _compiler_id,
    _ptr,
    _sha256,
    _valid,
    compile_library,
    compiler,
    library_path,
)
from .driver import driver_source
from .integrators import FIXED_STEP
from .integrators import integrator as integrator_object

BACKENDS = ("auto", "c", "vm")
#: How a population runs in C (:meth:`Library.call`): the lanes of :mod:`armsmc.sim.lanes`
#: (``exact``: bit-identical to the scalar loop; ``vector``: libmvec) or the scalar loop.
LANE_MODES = ("exact", "vector", "off")


@dataclass(frozen=True)
class BuildKey:
    """What determines one generated library: the closed loop's structure and the integrator.

    The number of steps, the population size and the thread count are inputs of the
    compiled loop (:data:`armsmc.sim.driver.DRIVER_C`), so one library serves every horizon and
    batch.
    ``sensitivities`` adds the forward sensitivities of the step with respect to the gains
    and the loop that carries them (:func:`sensitivity_step_function`); it is a library of
    its own, so the plain rollout does not pay for it.
    """

    spec: LawSpec
    sensitivities: bool = False
    integrator: str = "rk4"

    def __post_init__(self) -> None:
        if not isinstance(self.spec, LawSpec):
            raise ParameterError(f"BuildKey.spec must be a LawSpec; got {self.spec!r:.80}")
        if not isinstance(self.sensitivities, bool):
            raise ParameterError("BuildKey.sensitivities must be True or False")
        check_choice("BuildKey.integrator", self.integrator, FIXED_STEP)

    @property
    def name(self) -> str:
        return f"armsmc_{self.spec.tag}" + ("_sens" if self.sensitivities else "")


@dataclass(frozen=True)
class StateLayout:
    """Positions in the integrator state ``X = (q, q̇, z, diverged, t_div, extra)``.

    ``z`` are the quadrature states of the objective (one per joint, ``ż = e∘e``);
    ``extra`` the law's own states (:attr:`xc`, e.g. super-twisting's ``v``) and, for a
    held (sampled-data) law, the held torque (:attr:`tau_h`) and the step counter within
    the control period (:attr:`counter`). The sizes come from the closed loop, never from
    literal positions; the compiled driver reads only the fixed part before ``extra``.
    """

    n_joints: int
    n_c: int = 0
    held: bool = False

    @property
    def n_x(self) -> int:  # physical state (q, q̇)
        return 2 * self.n_joints

    @property
    def z(self) -> slice:
        return slice(self.n_x, self.n_x + self.n_joints)

    @property
    def flag(self) -> int:
        return self.n_x + self.n_joints

    @property
    def t_div(self) -> int:
        return self.flag + 1

    @property
    def xc(self) -> slice:
        return slice(self.t_div + 1, self.t_div + 1 + self.n_c)

    @property
    def tau_h(self) -> slice:
        start = self.xc.stop
        return slice(start, start + (self.n_joints if self.held else 0))

    @property
    def counter(self) -> int | None:
        return self.tau_h.stop if self.held else None

    @property
    def size(self) -> int:
        return self.tau_h.stop + (1 if self.held else 0)

    @property
    def n_signal(self) -> int:
        """The size of the state the signals function takes: ``(q, q̇, xc)``."""
        return self.n_x + self.n_c


def _finite(v: ca.SX) -> ca.SX:
    """1 where every entry of ``v`` is finite (``|v| < inf`` is false for NaN and ±inf)."""
    ok = 1
    for i in range(v.numel()):
        ok = ca.logic_and(ok, ca.fabs(v[i]) < ca.inf)
    return ok


def state_layout(spec: LawSpec) -> StateLayout:
    """The :class:`StateLayout` of a closed loop."""
    return StateLayout(spec.n, spec.law_object.states * spec.n, spec.held)


def step_function(spec: LawSpec, integrator: str = "rk4") -> ca.Function:
    """The SX function of one integrator step with quadrature and the divergence latch.

    The step latches divergence (and freezes the state) when any of ``q, q̇`` leaves the
    bound, or when any value the step computed is not finite: the new state and quadrature,
    and — where the plant is simulated from the torque — the torque before the limit at each
    stage (a NaN torque would otherwise be clipped to a finite one).

    A held (sampled-data) law is evaluated once per step at the start of the step, from
    the state then; at the first step of each control period (the counter at 0) its torque
    replaces the held one and its own states advance by one period (explicit Euler, ``T =
    steps × dt``); every stage of the step then applies the held torque.
    """
    cl = closed_loop(spec)
    n = cl.e.numel()
    lay = state_layout(spec)
    X = ca.SX.sym("X", lay.size)
    sc = ca.SX.sym("sc", 3 if spec.held else 2)
    u = ca.SX.sym("u", 1 + n)
    dt, bound = sc[0], sc[1]
    tk, d = u[0], u[1 : 1 + n]
    nx, nq = lay.n_x, lay.flag  # (q, q̇) and (q, q̇, z)
    method = integrator_object(integrator)
    flag, tdiv = X[lay.flag], X[lay.t_div]
    args = [cl.p, cl.arm, cl.plant, cl.cfg, d]
    if spec.held:
        return _held_step(cl, lay, X, sc, u, method)
    outs = [ca.vertcat(cl.xdot, cl.e * cl.e, cl.xc_dot)]
    if not spec.nominal_plant:
        outs.append(cl.tau_raw)
    f = ca.Function("f", [cl.x, cl.xc, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d], outs)
    # y = (q, q̇, z, xc): the integrated part of X
    y = ca.vertcat(X[0:nq], X[lay.xc])

    def rhs(yy, t):
        return f.call([yy[0:nx], yy[nq:], t, *args])  # a list of outputs, whatever their number

    ynew, stages = method.step(rhs, y, tk, dt)
    inside = 1
    for i in range(nx):
        inside = ca.logic_and(inside, ca.fabs(ynew[i]) < bound)
    inside = ca.logic_and(inside, _finite(ynew[nx:]))
    if not spec.nominal_plant:
        for k in stages:
            inside = ca.logic_and(inside, _finite(k[1]))
    ok = ca.logic_and(inside, flag == 0)
    newly = ca.logic_and(flag == 0, ca.logic_not(inside))
    Xn = ca.vertcat(
        ca.if_else(ok, ynew[0:nq], y[0:nq]),
        ca.if_else(ok, 0, 1),
        ca.if_else(newly, tk + dt, tdiv),
        ca.if_else(ok, ynew[nq:], y[nq:]),
    )
    return ca.Function(
        "armsmc_step",
        [X, cl.p, cl.arm, cl.plant, cl.cfg, sc, u],
        [Xn],
        ["X", "p", "arm", "plant", "cfg", "sc", "u"],
        ["Xnext"],
        {"cse": True},
    )


def _held_step(cl, lay: StateLayout, X, sc, u, method) -> ca.Function:
    """The step of a held law (see :func:`step_function`)."""
    n = lay.n_joints
    dt, bound, hold = sc[0], sc[1], sc[2]
    tk, d = u[0], u[1 : 1 + n]
    nx, nq = lay.n_x, lay.flag
    flag, tdiv = X[lay.flag], X[lay.t_div]
    x, xc, th, count = X[0:nx], X[lay.xc], X[lay.tau_h], X[lay.counter]
    law = ca.Function("law", [cl.x, cl.xc, cl.t, cl.p, cl.arm, cl.cfg], [cl.tau_raw, cl.xc_dot])
    tau_k, xc_dot_k = law.call([x, xc, tk, cl.p, cl.arm, cl.cfg])
    sample = count == 0
    tau_use = ca.if_else(sample, tau_k, th)
    xc_new = ca.if_else(sample, xc + hold * dt * xc_dot_k, xc)
    f = ca.Function("f", [cl.x, cl.tau_h, cl.t, cl.plant, cl.cfg, cl.d],
                    [ca.vertcat(cl.xdot_held, cl.e * cl.e)])  # fmt: skip
    y = X[0:nq]

    def rhs(yy, t):
        return f.call([yy[0:nx], tau_use, t, cl.plant, cl.cfg, d])

    ynew, _ = method.step(rhs, y, tk, dt)
    inside = 1
    for i in range(nx):
        inside = ca.logic_and(inside, ca.fabs(ynew[i]) < bound)
    inside = ca.logic_and(inside, _finite(ca.vertcat(ynew[nx:], tau_use, xc_new)))
    ok = ca.logic_and(inside, flag == 0)
    newly = ca.logic_and(flag == 0, ca.logic_not(inside))
    nxt = count + 1
    Xn = ca.vertcat(
        ca.if_else(ok, ynew, y),
        ca.if_else(ok, 0, 1),
        ca.if_else(newly, tk + dt, tdiv),
        ca.if_else(ok, xc_new, xc),
        ca.if_else(ok, tau_use, th),
        ca.if_else(nxt >= hold, 0, nxt),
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
    """SX function ``armsmc_signals1(x, t, p, arm, cfg) -> (τ applied, s, q_d, q̇_d)`` at
    one sample (``x = (q, q̇, xc)``: the law's own states after the arm's). For a held law
    ``τ`` is the law's at the sample, not the held torque (that is a state of the step)."""
    cl = closed_loop(spec)
    return ca.Function(
        "armsmc_signals1",
        [ca.vertcat(cl.x, cl.xc), cl.t, cl.p, cl.arm, cl.cfg],
        [cl.tau, cl.s, cl.ref.qd, cl.ref.dqd],
        ["x", "t", "p", "arm", "cfg"],
        ["tau", "s", "qd", "dqd"],
        {"cse": True},
    )


@lru_cache(maxsize=32)
def build_functions(key: BuildKey) -> dict[str, ca.Function]:
    """The CasADi functions of one library: ``armsmc_step`` and ``armsmc_signals1``.

    Neither depends on the horizon: the loops over steps, wolves and samples are the
    compiled driver's (:data:`armsmc.sim.driver.DRIVER_C`), or :meth:`Library.vm_functions` in the
    VM.
    """
    fns = {
        "armsmc_step": step_function(key.spec, key.integrator),
        "armsmc_signals1": signals_function(key.spec),
    }
    if key.sensitivities:
        fns["armsmc_step_sens"] = sensitivity_step_function(fns["armsmc_step"])
    return fns


def sensitivity_step_function(step: ca.Function) -> ca.Function:
    """``armsmc_step_sens(X, S, p, arm, plant, cfg, sc, u) -> (X+, S+)``: the step and its
    forward sensitivities ``S = ∂X/∂p`` (``n_X x n_p``), ``S+ = ∂F/∂X S + ∂F/∂p``, by
    CasADi's forward-mode AD of the SX step (``jtimes`` with ``n_p`` directions).

    It is the exact derivative of the discrete map where the map is differentiable: the
    branch of each ``if_else`` (divergence latch) and the side of each ``sign``/``fabs``
    taken at the current point are held, so with ``sign`` switching a step whose ``s``
    changes sign between stages contributes the derivative of one side only; ``|e|^(μ−1)``
    has no derivative in μ at ``e = 0`` exactly (log 0).
    """
    names = step.name_in()
    syms = [ca.SX.sym(n, step.sparsity_in(i)) for i, n in enumerate(names)]
    X, p = syms[0], syms[1]
    (Xn,) = step.call(syms)
    S = ca.SX.sym("S", X.numel(), p.numel())
    seed = ca.vertcat(S, ca.SX.eye(p.numel()))
    Sn = ca.jtimes(Xn, ca.vertcat(X, p), seed)
    return ca.Function(
        "armsmc_step_sens",
        [X, S, *syms[1:]],
        [Xn, Sn],
        ["X", "S", *names[1:]],
        ["Xnext", "Snext"],
        {"cse": True},
    )


def generate_source(key: BuildKey) -> str:
    """The C source of one library, as text: CasADi's generated functions and the driver."""
    fns = build_functions(key)
    name = key.name
    with tempfile.TemporaryDirectory(prefix="armsmc-gen-") as tmp:
        # written into the temporary folder by its prefix: the working directory never
        # changes (relative arm files, and other threads, keep their meaning)
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in fns.values():
            cg.add(f)
        text = Path(cg.generate(tmp + os.sep)).read_text(encoding="utf-8")
    # No user text in the C, comments included: the reference is named by a digest of its
    # canonical text (the expressions themselves are in MANIFEST.json and in the scenario).
    ref_digest = _sha256("\n".join(key.spec.reference).encode())[:16]
    header = (
        f"/* Generated by armsmc {_version()} with CasADi {ca.__version__}; do not edit.\n"
        f" * law={key.spec.law} reaching={key.spec.reaching} switching={key.spec.switching}"
        f" nominal_plant={int(key.spec.nominal_plant)}\n"
        f" * reference sha256[:16]={ref_digest}\n"
        " * The number of steps, the population and the threads are run-time inputs.\n */\n"
    )
    return (
        header
        + text
        + driver_source(fns, nominal=key.spec.nominal_plant, sensitivities=key.sensitivities)
    )


def strip_comments(source: str) -> str:
    """``source`` (C) without its comments (``/* … */`` and ``// …``; string and character
    literals are kept as they are), each comment replaced by one space."""
    out, i, n = [], 0, len(source)
    while i < n:
        c = source[i]
        if c in "\"'":
            j = i + 1
            while j < n and source[j] != c:
                j += 2 if source[j] == "\\" else 1
            out.append(source[i : j + 1])
            i = j + 1
        elif source.startswith("/*", i):
            j = source.find("*/", i + 2)
            i = n if j < 0 else j + 2
            out.append(" ")
        elif source.startswith("//", i):
            j = source.find("\n", i)
            i = n if j < 0 else j
            out.append(" ")
        else:
            j = i
            while j < n and source[j] not in "\"'/":
                j += 1
            if j == i:  # a lone '/'
                j += 1
            out.append(source[i:j])
            i = j
    return "".join(out)


def code_fingerprint(source: str) -> str:
    """SHA-256 (16 hex digits) of generated C without its comments: it changes when the code
    does, not when the header's words do."""
    return _sha256(strip_comments(source).encode())[:16]


def _version() -> str:
    from .. import __version__

    return __version__


def _load_compiled(source: str, names: tuple[str, ...] = ()) -> tuple[Path, dict[str, ca.Function]]:
    """Compile (or reuse) ``source`` and load its functions. A cached library that does
    not load (a valid file without our functions) is a bad cache entry: it is removed and
    rebuilt once; if that fails too, :class:`BuildError`."""
    names = names or _FUNCTION_NAMES
    path = compile_library(source)
    try:
        return path, {n: ca.external(n, str(path)) for n in names}
    except RuntimeError:
        pass
    for bad in (path, path.with_suffix(".sha256")):
        try:
            bad.unlink()
        except OSError:
            pass
    path = compile_library(source)
    try:
        return path, {n: ca.external(n, str(path)) for n in names}
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[-1][:300] if str(exc).strip() else ""
        raise BuildError(f"loading the compiled library {path} failed: {first}") from None


# --------------------------------------------------------------------------- library

#: Names :meth:`Library.call` takes, with the inputs of each (``U`` is ``(1 + n_joints) x N``,
#: its columns ``(t_k, d_k)``; ``P`` is ``n_gains x population``; ``Xs`` ``(2 n_joints + the law's
#: own states) x M``).
CALLS = {
    "armsmc_rollout": ("x0", "p", "arm", "plant", "cfg", "sc", "U"),
    "armsmc_traj": ("x0", "p", "arm", "plant", "cfg", "sc", "U"),
    "armsmc_batch": ("x0", "P", "arm", "plant", "cfg", "sc", "U"),
    "armsmc_signals": ("Xs", "ts", "p", "arm", "cfg"),
    "armsmc_rollout_grad": ("x0", "p", "arm", "plant", "cfg", "sc", "U"),
}


class Library:
    """The closed loop of one :class:`BuildKey`, compiled (``backend='c'``) or in the VM.

    Attributes
    ----------
    key : BuildKey
    backend : str
        ``"c"`` or ``"vm"`` (what actually runs).
    path : Path or None
        The compiled library, if any.
    functions : dict
        ``armsmc_step`` and ``armsmc_signals1`` as callable ``casadi.Function`` (loaded with
        ``casadi.external`` from the compiled library, or the SX functions in the VM).
    """

    def __init__(self, key: BuildKey, backend: str, functions: dict, path: Path | None):
        self.key = key
        self.backend = backend
        self.functions = functions
        self.path = path
        step = functions["armsmc_step"]
        self.n_joints = step.numel_in(6) - 1
        self.layout = state_layout(key.spec)
        self._sizes = {name: step.numel_in(i) for i, name in enumerate(step.name_in())}
        self._vm: dict[tuple, ca.Function] = {}
        self._c = _bind(path) if backend == "c" else None

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]

    # ----------------------------------------------------------------- inputs
    def _vec(self, what: str, a, size: int) -> np.ndarray:
        a = np.ascontiguousarray(np.asarray(a, dtype=float)).ravel()
        if a.size != size:
            raise ParameterError(f"input {what} needs {size} entries; got {a.size}")
        return a

    def _cols(self, what: str, a, rows: int) -> np.ndarray:
        """A ``rows x N`` input as a Fortran-ordered array (no copy when it already is)."""
        a = np.asarray(a, dtype=float)
        if a.ndim == 1 and rows == 1:
            a = a[None, :]
        if a.ndim != 2 or a.shape[0] != rows:
            raise ParameterError(f"input {what} must have shape ({rows}, N); got {a.shape}")
        return np.asfortranarray(a)

    def call(self, name: str, *args, threads: int = 1, lanes: str = "exact") -> list[np.ndarray]:
        """Evaluate ``name`` (one of :data:`CALLS`) on NumPy inputs.

        ``armsmc_rollout`` and ``armsmc_traj`` run ``N`` steps from ``x0`` (``N`` the columns
        of ``U``) and return ``[J, ise, diverged, t_div, xN]`` or ``[X]`` (every state,
        ``n_x x N``); ``armsmc_batch`` runs each column of ``P`` (on ``threads`` threads in
        C) and returns ``[J, ise, diverged, t_div]`` (one column per candidate);
        ``armsmc_signals`` returns ``[tau, s, qd, dqd]`` at the samples ``Xs, ts``. Safe to
        call from several threads. Arrays come back shaped ``(rows, cols)``.

        ``lanes`` (``armsmc_batch`` in C): ``"exact"`` (default) runs the population in the
        vector lanes of :mod:`armsmc.sim.lanes`, bit-identical to the scalar loop;
        ``"vector"`` with libmvec (last-bit differences); ``"off"`` the scalar loop. Where a
        lanes library cannot be built the scalar loop runs (one warning).
        """
        if name not in CALLS:
            raise ParameterError(f"unknown function {name!r}; allowed: {', '.join(CALLS)}")
        names = CALLS[name]
        if len(args) != len(names):
            raise ParameterError(f"{name} takes {len(names)} inputs; got {len(args)}")
        nj, sz = self.n_joints, self._sizes
        if name == "armsmc_signals":
            Xs = self._cols("Xs", args[0], self.layout.n_signal)
            m = Xs.shape[1]
            ts = self._vec("ts", args[1], m)
            names3 = ("p", "arm", "cfg")
            p, arm, cfg = (self._vec(w, a, sz[w]) for w, a in zip(names3, args[2:], strict=True))
            return self._signals(Xs, ts, p, arm, cfg)
        x0 = self._vec("x0", args[0], 2 * nj)
        names4 = ("arm", "plant", "cfg", "sc")
        arm, plant, cfg, sc = (
            self._vec(w, a, sz[w]) for w, a in zip(names4, args[2:6], strict=True)
        )
        U = self._cols("U", args[6], 1 + nj)
        n = U.shape[1]
        if name == "armsmc_batch":
            P = self._cols("P", args[1], sz["p"])
            check_choice("lanes", lanes, LANE_MODES)
            return self._batch(n, x0, P, arm, plant, cfg, sc, U, max(1, int(threads)), lanes)
        p = self._vec("p", args[1], sz["p"])
        if name == "armsmc_rollout_grad":
            return self._run_sens(n, x0, p, arm, plant, cfg, sc, U)
        return self._run(n, x0, p, arm, plant, cfg, sc, U, traj=name == "armsmc_traj")

    # ----------------------------------------------------------------- C
    def _run(self, n, x0, p, arm, plant, cfg, sc, U, *, traj):
        lay, nj = self.layout, self.n_joints
        if self._c is None:
            fn = self.vm_functions(n, "traj" if traj else "rollout")
            outs = [np.array(o, float) for o in fn.call([x0, p, arm, plant, cfg, sc, U])]
            return [outs[0]] if traj else outs
        out = np.empty(3 + 3 * nj)
        X = np.empty((n, lay.size)) if traj else None
        flag = self._c.run(n, _ptr(x0), _ptr(p), _ptr(arm), _ptr(plant), _ptr(cfg), _ptr(sc),
                           _ptr(U), _ptr(X), _ptr(out))  # fmt: skip
        if flag:
            raise BuildError(f"armsmc_run failed (return flag {flag})")
        if traj:
            return [X.T]
        return [out[0:1, None], out[1 : 1 + nj, None], out[1 + nj : 2 + nj, None],
                out[2 + nj : 3 + nj, None], out[3 + nj :, None]]  # fmt: skip

    def _run_sens(self, n, x0, p, arm, plant, cfg, sc, U):
        if not self.key.sensitivities:
            raise ParameterError(
                "armsmc_rollout_grad needs a library built with sensitivities=True"
            )
        nj = self.n_joints
        if self._c is None:
            fn = self.vm_functions(n, "rollout_grad")
            return [np.array(o, float) for o in fn.call([x0, p, arm, plant, cfg, sc, U])]
        out = np.empty(3 + 3 * nj)
        grad = np.empty(p.size)
        flag = self._c.run_sens(n, _ptr(x0), _ptr(p), _ptr(arm), _ptr(plant), _ptr(cfg),
                                _ptr(sc), _ptr(U), _ptr(out), _ptr(grad))  # fmt: skip
        if flag:
            raise BuildError(f"armsmc_run_sens failed (return flag {flag})")
        return [out[0:1, None], out[1 : 1 + nj, None], out[1 + nj : 2 + nj, None],
                out[2 + nj : 3 + nj, None], out[3 + nj :, None], grad[:, None]]  # fmt: skip

    def lanes(self, mode: str = "exact"):
        """The :class:`~armsmc.sim.lanes.LaneLibrary` of this library's step in ``mode``
        (compiled on first use), or ``None`` (the VM, ``"off"``, or no build possible)."""
        if self._c is None or mode == "off":
            return None
        from .lanes import load_lanes

        step = build_functions(self.key)["armsmc_step"]
        lib = load_lanes(step, mode, nominal=self.key.spec.nominal_plant)
        # Without AVX2 the lanes' SSE2 step is slower than the scalar loop (measured: UR5
        # 21 ms against 12 ms per rollout), so the scalar loop runs there.
        return lib if lib is not None and lib.avx2 else None

    def _batch(self, n, x0, P, arm, plant, cfg, sc, U, threads, lanes="exact"):
        nj, npop = self.n_joints, P.shape[1]
        if self._c is None:
            fn = self.vm_functions(n, "batch", npop)
            return [np.array(o, float) for o in fn.call([x0, P, arm, plant, cfg, sc, U])]
        lane_lib = self.lanes(lanes)
        if lane_lib is not None:
            out = lane_lib.batch(n, x0, P, arm, plant, cfg, sc, U, threads)
        else:
            out = np.empty((npop, 3 + 3 * nj))
            ptrs = (_ptr(a) for a in (x0, P, arm, plant, cfg, sc, U, out))
            flag = self._c.run_batch(n, npop, threads, *ptrs)
            if flag:
                raise BuildError(f"armsmc_run_batch failed (return flag {flag})")
        o = out.T
        return [o[0:1], o[1 : 1 + nj], o[1 + nj : 2 + nj], o[2 + nj : 3 + nj]]

    def _signals(self, Xs, ts, p, arm, cfg):
        nj, m = self.n_joints, Xs.shape[1]
        if self._c is None:
            fn = self.vm_functions(m, "signals")
            return [np.array(o, float) for o in fn.call([Xs, ts[None, :], p, arm, cfg])]
        outs = [np.empty((m, nj)) for _ in range(4)]
        flag = self._c.signals_n(m, _ptr(Xs), _ptr(ts), _ptr(p), _ptr(arm), _ptr(cfg),
                                 *(_ptr(o) for o in outs))  # fmt: skip
        if flag:
            raise BuildError(f"armsmc_signals_n failed (return flag {flag})")
        return [o.T for o in outs]

    # ----------------------------------------------------------------- VM
    def vm_functions(self, n: int, what: str, npop: int = 1) -> ca.Function:
        """The loops of the driver as CasADi functions for ``n`` steps (``fold``,
        ``mapaccum``, ``map``), built on first use — for the VM back-end and for tests that
        compare the compiled loop with CasADi's."""
        memo = (n, what, npop)
        if memo not in self._vm:
            self._vm[memo] = _vm_function(self.key, self.functions, n, what, npop)
        return self._vm[memo]


def _vm_function(key: BuildKey, fns: dict, n: int, what: str, npop: int) -> ca.Function:
    step, sig1 = fns["armsmc_step"], fns["armsmc_signals1"]
    if what == "signals":
        nq = sig1.numel_in(0)
        Xs, ts = ca.MX.sym("Xs", nq, n), ca.MX.sym("ts", 1, n)
        p, arm, cfg = (ca.MX.sym(step.name_in(i), step.numel_in(i)) for i in (1, 2, 4))
        outs = sig1.map(n, "serial").call([Xs, ts, p, arm, cfg])
        return ca.Function("armsmc_signals", [Xs, ts, p, arm, cfg], outs)
    lay = state_layout(key.spec)
    x0 = ca.MX.sym("x0", lay.n_x)
    p, arm, plant, cfg, sc = (ca.MX.sym(step.name_in(i), step.numel_in(i)) for i in range(1, 6))
    U = ca.MX.sym("U", step.numel_in(6), n)
    X0 = ca.vertcat(x0, ca.MX.zeros(lay.size - lay.n_x, 1))
    ins = [x0, p, arm, plant, cfg, sc, U]
    ok = 1
    if key.spec.nominal_plant:
        lim = cfg[1 : 1 + lay.n_joints]
        ok = ca.sum1(ca.vertcat(plant != arm, lim != ca.inf)) == 0
    if what == "traj":
        Xall = step.mapaccum(n)(X0, p, arm, plant, cfg, sc, U)
        return ca.Function("armsmc_traj", ins, [ca.if_else(ok, Xall, math.nan)])
    if what == "rollout_grad":
        sens = fns["armsmc_step_sens"]
        S0 = ca.MX.zeros(lay.size, step.numel_in(1))
        Xs, Ss = sens.mapaccum("sens", n, 2).call([X0, S0, p, arm, plant, cfg, sc, U])
        XN = ca.if_else(ok, Xs[:, -1], math.nan)
        SN = ca.if_else(ok, Ss[:, -S0.size2() :], math.nan)
        z = XN[lay.z]
        div = XN[lay.flag] > 0
        J = ca.if_else(div, ca.inf, sum(ca.sqrt(z[i]) for i in range(lay.n_joints)))
        ise = ca.if_else(div, ca.DM.ones(lay.n_joints) * ca.inf, z)
        grad = sum(SN[lay.z.start + i, :].T / (2 * ca.sqrt(z[i])) for i in range(lay.n_joints))
        grad = ca.if_else(div, math.nan, grad)
        return ca.Function(
            "armsmc_rollout_grad",
            ins,
            [J, ise, XN[lay.flag], XN[lay.t_div], XN[0 : lay.n_x], grad],
        )
    XN = ca.if_else(ok, step.fold(n)(X0, p, arm, plant, cfg, sc, U), math.nan)
    z = XN[lay.z]
    div = XN[lay.flag] > 0
    J = ca.if_else(div, ca.inf, sum(ca.sqrt(z[i]) for i in range(lay.n_joints)))
    ise = ca.if_else(div, ca.DM.ones(lay.n_joints) * ca.inf, z)
    rollout = ca.Function(
        "armsmc_rollout", ins, [J, ise, XN[lay.flag], XN[lay.t_div], XN[0 : lay.n_x]]
    )
    if what == "rollout":
        return rollout
    P = ca.MX.sym("P", step.numel_in(1), npop)
    Jb, iseb, divb, tdb, _ = rollout.map(npop, "serial")(x0, P, arm, plant, cfg, sc, U)
    return ca.Function("armsmc_batch", [x0, P, arm, plant, cfg, sc, U], [Jb, iseb, divb, tdb])


class _Driver:
    """ctypes entry points of a compiled library's driver."""

    def __init__(self, path: Path):
        self.dll = ctypes.CDLL(str(path))
        dp, i64 = ctypes.POINTER(ctypes.c_double), ctypes.c_longlong
        self.run = self.dll.armsmc_run
        self.run.argtypes = [i64] + [dp] * 9
        self.run_batch = self.dll.armsmc_run_batch
        self.run_batch.argtypes = [i64, i64, i64] + [dp] * 8
        self.signals_n = self.dll.armsmc_signals_n
        self.signals_n.argtypes = [i64] + [dp] * 9
        for f in (self.run, self.run_batch, self.signals_n):
            f.restype = ctypes.c_int
        self.run_sens = getattr(self.dll, "armsmc_run_sens", None)
        if self.run_sens is not None:
            self.run_sens.argtypes = [i64] + [dp] * 9
            self.run_sens.restype = ctypes.c_int


def _bind(path: Path) -> _Driver:
    try:
        return _Driver(path)
    except (OSError, AttributeError) as exc:
        raise BuildError(f"cannot load the compiled driver from {path}: {exc}") from None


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
    lib = None
    if backend in ("auto", "c"):
        try:
            source = generate_source(key)
            names = _FUNCTION_NAMES + (("armsmc_step_sens",) if key.sensitivities else ())
            path, fns = _load_compiled(source, names)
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
    if lib is None:
        lib = Library(key, "vm", build_functions(key), None)
    _LIBS[memo] = lib
    return lib


#: The CasADi functions of a library (beside the driver's C entry points).
_FUNCTION_NAMES = ("armsmc_step", "armsmc_signals1")
#: The driver's C entry points.
DRIVER_FUNCTIONS = ("armsmc_run", "armsmc_run_batch", "armsmc_signals_n", "armsmc_sizes")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
