"""Planar n-link arms (``planar-N``, N = 1 … 6): equations of motion by Euler–Lagrange.

Point masses ``M1 … Mn`` sit at the tips of massless links of length ``L1 … Ln`` in a
vertical plane. Joint angle ``q1`` is measured from the upward vertical, every further
``qk`` relative to the previous link (``x`` to the right, ``y`` up):

    x_k = Σ_{i≤k} L_i sin(q1 + … + q_i),   y_k = Σ_{i≤k} L_i cos(q1 + … + q_i).

``T = ½ Σ M_k |ṗ_k|²``, ``P = Σ M_k g y_k`` and the Euler–Lagrange equations give

    B(q) q̈ + C(q, q̇) q̇ + G(q) = τ,

with ``C`` the Christoffel-symbol matrix, so that ``Ḃ − 2C`` is skew-symmetric. These are
exactly the conventions of the paper's arm (:func:`armsmc.models.paper.derive_uncached`), which is
the case n = 2: for n ≤ 2 this module performs the same SymPy operations in the same order,
so ``derive_planar(2)`` is structurally identical (``==`` entry by entry) to it.

For n ≥ 3 ``trigsimp`` is slow (measured: 36 s for n = 3, 169 s for n = 4); the derivation
then uses a cheaper canonical form (:func:`_simp_fast`: trigonometric products turned into
sums of cosines and sines of sums of joint angles, then collected), which for n = 1 … 4
gives entry for entry the same expressions as ``trigsimp`` in 0.1 … 5 s, and checks the
Christoffel route against the Euler–Lagrange velocity terms numerically at random states
instead of with ``sp.simplify``.

Parameter order of the compiled vector: ``(M1 … Mn, L1 … Ln, g)``; state order
``(q1 … qn, dq1 … dqn)``.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import sympy as sp

from ..errors import ParameterError

#: The joint counts of the ``planar-N`` family.
N_MAX = 6


def check_n(n: object) -> int:
    """Validate a joint count (an ``int`` in 1 … 6) and return it.

    Raises
    ------
    ParameterError
        For anything else.
    """
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= N_MAX:
        raise ParameterError(f"planar arms have 1 to {N_MAX} joints; got {n!r}")
    return n


def state_names(n: int) -> tuple[str, ...]:
    """``("q1", …, "qn", "dq1", …, "dqn")``: the compiled state vector."""
    return tuple(f"q{k}" for k in range(1, n + 1)) + tuple(f"dq{k}" for k in range(1, n + 1))


def param_names(n: int) -> tuple[str, ...]:
    """``("M1", …, "Mn", "L1", …, "Ln", "g")``: the compiled parameter vector."""
    return (
        tuple(f"M{k}" for k in range(1, n + 1)) + tuple(f"L{k}" for k in range(1, n + 1)) + ("g",)
    )


def symbols(n: int) -> dict[str, sp.Symbol]:
    """The symbols of the n-link model by name (states real; parameters positive)."""
    check_n(n)
    out = {name: sp.Symbol(name, real=True) for name in state_names(n)}
    out.update({name: sp.Symbol(name, positive=True) for name in param_names(n)})
    return out


@dataclass(frozen=True)
class PlanarModel:
    """Equations of motion ``B q̈ + C q̇ + G = τ`` of an n-link arm as SymPy matrices.

    Attributes
    ----------
    n : int
        Number of joints.
    B : sympy.ImmutableMatrix
        n×n inertia matrix.
    C : sympy.ImmutableMatrix
        n×n Coriolis/centrifugal matrix from Christoffel symbols.
    G : sympy.ImmutableMatrix
        n×1 gravity vector.
    T, P : sympy.Expr
        Kinetic and potential energy.
    Cqdot : sympy.ImmutableMatrix
        n×1 product ``C(q, q̇) q̇``, simplified entry by entry (for n = 2 exactly
        :attr:`armsmc.models.paper.ArmModel.Cqdot`).
    syms : dict
        The symbols, by name.
    """

    n: int
    B: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    G: sp.ImmutableMatrix
    T: sp.Expr
    P: sp.Expr
    Cqdot: sp.ImmutableMatrix
    syms: dict

    @property
    def state_names(self) -> tuple[str, ...]:
        return state_names(self.n)

    @property
    def param_names(self) -> tuple[str, ...]:
        return param_names(self.n)

    @property
    def q(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([self.syms[f"q{k}"] for k in range(1, self.n + 1)])

    @property
    def dq(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([self.syms[f"dq{k}"] for k in range(1, self.n + 1)])

    def forward_dynamics(self, tau: sp.Matrix) -> sp.Matrix:
        """``q̈ = B⁻¹ (τ − C q̇ − G)`` (symbolic; for small n and tests)."""
        return self.B.LUsolve(sp.Matrix(tau) - self.C * self.dq - self.G)


def _simp(expr: sp.Expr) -> sp.Expr:
    """The paper arm's canonical form (``armsmc.models.paper._simp``), used for n ≤ 2."""
    return sp.factor_terms(sp.expand(sp.trigsimp(sp.expand(expr))))


