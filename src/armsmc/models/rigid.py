"""SymPy Euler–Lagrange equations of any :class:`~armsmc.models.description.ArmDescription`.

:func:`derive_rigid` derives ``B(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ`` of a serial chain of
rigid links in closed form, the readable twin of the CasADi paths
(:meth:`ArmDescription.casadi_functions`, RNEA/CRBA, and
:meth:`ArmDescription.lagrangian_functions`, the Lagrangian by AD):

* link poses from the joint origins (``xyz``, ``rpy`` → ``Rz(yaw) Ry(pitch) Rx(roll)``),
  then the joint's motion (revolute: Rodrigues about the axis; prismatic: a translation
  along it);
* link angular velocities ``ω`` and centre-of-mass velocities ``v_c`` in the link frames
  (outward recursion), ``T = Σ ½ m v_cᵀ v_c + ½ ωᵀ I ω + ½ Σ armature q̇²`` and
  ``V = −Σ m gᵀ p_c`` (base frame);
* ``B = ∂²T/∂q̇²``, ``C`` from the Christoffel symbols of ``B`` (so ``Ḃ − 2C`` is
  skew-symmetric), ``G = ∂V/∂q``; friction ``F = f_v q̇ + f_c w(q̇)`` with ``w = sign`` or
  ``tanh(q̇/ε)`` (:attr:`ArmDescription.coulomb_model`).

How: every quantity is a polynomial over the rationals in ``sin q_i``, ``cos q_i`` (revolute),
``q_i`` (prismatic), ``q̇_i`` and the parameters (SymPy's sparse ``ring``, fast exact
arithmetic); ``∂/∂q_i = cos q_i ∂/∂sin q_i − sin q_i ∂/∂cos q_i``; after each product the
polynomial is reduced by ``sin² q_i = 1 − cos² q_i``. That normal form is canonical (an
entry that is zero comes out as 0, no ``trigsimp`` needed). Floats of the description become
exact decimals (``0.425`` → ``17/40``; a rotation entry within 1e-15 of 0 or ±1 is taken as
exact, as ``cos(π/2)`` written in floats means), and come back as floats in the expressions
unless the denominator is small (``1/2``); floats print with 15 significant digits. An
axis is normalised in floats first (a skew axis is then unit to ~1e-16). ``form`` says how
the entries are written (:data:`FORMS`): ``"collect"`` (default) groups the normal form by
products of parameters and joint velocities; ``"none"`` keeps it expanded; ``"sums"``
rewrites each group as :mod:`armsmc.models.planar` does for n ≥ 3 (``TR8``: products of
sines and cosines as sines and cosines of sums of angles, then ``factor_terms``) — shorter
for planar chains, but longer and much slower for general 3D ones (measured below), so not
the default.

Measured (cold: a fresh process, nothing cached; SymPy 1.14, one core of the 2-core
development machine, wall ≈ CPU; ``python -m benchmarks.rigid_sympy_size``): a UR5-like
chain (:func:`benchmarks.rigid_sympy_size.ur5_like`: alternating z/y axes with offsets, a
rolled origin on joint 2 and a quarter pitch on joint 4, full inertias, every link mass a
parameter, friction and armature on every joint). Importing SymPy and armsmc costs ~0.5 s
more. ``ops``: SymPy ``count_ops`` summed over ``B`` and ``C q̇``::

    n  form      derive s   ops B    ops C q̇
    1  collect      0.04        2          0
    2  collect      0.07       64         90
    3  collect      0.15      520       1087
    4  collect      0.36     2689       7545
    5  collect      1.07    11164      40695
    6  collect      3.86    40672     186325
    7  collect     14.09   136463     768357
    8  collect     49.35   407578    2726043   (CPU; 65 s wall beside a test run)
    3  none         0.14      581       1575
    5  none         1.69    12167      53307
    6  none         7.11    43814     234931
    7  none        26.92   145589     940124
    2  sums         0.17       62         84
    3  sums         3.46      584       1276
    4  sums        ~58       4418      18135   (an earlier build, before the faster reduction)

Each added joint costs ~4× in time and size. The arithmetic stays exact; what limits is the
size of the closed form (the trigsimp-based form of the paper's arm is out of reach already
at n = 3: planar point masses alone take 36 s).

The limit: :data:`RIGID_SYMPY_MAX` = 7 joints, the last count whose cold derivation stays
under 30 s (14 s, against 49 s at n = 8; on the same machine under a load of 3 from other
jobs, 31 s wall and 16–24 s CPU). At n = 6 and 7, ``B``, ``C q̇`` and ``G`` agree with both
CasADi derivations to 6e-15 relative at random states. :func:`derive_rigid` refuses longer
chains with :class:`~armsmc.errors.ParameterError` (use the CasADi functions of the
description).
Readable *files* stop earlier: see :data:`armsmc.models.rigid_export.RIGID_EXPORT_MAX`.

Those chains rotate their frames by quarter turns. Arbitrary rotations (``rpy`` of any value
in every joint and inertial frame, as CAD exports write them) make every product denser: the
kinetic energy grows ~5× per joint instead of 3–4×, a 6-joint chain like that takes minutes
and a 7-joint one hours and gigabytes (``tests/data/rotated7.urdf``: 3940 terms at 5
joints, 18 s; 20607 at 6). So :func:`derive_rigid` works within a :class:`SympyBudget`
(default :data:`DEFAULT_BUDGET`, 120 s and 2000 MB): it estimates the cost from the size of
the kinetic energy as it is built, link by link, before anything is expanded, and stops with
:class:`SympyBudgetExceeded` as soon as the estimate, the clock or the memory passes the
budget (``armsmc derive`` then says so in one line and compares the CasADi derivations).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import casadi as ca
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import ring

from ..errors import ArmsmcError, ParameterError
from .description import ArmDescription
from .symcas import matrix_to_casadi

#: The longest chain :func:`derive_rigid` derives (cold derive of a general 3D chain of this
#: many joints measured under 30 s: 14 s; see the module docstring).
RIGID_SYMPY_MAX = 7

#: Rationals with a denominator up to this stay exact in the expressions (``m/2``); others
#: become floats (``0.0425*m2`` rather than ``17/400*m2``).
_EXACT_DEN = 12
#: Build ``coefficient * monomial`` without re-flattening (tests compare with ``False``).
_FAST_MUL = True
#: The ways :func:`derive_rigid` writes the entries.
FORMS = ("collect", "none", "sums")
_SNAP = 1e-15


# --------------------------------------------------------------------------- budget

#: Seconds per term of the kinetic energy's normal form, per joint: the closed form's cost
#: on the development machine (cold ``derive_rigid`` over ``n × terms(T)``: 4.7e-4 for the
#: UR5, 3.3e-4 for the Panda, 1.1e-3 for a 4-joint chain with rotated frames, 9e-4 for 5),
#: the largest measured with a margin, so the estimate errs on the slow side.
SECONDS_PER_TERM = 1.2e-3
#: Bytes per term and joint (peak memory over the process's own: 130 MB for the Panda's
#: 6303 terms × 7 joints, 105 MB for 3940 × 5 with rotated frames), with a margin.
BYTES_PER_TERM = 6.0e3


class SympyBudgetExceeded(ArmsmcError, RuntimeError):
    """The SymPy closed form would take (or took) more than its :class:`SympyBudget`; the
    message says by how much. The CasADi derivations do not depend on it."""


@dataclass(frozen=True)
class SympyBudget:
    """What :func:`derive_rigid` may spend on a closed form: wall-clock ``seconds`` and
    ``megabytes`` of memory above the process's own (``seconds = 0``: never derive).

    Before expanding the equations the derivation estimates their cost from the number of
    terms of the kinetic energy ``T`` (:data:`SECONDS_PER_TERM`, :data:`BYTES_PER_TERM`),
    link by link while ``T`` is built, with one more link projected at the last link's
    factor (each link multiplies the terms by 2 to 10), and stops as soon as an estimate
    exceeds the budget; while it runs it also stops when the clock or the process's resident
    memory passes the budget (the estimate was too low). The default keeps the shipped arms'
    closed forms (the Panda, 7 joints: estimated 73 s, measured 17 s) and skips, e.g., a 6-
    or 7-joint chain with arbitrary rotations in every frame (``tests/data/rotated7.urdf``).
    """

    seconds: float = 120.0
    megabytes: float = 2000.0

    def __post_init__(self) -> None:
        for what in ("seconds", "megabytes"):
            v = getattr(self, what)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0:
                raise ParameterError(f"SympyBudget: {what} must be a number >= 0; got {v!r}")
            object.__setattr__(self, what, float(v))

    @classmethod
    def parse(cls, text: str) -> SympyBudget:
        """``"SECONDS"`` or ``"SECONDS,MEGABYTES"`` (``--sympy-budget``)."""
        parts = [p.strip() for p in str(text).split(",")]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
        if len(vals) not in (1, 2) or not all(math.isfinite(v) and v >= 0 for v in vals):
            raise ParameterError(
                "--sympy-budget must be SECONDS or SECONDS,MEGABYTES (numbers >= 0, e.g. 120 "
                f"or 120,2000); got {text!r}"
            )
        return cls(*vals)

    def estimate(self, n: int, terms: int) -> tuple[float, float]:
        """``(seconds, megabytes)`` of a closed form of ``n`` joints whose ``T`` has
        ``terms`` terms."""
        return SECONDS_PER_TERM * n * terms, BYTES_PER_TERM * n * terms / 1e6

    def describe(self) -> str:
        return f"{self.seconds:g} s, {self.megabytes:g} MB"


#: The budget ``armsmc derive`` uses unless ``--sympy-budget`` says otherwise.
DEFAULT_BUDGET = SympyBudget()


def _rss_mb() -> float:
    """The process's resident memory [MB] (Linux ``/proc``; 0 where unknown)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError, IndexError):
        return 0.0


