"""Building blocks every control law shares: the layout of the input vectors, the arm's
model terms as SX, the SPD solve, the gains unpacked, the reference and its derivatives.

Below the controller families (:mod:`.sliding`, :mod:`.pd`, :mod:`.computed_torque`) and
:mod:`.laws`, which assembles them into the closed loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca

from ..expr import reference_functions


@dataclass(frozen=True)
class LawOutput:
    """What a law gives at one state: the torque before any limit, the surface (for PD and
    computed torque the plot-only ``k_p e + k_d ė``), its two parts ``τ_eq`` and ``τ_s``
    (for the audit), and the derivative of the law's own states (empty for a law without
    state)."""

    tau: ca.SX
    s: ca.SX
    tau_eq: ca.SX
    tau_s: ca.SX
    state_dot: ca.SX


@dataclass(frozen=True)
class Law:
    """One compiled law: the vector it takes, its own states, and its CasADi builders.

    Attributes
    ----------
    name : str
        The key a :class:`~armsmc.control.laws.LawSpec` names it by (``sliding``, ``pd``,
        ``ct``, ``stsmc``).
    params : tuple of (str, bool)
        The roots of its parameter vector and whether each is per joint, in order: per-joint
        roots interleave (``kp1, kd1, kp2, …``), shared ones follow.
    torque : callable
        ``torque(spec, e, de, ref, p, cfg, nom, xc) -> LawOutput``.
    nominal_accel : callable or None
        ``q̈`` with the law substituted into the nominal plant (``B⁻¹B`` cancelled), for
        laws where that holds; ``nominal_accel(spec, x, e, de, ref, p, arm, cfg, d, xc)``.
    states : int
        Its own states per joint (super-twisting's ``v``: 1), integrated with the plant.
    options : bool
        Whether the reaching term and the switching function of the spec enter it.
    """

    name: str
    params: tuple[tuple[str, bool], ...]
    torque: object
    nominal_accel: object = None
    states: int = 0
    options: bool = False

    def param_names(self, n: int) -> tuple[str, ...]:
        per = [r for r, pj in self.params if pj]
        shared = [r for r, pj in self.params if not pj]
        return (*(f"{r}{i}" for i in range(1, n + 1) for r in per), *shared)

    def n_params(self, n: int) -> int:
        return len(self.param_names(n))

    def unpack(self, p: ca.SX) -> dict[str, ca.SX]:
        """Root → SX: a per-joint root as the column of its joints' entries, a shared one
        as its entry."""
        per = [r for r, pj in self.params if pj]
        shared = [r for r, pj in self.params if not pj]
        n = (p.numel() - len(shared)) // len(per)
        out = {r: ca.vertcat(*(p[len(per) * i + k] for i in range(n))) for k, r in enumerate(per)}
        out.update({r: p[len(per) * n + k] for k, r in enumerate(shared)})
        return out


@dataclass(frozen=True)
class Layout:
    """Sizes and positions of the closed loop's input vectors, from the arm's joint count.

    ``p`` (gains) is ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu``; ``arm`` and ``plant`` are
    the model's parameters (:func:`armsmc.params.arm_param_names`); ``cfg`` is
    ``[phi, tau_lim1 … tau_limn]``; the physical state is ``x = (q, q̇)``.
    """

    n: int

    @property
    def n_p(self) -> int:
        return 2 * self.n + 3

    @property
    def n_cfg(self) -> int:
        return 1 + self.n

    @property
    def q(self) -> slice:
        return slice(0, self.n)

    @property
    def dq(self) -> slice:
        return slice(self.n, 2 * self.n)

    @property
    def kp(self) -> slice:
        return slice(0, 2 * self.n, 2)

    @property
    def kd(self) -> slice:
        return slice(1, 2 * self.n, 2)

    @property
    def Ks(self) -> int:
        return 2 * self.n

    @property
    def gamma(self) -> int:
        return 2 * self.n + 1

    @property
    def mu(self) -> int:
        return 2 * self.n + 2

    @property
    def tau_lim(self) -> slice:
        return slice(1, 1 + self.n)


@dataclass(frozen=True)
class ArmSX:
    """``B``, ``C q̇`` and ``G`` as SX in given state and parameter symbols, and for a
    described arm ``bias = C q̇ + G`` from one Newton–Euler pass (``None`` for the planar
    arms, whose laws add ``C q̇ + G`` as they always have)."""

    B: ca.SX
    Cq: ca.SX
    G: ca.SX
    bias: ca.SX | None = None
    rnea: object = None

    @property
    def h(self) -> ca.SX:
        """``C q̇ + G``."""
        return self.Cq + self.G if self.bias is None else self.bias

    def inverse_dynamics(self, a: ca.SX) -> ca.SX:
        """``B a + C q̇ + G``: for a described arm one Newton–Euler pass with the
        acceleration ``a`` (no ``B`` formed), for the planar arms the sum itself."""
        if self.rnea is None:
            return self.h + ca.mtimes(self.B, a)
        return self.rnea(a)


@dataclass(frozen=True)
class ArmFunctions:
    """The CasADi functions of an arm model, each of ``(x, par)``: ``B``, ``C q̇``, ``G``;
    for a described arm also ``bias`` (``C q̇ + G`` from one Newton–Euler pass),
    ``inverse_dynamics`` (of ``(x, par, a)``: ``B a + C q̇ + G``), ``friction`` (``None``
    without friction) and ``aba`` (of ``(x, par, τ)``: ``q̈`` by the articulated-body
    algorithm, friction included); ``None`` each for the planar arms."""

    B: ca.Function
    Cq: ca.Function
    G: ca.Function
    bias: ca.Function | None = None
    inverse_dynamics: ca.Function | None = None
    friction: ca.Function | None = None
    aba: ca.Function | None = None


def arm_functions(arm: str = "paper") -> ArmFunctions:
    """:class:`ArmFunctions` of the arm model ``arm``, built once per arm (a changed arm
    file is a different arm: the cache is keyed by its description's digest)."""
    from ..models.arm import describe

    return _arm_functions(arm, describe(arm).digest)


@lru_cache(maxsize=8)
def _arm_functions(arm: str, digest: str | None) -> ArmFunctions:
    from ..models.arm import describe, load_arm

    fB, fCq, fG = load_arm(arm).casadi_functions()  # the paper's: the graphs it always had
    d = describe(arm)
    if d.closed_form:  # the planar arms' SymPy closed form: the laws add C q̇ + G
        return ArmFunctions(fB, fCq, fG)
    fF = d.friction_function() if d.has_friction else None
    return ArmFunctions(
        fB, fCq, fG, d.bias_function(), d.inverse_dynamics_function(), fF,
        d.forward_dynamics_function(),
    )  # fmt: skip


def _model_functions(arm: str = "paper") -> tuple[ca.Function, ca.Function, ca.Function]:
    """``(B, C q̇, G)`` of :func:`arm_functions`."""
    f = arm_functions(arm)
    return f.B, f.Cq, f.G


def friction_sx(x: ca.SX, par: ca.SX, arm: str = "paper") -> ca.SX | None:
    """The plant's joint friction ``F(q̇)`` of the model ``arm`` (``None``: no friction)."""
    f = arm_functions(arm).friction
    return None if f is None else f(x, par)


def arm_sx(x: ca.SX, par: ca.SX, arm: str = "paper") -> ArmSX:
    """The model ``arm`` at state ``x = (q, q̇)`` and parameters ``par`` (its
    :attr:`~armsmc.models.arm.Arm.param_names`)."""
    f = arm_functions(arm)
    B, Cq, G = f.B(x, par), f.Cq(x, par), f.G(x, par)
    if f.bias is None:
        return ArmSX(B, Cq, G)
    fid = f.inverse_dynamics
    return ArmSX(B, Cq, G, f.bias(x, par), lambda a: fid(x, par, a))


#: The plant's forward dynamics: composite rigid bodies and an SPD solve, or the
#: articulated-body algorithm (:func:`forward_dynamics`).
FORWARD_METHODS = ("crba", "aba")


def _crba_accel(x: ca.SX, tau: ca.SX, par: ca.SX, arm: str) -> ca.SX:
    """``B⁻¹ (τ − C q̇ − G − F(q̇))`` with ``B`` formed (CRBA) and solved by :func:`solve_spd`."""
    pl = arm_sx(x, par, arm)
    rhs = tau - pl.Cq - pl.G if pl.bias is None else tau - pl.bias
    fr = friction_sx(x, par, arm)
    if fr is not None:
        rhs = rhs - fr
    return solve_spd(pl.B, rhs)


def forward_method_counts(arm: str = "paper") -> dict[str, int]:
    """SX instructions of the plant's forward dynamics ``q̈(x, par, τ)`` of ``arm`` by each
    method of :data:`FORWARD_METHODS` (only ``crba`` for the planar arms, whose models are
    SymPy's closed forms)."""
    from ..models.arm import describe

    return _forward_counts(arm, describe(arm).digest)


@lru_cache(maxsize=8)
def _forward_counts(arm: str, digest: str | None) -> dict[str, int]:
    f = arm_functions(arm)
    n = f.B.size1_out(0)
    x = ca.SX.sym("x", 2 * n)
    par = ca.SX.sym("par", f.B.numel_in(1))
    tau = ca.SX.sym("tau", n)
    opts = {"cse": True}
    out = {"crba": ca.Function("fd", [x, par, tau], [_crba_accel(x, tau, par, arm)], opts)}
    if f.aba is not None:
        out["aba"] = ca.Function("fd", [x, par, tau], [f.aba(x, par, tau)], opts)
    return {k: fn.n_instructions() for k, fn in out.items()}


def forward_method(arm: str = "paper") -> str:
    """The method of :data:`FORWARD_METHODS` that the plant of ``arm`` uses: the one whose
    forward dynamics take fewer SX instructions (:func:`forward_method_counts`; CRBA on a
    tie, and always for the planar arms)."""
    counts = forward_method_counts(arm)
    return "aba" if counts.get("aba", math.inf) < counts["crba"] else "crba"


def forward_dynamics(x: ca.SX, tau: ca.SX, par: ca.SX, arm: str = "paper") -> ca.SX:
    """The plant's ``q̈ = B⁻¹ (τ − C q̇ − G − F(q̇))`` at parameters ``par``, by the cheaper of
    the two methods (:func:`forward_method`)."""
    if forward_method(arm) == "aba":
        return arm_functions(arm).aba(x, par, tau)
    return _crba_accel(x, tau, par, arm)


def solve_spd(B: ca.SX, rhs: ca.SX) -> ca.SX:
    """``B⁻¹ rhs`` for a symmetric positive definite ``B`` (the inertia matrix), in closed
    form without a symbolic factorisation routine: ``rhs/B`` for one joint, Cramer's rule
    for two (the paper's arm; the expression its generated code has always used), and for
    more a root-free LDLᵀ elimination (no pivoting is needed for an SPD matrix)."""
    n = B.size1()
    if n == 1:
        return rhs / B
    if n == 2:
        det = B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0]
        return ca.vertcat(
            (B[1, 1] * rhs[0] - B[0, 1] * rhs[1]) / det,
            (B[0, 0] * rhs[1] - B[1, 0] * rhs[0]) / det,
        )
    L = [[None] * n for _ in range(n)]
    D = [None] * n
    for j in range(n):
        D[j] = B[j, j] - sum((L[j][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            acc = B[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
            L[i][j] = acc / D[j]
    y = [None] * n
    for i in range(n):
        y[i] = rhs[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
    z = [y[i] / D[i] for i in range(n)]
    out = [None] * n
    for i in reversed(range(n)):
        out[i] = z[i] - sum((L[k][i] * out[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*out)


def unpack_gains(p: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """``(K_e, K_v, K_s, γ, μ)`` from ``p = [kp1, kd1, …, kpn, kdn, Ks, gamma, mu]``."""
    lay = Layout((p.numel() - 3) // 2)
    Ke = ca.vertcat(*(p[i] for i in range(lay.kp.start, lay.kp.stop, 2)))
    Kv = ca.vertcat(*(p[i] for i in range(lay.kd.start, lay.kd.stop, 2)))
    return Ke, Kv, p[lay.Ks], p[lay.gamma], p[lay.mu]


@dataclass(frozen=True)
class Reference:
    """``t`` and ``q_d, q̇_d, q̈_d`` as SX in it."""

    t: ca.SX
    qd: ca.SX
    dqd: ca.SX
    ddqd: ca.SX


def reference(texts: tuple[str, ...]) -> Reference:
    """Parse the reference expressions and differentiate them symbolically."""
    return Reference(*reference_functions(tuple(texts)))