def _simp_fast(expr: sp.Expr) -> sp.Expr:
    """A canonical form for n ≥ 3 without ``trigsimp``.

    Products of sines and cosines of joint-angle sums are turned into sums (``TR8``), the
    result expanded and collected by ``factor_terms``. For the trigonometric polynomials of
    this model the identities ``sin² + cos² = 1`` and ``cos a cos b + sin a sin b =
    cos(a − b)`` are then applied by construction, so the entries come out as short sums
    of ``cos``/``sin`` of partial sums of joint angles.
    """
    from sympy.simplify.fu import TR8

    return sp.factor_terms(sp.expand(TR8(sp.expand(expr))))


def _check_christoffel(n, C, cq_el, ddq, syms) -> None:
    """``C q̇`` equals the Euler–Lagrange velocity terms (numerically, 3 random points).

    ``cq_el`` may still hold ``q̈`` with coefficients that vanish only by trigonometric
    identities (``B`` is simplified, the Euler–Lagrange expressions are not), so the
    accelerations get random values too.
    """
    rng = random.Random(20240613 + n)
    free = [syms[name] for name in state_names(n) + param_names(n)] + list(ddq)
    for _ in range(3):
        point = {s: sp.Float(rng.uniform(0.3, 1.7) * rng.choice((-1, 1)), 30) for s in free}
        for name in param_names(n):
            point[syms[name]] = abs(point[syms[name]])
        for i in range(n):
            lhs = sum(C[i, j] * syms[f"dq{j + 1}"] for j in range(n)).evalf(30, subs=point)
            rhs = cq_el[i].evalf(30, subs=point)
            if abs(lhs - rhs) > 1e-20 * (1 + abs(rhs)):  # pragma: no cover - a bug here
                raise AssertionError(f"Christoffel C q̇ disagrees with Euler–Lagrange (row {i})")


def _energies(n: int, M, Ls, g, t, th) -> tuple[sp.Expr, sp.Expr]:
    """Kinetic and potential energy of the point masses at the tips (x to the right, y up,
    angles from the upward vertical), in the time functions ``th``."""
    xs, ys = [], []
    for k in range(n):
        phi = th[0]
        for i in range(1, k + 1):
            phi = phi + th[i]
        if k == 0:
            xs.append(Ls[0] * sp.sin(phi))
            ys.append(Ls[0] * sp.cos(phi))
        else:
            xs.append(xs[-1] + Ls[k] * sp.sin(phi))
            ys.append(ys[-1] + Ls[k] * sp.cos(phi))
    vsq = [sp.diff(xs[k], t) ** 2 + sp.diff(ys[k], t) ** 2 for k in range(n)]
    T = sp.Rational(1, 2) * M[0] * vsq[0]
    P = M[0] * g * ys[0]
    for k in range(1, n):
        T = T + sp.Rational(1, 2) * M[k] * vsq[k]
        P = P + M[k] * g * ys[k]
    return T, P


def _christoffel(n: int, B, q, dq, simp) -> sp.Matrix:
    """Christoffel symbols of the first kind: ``C_kj = Σ_i c_ijk q̇_i``."""
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = simp(
                sum(
                    sp.Rational(1, 2)
                    * (sp.diff(B[k, j], q[i]) + sp.diff(B[k, i], q[j]) - sp.diff(B[i, j], q[k]))
                    * dq[i]
                    for i in range(n)
                )
            )
    return C