class _Tracker:
    """A running derivation against its budget (see :class:`SympyBudget`)."""

    def __init__(self, budget: SympyBudget, desc: ArmDescription) -> None:
        self.budget, self.desc = budget, desc
        self.t0 = time.perf_counter()
        self.rss0 = _rss_mb()
        self.next_memory = 0.0
        if budget.seconds == 0:
            self._stop("the budget is 0 s")

    def _stop(self, why: str) -> None:
        raise SympyBudgetExceeded(
            f"arm {self.desc.name}: no SymPy closed form ({why}; budget {self.budget.describe()}"
            ", --sympy-budget)"
        )

    def estimate(self, terms: int, done: int, growth: float) -> None:
        """After ``done`` of ``n`` links, ``T`` has ``terms`` terms, the last link having
        multiplied them by ``growth``: stop if the closed form is over budget already with
        one more link like the last (later links only add terms; projecting further would
        overrate arms whose factor falls, as the Panda's does from 6.5 to 2.9)."""
        n = self.desc.n
        projected = terms * max(growth, 1.0) ** min(1, n - done)
        sec, mb = self.budget.estimate(n, int(projected))
        what = "its kinetic energy has" if done == n else "its kinetic energy heads for"
        if sec > self.budget.seconds or mb > self.budget.megabytes:
            self._stop(f"{what} ~{projected:.3g} terms: estimated {sec:.3g} s and {mb:.3g} MB")
        self.tick()

    def tick(self) -> None:
        """Stop when the clock or the memory has passed the budget."""
        now = time.perf_counter()
        if now - self.t0 > self.budget.seconds:
            self._stop(f"stopped after {now - self.t0:.3g} s")
        if now >= self.next_memory:
            self.next_memory = now + 0.2
            used = _rss_mb() - self.rss0
            if used > self.budget.megabytes:
                self._stop(f"stopped at {used:.3g} MB")


def _rat(x: float) -> Fraction:
    """A float as the exact decimal it was written as (``repr``), ``0.1`` → ``1/10``."""
    return Fraction(repr(float(x)))


def _snap(x: float) -> Fraction:
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < _SNAP:
            return Fraction(int(v))
    return _rat(x)


@dataclass(frozen=True)
class RigidModel:
    """``B q̈ + C q̇ + G + F = τ`` of an arm as SymPy matrices.

    Attributes
    ----------
    name : str
        The arm's name.
    n : int
    B, C : sympy.ImmutableMatrix
        n×n inertia (armature included) and Coriolis/centrifugal (Christoffel) matrices.
    Cqdot, G, F : sympy.ImmutableMatrix
        n×1: ``C q̇``, gravity, friction ``f_v q̇ + f_c w(q̇)``.
    T, V : sympy.Expr
        Kinetic (armature included) and potential energy.
    syms : dict
        Name → Symbol: ``q1 … qn``, ``dq1 … dqn`` and the parameters (all real).
    param_names : tuple of str
        The parameters in the description's (compiled input) order.
    """

    name: str
    n: int
    B: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    Cqdot: sp.ImmutableMatrix
    G: sp.ImmutableMatrix
    F: sp.ImmutableMatrix
    T: sp.Expr
    V: sp.Expr
    syms: dict
    param_names: tuple

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"q{k}" for k in range(1, self.n + 1)) + tuple(
            f"dq{k}" for k in range(1, self.n + 1)
        )

    @property
    def q(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([self.syms[f"q{k}"] for k in range(1, self.n + 1)])

    @property
    def dq(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([self.syms[f"dq{k}"] for k in range(1, self.n + 1)])

    def _casadi(self, which: tuple[str, ...]) -> tuple[ca.Function, ...]:
        n = self.n
        x = ca.SX.sym("x", 2 * n)
        par = ca.SX.sym("par", len(self.param_names))
        env = {name: x[k] for k, name in enumerate(self.state_names)}
        env.update({name: par[k] for k, name in enumerate(self.param_names)})
        names = {"B": "B", "Cqdot": "Cq", "G": "G", "F": "F"}
        return tuple(
            ca.Function(f"{names[w]}_sympy", [x, par], [matrix_to_casadi(getattr(self, w), env)])
            for w in which
        )

    def casadi_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """``(B, Cq, G)`` as ``ca.Function`` of ``(x, par)``, ``x = (q, q̇)`` and ``par``
        in :attr:`param_names` order (``Cq`` = ``C q̇``): the signature of
        :meth:`ArmDescription.casadi_functions`, for comparing the two."""
        return self._casadi(("B", "Cqdot", "G"))  # type: ignore[return-value]

    def friction_function(self) -> ca.Function:
        """``F(x, par)``, as :meth:`ArmDescription.friction_function`."""
        return self._casadi(("F",))[0]


class _Builder:
    """The polynomial ring of one arm and the conversions to and from it."""

    def __init__(self, desc: ArmDescription) -> None:
        n = desc.n
        self.desc = desc
        self.revolute = [j.kind == "revolute" for j in desc.joints]
        names: list[str] = []
        trig_pairs: list[tuple[str, str]] = []  # (sin name, cos name): sin² + cos² = 1
        for i in range(n):
            if self.revolute[i]:
                names += [f"s{i + 1}", f"c{i + 1}"]
                trig_pairs.append((f"s{i + 1}", f"c{i + 1}"))
            else:
                names.append(f"q{i + 1}")
        self.rpy_params = sorted(
            {
                x[1:] if x.startswith("-") else x
                for j in desc.joints
                for x in j.rpy
                if isinstance(x, str)
            }
        )
        for p in self.rpy_params:
            names += [f"sin_{p}", f"cos_{p}"]
            trig_pairs.append((f"sin_{p}", f"cos_{p}"))
        names += [f"dq{i + 1}" for i in range(n)]
        names += [f"p_{p}" for p in desc.param_names]
        self.R, *gens = ring(",".join(names), QQ)
        self.g = dict(zip(names, gens, strict=True))
        self.pairs = [(self.g[a], self.g[b]) for a, b in trig_pairs]
        self.basis = [a**2 + b**2 - 1 for a, b in self.pairs]
        self.pair_index = [(names.index(a), names.index(b)) for a, b in trig_pairs]

        # SymPy side
        self.syms = {f"q{i + 1}": sp.Symbol(f"q{i + 1}", real=True) for i in range(n)}
        self.syms.update({f"dq{i + 1}": sp.Symbol(f"dq{i + 1}", real=True) for i in range(n)})
        for p in desc.param_names:
            self.syms[p] = sp.Symbol(p, real=True)
        to_expr = {}
        for i in range(n):
            q = self.syms[f"q{i + 1}"]
            if self.revolute[i]:
                to_expr[f"s{i + 1}"] = sp.sin(q)
                to_expr[f"c{i + 1}"] = sp.cos(q)
            else:
                to_expr[f"q{i + 1}"] = q
        for p in self.rpy_params:
            to_expr[f"sin_{p}"] = sp.sin(self.syms[p])
            to_expr[f"cos_{p}"] = sp.cos(self.syms[p])
        for i in range(n):
            to_expr[f"dq{i + 1}"] = self.syms[f"dq{i + 1}"]
        for p in desc.param_names:
            to_expr[f"p_{p}"] = self.syms[p]
        self.gen_exprs = [to_expr[name] for name in names]
        #: the generators factored out by the "collect" form: velocities and parameters
        self.outer = [name.startswith(("dq", "p_")) for name in names]
        self._powers: dict[tuple, sp.Expr] = {}
        self._coeffs: dict[object, sp.Expr] = {}
        #: the budget of the running derivation (``None``: none)
        self.tracker: _Tracker | None = None

    # ---------------------------------------------------------------- ring values

    def const(self, x: Fraction | int) -> object:
        return self.R(QQ(x.numerator, x.denominator) if isinstance(x, Fraction) else x)

    def num(self, x: object) -> object:
        """A :data:`Num` (float, ``name`` or ``-name``) as a ring element."""
        if isinstance(x, str):
            neg = x.startswith("-")
            v = self.g[f"p_{x[1:] if neg else x}"]
            return -v if neg else v
        return self.const(_rat(x))

    def vec(self, v) -> list:
        return [self.num(x) for x in v]

    def reduce(self, p):
        """The normal form modulo ``sin² + cos² = 1``: every ``sin^e`` with ``e ≥ 2`` is
        replaced by ``sin^(e−2) (1 − cos²)`` until none is left. The relations are a Gröbner
        basis (their leading terms ``sin²`` are coprime), so this remainder is canonical —
        the same as ``p.rem(basis)`` (:meth:`reduce_rem`), without its quadratic search."""
        if not self.basis or p == 0:
            return p
        tick = self.tracker.tick if self.tracker is not None else None
        out: dict[tuple, object] = {}
        stack = list(p.items())
        steps = 0
        while stack:
            steps += 1
            if tick is not None and steps % 20000 == 0:
                tick()
            monom, c = stack.pop()
            for si, ci in self.pair_index:
                if monom[si] >= 2:
                    m = list(monom)
                    m[si] -= 2
                    stack.append((tuple(m), c))
                    m[ci] += 2
                    stack.append((tuple(m), -c))
                    break
            else:
                out[monom] = out.get(monom, 0) + c
        return self.R.from_dict({m: c for m, c in out.items() if c})

    def reduce_rem(self, p):
        """:meth:`reduce` by SymPy's multivariate division (slower; for the tests)."""
        if not self.basis or p == 0:
            return p
        return p.rem(self.basis)

    def dq_(self, p, i: int):
        """``∂p/∂q_i`` (``i`` from 0)."""
        if self.revolute[i]:
            s, c = self.g[f"s{i + 1}"], self.g[f"c{i + 1}"]
            return c * p.diff(s) - s * p.diff(c)
        return p.diff(self.g[f"q{i + 1}"])

    def rpy(self, rpy) -> list[list]:
        if all(not isinstance(a, str) for a in rpy):
            r, p, y = (float(a) for a in rpy)
            cx, sx, cy, sy, cz, sz = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                                      math.cos(y), math.sin(y))  # fmt: skip
            R = [
                [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                [-sy, cy * sx, cy * cx],
            ]
            return [[self.const(_snap(v)) for v in row] for row in R]
        cs = []
        for a in rpy:
            if isinstance(a, str):
                neg = a.startswith("-")
                name = a[1:] if neg else a
                s, c = self.g[f"sin_{name}"], self.g[f"cos_{name}"]
                cs.append((c, -s if neg else s))
            else:
                cs.append((self.const(_snap(math.cos(a))), self.const(_snap(math.sin(a)))))
        (cx, sx), (cy, sy), (cz, sz) = cs
        one, zero = self.R(1), self.R(0)
        Rx = [[one, zero, zero], [zero, cx, -sx], [zero, sx, cx]]
        Ry = [[cy, zero, sy], [zero, one, zero], [-sy, zero, cy]]
        Rz = [[cz, -sz, zero], [sz, cz, zero], [zero, zero, one]]
        return [[self.reduce(v) for v in row] for row in _mm(Rz, _mm(Ry, Rx))]

    def axis(self, axis) -> list:
        a = [float(x) for x in axis]
        norm = math.sqrt(sum(x * x for x in a))
        return [self.const(_snap(x / norm)) for x in a]

    def joint(self, i: int) -> tuple[list, list, list]:
        """``(R, p, z)`` of joint ``i``: link frame in the parent frame, and the axis."""
        j = self.desc.joints[i]
        R0 = self.rpy(j.rpy)
        p0 = self.vec(j.xyz)
        z = self.axis(j.axis)
        if self.revolute[i]:
            s, c = self.g[f"s{i + 1}"], self.g[f"c{i + 1}"]
            K = [[0, -z[2], z[1]], [z[2], 0, -z[0]], [-z[1], z[0], 0]]
            K = [[self.R(0) if v == 0 else v for v in row] for row in K]
            K2 = _mm(K, K)
            eye = [[self.R(int(a == b)) for b in range(3)] for a in range(3)]
            Rq = [[eye[a][b] + s * K[a][b] + (1 - c) * K2[a][b] for b in range(3)]
                  for a in range(3)]  # fmt: skip
            return _mm(R0, Rq), p0, z
        q = self.g[f"q{i + 1}"]
        return R0, [p0[k] + q * v for k, v in enumerate(_mv(R0, z))], z

    # ---------------------------------------------------------------- SymPy side

    def coeff(self, c) -> sp.Expr:
        c = Fraction(int(c.numerator), int(c.denominator))
        if c.denominator == 1:
            return sp.Integer(c.numerator)
        if c.denominator <= _EXACT_DEN:
            return sp.Rational(c.numerator, c.denominator)
        return sp.Float(f"{float(c):.15g}", 15)

    def expr(self, p, form: str = "collect") -> sp.Expr:
        """A ring element as a SymPy expression; ``form`` as in :func:`derive_rigid`."""
        if form == "none":
            return sp.Add(*[self._monomial(c, m) for m, c in p.terms()])
        groups: dict[tuple, list] = {}
        for monom, c in p.terms():
            key = tuple(e if self.outer[k] else 0 for k, e in enumerate(monom))
            rest = tuple(0 if self.outer[k] else e for k, e in enumerate(monom))
            groups.setdefault(key, []).append((rest, c))
        out = []
        for key, items in groups.items():
            inner = sp.Add(*[self._monomial(c, m) for m, c in items])
            if form == "sums":
                inner = _readable(inner)
            outer = sp.Mul(*[g**e for e, g in zip(key, self.gen_exprs, strict=True) if e])
            out.append(sp.Mul(outer, inner, evaluate=False) if isinstance(inner, sp.Add)
                       and outer != 1 else outer * inner)  # fmt: skip
        return sp.Add(*out)

    def _monomial(self, c, monom) -> sp.Expr:
        power = self._powers.get(monom)
        if power is None:
            power = sp.Mul(*[g**e for e, g in zip(monom, self.gen_exprs, strict=True) if e])
            self._powers[monom] = power
        coeff = self._coeffs.get(c)
        if coeff is None:
            coeff = self._coeffs[c] = self.coeff(c)
        if not _FAST_MUL or coeff == 1 or power == 1:
            return coeff * power
        # Mul's canonical form puts the numeric coefficient first, before the (sorted)
        # other factors, so it can be prepended without flattening again.
        args = power.args if power.is_Mul else (power,)
        return sp.Mul._from_args((coeff, *args), is_commutative=True)


def _mm(A, B):
    return [[sum((A[i][k] * B[k][j] for k in range(3)), A[0][0] * 0) for j in range(3)]
            for i in range(3)]  # fmt: skip


def _mv(A, v):
    return [sum((A[i][k] * v[k] for k in range(3)), A[0][0] * 0) for i in range(3)]


def _mtv(A, v):
    return [sum((A[k][i] * v[k] for k in range(3)), A[0][0] * 0) for i in range(3)]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _readable(expr: sp.Expr) -> sp.Expr:
    """Products of sines and cosines as sines and cosines of sums (``TR8``), collected —
    the form of :func:`armsmc.models.planar._simp_fast`."""
    from sympy.simplify.fu import TR8

    return sp.factor_terms(sp.expand(TR8(expr)))


def energies(
    desc: ArmDescription, tracker: _Tracker | None = None
) -> tuple[object, object, _Builder]:
    """``(T, V, builder)``: the energies as reduced ring elements (see :func:`derive_rigid`);
    with a ``tracker``, stopped (:class:`SympyBudgetExceeded`) as soon as the closed form is
    estimated over its budget."""
    b = _Builder(desc)
    b.tracker = tracker
    prev = 1
    R = b.R
    zero = R(0)
    n = desc.n
    w = [zero, zero, zero]
    v = [zero, zero, zero]
    Rb = [[R(int(a == c)) for c in range(3)] for a in range(3)]
    pb = [zero, zero, zero]
    grav = b.vec(desc.gravity)
    T, V = zero, zero
    for i in range(n):
        Ri, pi, z = b.joint(i)
        # velocities in the link frame (as armsmc.models.chain.kinetic_energy)
        v = _mtv(Ri, [v[k] + c for k, c in enumerate(_cross(w, pi))])
        w = _mtv(Ri, w)
        dq = b.g[f"dq{i + 1}"]
        if b.revolute[i]:
            w = [w[k] + z[k] * dq for k in range(3)]
        else:
            v = [v[k] + z[k] * dq for k in range(3)]
        w = [b.reduce(x) for x in w]
        v = [b.reduce(x) for x in v]
        link = desc.joints[i].link
        m = b.num(link.mass)
        c = b.vec(link.com)
        inertia = [b.vec(row) for row in link.inertia]
        vc = [v[k] + x for k, x in enumerate(_cross(w, c))]
        T += (m * _dot(vc, vc) + _dot(w, _mv(inertia, w))) * QQ(1, 2)
        arm = desc.joints[i].armature
        if arm != 0.0:
            T += b.num(arm) * dq**2 * QQ(1, 2)
        # pose in the base frame
        pb = [b.reduce(pb[k] + x) for k, x in enumerate(_mv(Rb, pi))]
        Rb = [[b.reduce(x) for x in row] for row in _mm(Rb, Ri)]
        pc = [pb[k] + x for k, x in enumerate(_mv(Rb, c))]
        V -= m * _dot(grav, pc)
        if desc.payload is not None and i == n - 1:  # a body riding on the tip link
            T, V = _payload_energies(b, desc, T, V, (w, v, Rb, pb), grav)
        if tracker is not None:
            terms = len(T)
            tracker.estimate(terms, i + 1, terms / max(prev, 1))
            prev = terms
    return b.reduce(T), b.reduce(V), b


def _payload_energies(b, desc: ArmDescription, T, V, motion, grav):
    """``T`` and ``V`` with the payload's (:mod:`armsmc.models.payload`): mass ``m_payload``
    at ``c`` in the last link's frame, inertia ``m_payload J`` about it; ``motion`` is the
    link's angular and linear velocity (link frame) and pose."""
    from .payload import PARAM

    w, v, Rb, pb = motion
    com, J = desc.payload.in_link(desc.tip_frame)
    m, c, J = b.num(PARAM), b.vec(com), [b.vec(row) for row in J]
    vc = [v[k] + x for k, x in enumerate(_cross(w, c))]
    T += m * (_dot(vc, vc) + _dot(w, _mv(J, w))) * QQ(1, 2)
    V -= m * _dot(grav, [pb[k] + x for k, x in enumerate(_mv(Rb, c))])
    return T, V


def derive_rigid(
    desc: ArmDescription, form: str = "collect", budget: SympyBudget | None = DEFAULT_BUDGET
) -> RigidModel:
    """The Euler–Lagrange equations of ``desc`` in closed form (see the module docstring),
    reusing a cached derivation.

    The result is cached in the armsmc cache folder (:func:`armsmc.io.private_cache_dir`) as
    JSON expression trees (:func:`armsmc.models.paper.expr_to_tree`), under a key that
    hashes this module's source, the description (:attr:`ArmDescription.digest`), ``form``
    and the SymPy version; a file that does not verify is ignored and rewritten (as
    :func:`armsmc.models.planar.derive_planar` does). :func:`derive_rigid_uncached` always
    derives.

    Parameters
    ----------
    desc : ArmDescription
        At most :data:`RIGID_SYMPY_MAX` joints.
    form : str
        How each entry is written (:data:`FORMS`): ``"collect"`` (default) groups the
        canonical normal form by products of parameters and joint velocities
        (``m2*dq1*dq2*(…trigonometric polynomial…)``); ``"none"`` keeps it expanded;
        ``"sums"`` also rewrites each group with sines and cosines of sums of joint angles
        (``TR8``: shorter for planar chains, longer and slow for general 3D ones).
    budget : SympyBudget or None
        What a fresh derivation may spend (default :data:`DEFAULT_BUDGET`); ``None``: no
        limit. A cached derivation is returned whatever the budget.

    Returns
    -------
    RigidModel

    Raises
    ------
    ParameterError
        More than :data:`RIGID_SYMPY_MAX` joints, a parameter named like a state
        variable (``q1``, ``dq1``), or an unknown ``form``.
    SympyBudgetExceeded
        The closed form is estimated (or found) to need more than ``budget``.
    """
    from . import expr_cache

    _check(desc, form)
    key = (Path(__file__).read_bytes() + f"\0{desc.digest}\0{form}\0".encode()
           + sp.__version__.encode())  # fmt: skip
    path = expr_cache.cache_file("rigid", key, digits=32)
    n = desc.n
    syms = {k: sp.Symbol(k, real=True) for k in _state_names(n) + desc.param_names}
    hit = expr_cache.load(path, syms, n, matrices=_MATRICES, vectors=_VECTORS, scalars=_SCALARS)
    if hit is not None:
        return RigidModel(name=desc.name, n=n, syms=syms, param_names=desc.param_names, **hit)
    m = _derive(desc, form, None if budget is None else _Tracker(budget, desc))
    expr_cache.store(
        path,
        matrices={k: getattr(m, k) for k in _MATRICES},
        vectors={k: getattr(m, k) for k in _VECTORS},
        scalars={k: getattr(m, k) for k in _SCALARS},
    )
    return m


def derive_rigid_uncached(
    desc: ArmDescription, form: str = "collect", budget: SympyBudget | None = None
) -> RigidModel:
    """:func:`derive_rigid` without the cache (same checks; no budget unless given)."""
    _check(desc, form)
    return _derive(desc, form, None if budget is None else _Tracker(budget, desc))


def _check(desc: ArmDescription, form: str) -> None:
    if form not in FORMS:
        raise ParameterError(f"form must be one of {', '.join(FORMS)}; got {form!r}")
    if desc.n > RIGID_SYMPY_MAX:
        raise ParameterError(
            f"arm {desc.name}: {desc.n} joints; the SymPy derivation is limited to "
            f"{RIGID_SYMPY_MAX} (the CasADi functions take any number)"
        )
    for p in desc.param_names:
        if p in _state_names(desc.n):
            raise ParameterError(f"arm {desc.name}: parameter {p} has the name of a state variable")


def _state_names(n: int) -> tuple[str, ...]:
    return tuple(f"q{k}" for k in range(1, n + 1)) + tuple(f"dq{k}" for k in range(1, n + 1))


_MATRICES = ("B", "C")
_VECTORS = ("Cqdot", "G", "F")
_SCALARS = ("T", "V")


def _derive(desc: ArmDescription, form: str = "collect", tracker: _Tracker | None = None
            ) -> RigidModel:  # fmt: skip
    T, V, b = energies(desc, tracker)
    n = desc.n
    dq = [b.g[f"dq{i + 1}"] for i in range(n)]
    dT = [T.diff(x) for x in dq]
    Bp = [[b.reduce(dT[i].diff(dq[j])) for j in range(n)] for i in range(n)]
    # dB[k][i][j] = ∂B_ij/∂q_k
    dB = [[[b.dq_(Bp[i][j], k) if j >= i else None for j in range(n)] for i in range(n)]
          for k in range(n)]  # fmt: skip

    def dBk(k, i, j):
        return dB[k][i][j] if j >= i else dB[k][j][i]

    Cp = [[b.reduce(sum(((dBk(i, k, j) + dBk(j, k, i) - dBk(k, i, j)) * dq[i] * QQ(1, 2)
                         for i in range(n)), b.R(0)))
           for j in range(n)] for k in range(n)]  # fmt: skip
    Cq = [b.reduce(sum((Cp[k][j] * dq[j] for j in range(n)), b.R(0))) for k in range(n)]
    Gp = [b.reduce(b.dq_(V, i)) for i in range(n)]

    def conv(p):
        if tracker is not None:
            tracker.tick()
        return b.expr(p, form)

    s = b.syms
    Bm = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            Bm[i][j] = Bm[j][i] = conv(Bp[i][j])
    F = []
    for i, j in enumerate(desc.joints):
        x = s[f"dq{i + 1}"]
        fv, fc = _sym_num(j.viscous, s), _sym_num(j.coulomb, s)
        w = sp.sign(x) if desc.coulomb_model == "sign" else sp.tanh(x / _float(desc.coulomb_eps))
        F.append(fv * x + fc * w)
    return RigidModel(
        name=desc.name,
        n=n,
        B=sp.ImmutableMatrix(Bm),
        C=sp.ImmutableMatrix([[conv(Cp[i][j]) for j in range(n)] for i in range(n)]),
        Cqdot=sp.ImmutableMatrix([conv(x) for x in Cq]),
        G=sp.ImmutableMatrix([conv(x) for x in Gp]),
        F=sp.ImmutableMatrix(F),
        T=conv(T),
        V=conv(V),
        syms=dict(s),
        param_names=desc.param_names,
    )


def _float(x: float) -> sp.Expr:
    f = _rat(x)
    if f.denominator == 1:
        return sp.Integer(f.numerator)
    return sp.Rational(f.numerator, f.denominator) if f.denominator <= _EXACT_DEN else sp.Float(x)


def _sym_num(x: object, syms: Mapping[str, sp.Symbol]) -> sp.Expr:
    if isinstance(x, str):
        neg = x.startswith("-")
        v = syms[x[1:] if neg else x]
        return -v if neg else v
    return _float(x)


__all__ = [
    "DEFAULT_BUDGET",
    "FORMS",
    "RIGID_SYMPY_MAX",
    "RigidModel",
    "SympyBudget",
    "SympyBudgetExceeded",
    "derive_rigid",
    "derive_rigid_uncached",
]