def derive_planar_uncached(n: int) -> PlanarModel:
    """Derive ``B``, ``C``, ``G`` of the n-link arm from ``L = T − P`` (Euler–Lagrange).

    As :func:`armsmc.models.paper.derive_uncached` (the case n = 2, reproduced operation by
    operation): joint angles as functions of time, ``d/dt ∂L/∂q̇ − ∂L/∂q``, ``B`` as the
    coefficient of ``q̈``, ``G`` the part left at rest, ``C`` from the Christoffel symbols
    of ``B``, checked against the velocity part of the Euler–Lagrange equations.

    Parameters
    ----------
    n : int
        Number of joints, 1 … 6.

    Returns
    -------
    PlanarModel

    Raises
    ------
    ParameterError
        ``n`` is not an integer in 1 … 6.
    """
    check_n(n)
    simp = _simp if n <= 2 else _simp_fast
    s = symbols(n)
    M = [s[f"M{k}"] for k in range(1, n + 1)]
    Ls = [s[f"L{k}"] for k in range(1, n + 1)]
    g = s["g"]
    t = sp.Symbol("t", real=True)
    th = [sp.Function(f"theta{k}")(t) for k in range(1, n + 1)]
    dth = [sp.diff(x, t) for x in th]

    T, P = _energies(n, M, Ls, g, t, th)
    L = T - P

    el = [sp.diff(sp.diff(L, dth[k]), t) - sp.diff(L, th[k]) for k in range(n)]

    # Replace the time functions by plain symbols (accelerations first).
    ddq = [sp.Symbol(f"ddq{k}", real=True) for k in range(1, n + 1)]
    q = [s[f"q{k}"] for k in range(1, n + 1)]
    dq = [s[f"dq{k}"] for k in range(1, n + 1)]
    rep = {sp.diff(th[k], t, 2): ddq[k] for k in range(n)}
    rep2 = {dth[k]: dq[k] for k in range(n)}
    rep3 = {th[k]: q[k] for k in range(n)}

    def plain(e: sp.Expr) -> sp.Expr:
        return sp.expand(e.subs(rep).subs(rep2).subs(rep3))

    el = [plain(e) for e in el]
    T_s, P_s = simp(plain(T)), simp(plain(P))

    B = sp.Matrix(n, n, lambda i, j: simp(sp.diff(el[i], ddq[j])))
    rest = [sp.expand(el[i] - sum(B[i, j] * ddq[j] for j in range(n))) for i in range(n)]
    at_rest = {dq[k]: 0 for k in range(n)}
    G = sp.Matrix([simp(r.subs(at_rest)) for r in rest])
    cq_el = [sp.expand(rest[i] - G[i]) for i in range(n)]

    C = _christoffel(n, B, q, dq, simp)
    if n <= 2:
        for i in range(n):
            diff = sp.simplify(sp.expand(sum(C[i, j] * dq[j] for j in range(n))) - cq_el[i])
            if diff != 0:  # pragma: no cover - a bug in this function, not a user error
                raise AssertionError(f"Christoffel C q̇ disagrees with Euler–Lagrange: {diff}")
    else:
        _check_christoffel(n, C, cq_el, ddq, s)

    allowed = set(s.values())
    for part in (B, C, G):
        if not part.free_symbols <= allowed:  # pragma: no cover - a bug in this function
            raise AssertionError(f"left-over symbols {part.free_symbols - allowed} in the model")
    Ci = sp.ImmutableMatrix(C)
    dq_m = sp.ImmutableMatrix(dq)
    return PlanarModel(
        n=n,
        B=sp.ImmutableMatrix(B),
        C=Ci,
        G=sp.ImmutableMatrix(G),
        T=T_s,
        P=P_s,
        Cqdot=sp.ImmutableMatrix((Ci * dq_m).applyfunc(simp)),
        syms=s,
    )


@lru_cache(maxsize=None, typed=True)  # typed: derive_planar(2.0) is checked, not a hit
def derive_planar(n: int) -> PlanarModel:
    """The n-link model (:func:`derive_planar_uncached`), reusing a cached derivation.

    The result is cached in the armsmc cache folder (:func:`armsmc.io.private_cache_dir`)
    as JSON expression trees (:func:`armsmc.models.paper.expr_to_tree`), under a key that hashes
    this module's source, ``n`` and the SymPy version; a file that does not verify is
    ignored and rewritten, as for :func:`armsmc.models.paper.derive`.

    Raises
    ------
    ParameterError
        ``n`` is not an integer in 1 … 6.
    CacheError
        The cache folder is not private.
    """
    from . import expr_cache

    check_n(n)
    key = Path(__file__).read_bytes() + f"\0n={n}\0".encode() + sp.__version__.encode()
    path = expr_cache.cache_file(f"planar-{n}", key)
    s = symbols(n)
    hit = expr_cache.load(path, s, n, matrices=("B", "C"), vectors=("G", "Cqdot"),
                          scalars=("T", "P"))  # fmt: skip
    if hit is not None:
        return PlanarModel(n=n, syms=s, **hit)
    m = derive_planar_uncached(n)
    expr_cache.store(path, matrices={"B": m.B, "C": m.C}, vectors={"G": m.G, "Cqdot": m.Cqdot},
                     scalars={"T": m.T, "P": m.P})  # fmt: skip
    return m
