"""Sliding surfaces, control laws and the closed loop, built symbolically with CasADi.

Stage 2 of the pipeline. Everything here is docs/mathematics.md written as CasADi SX expressions:

- surfaces ``s = K_e e + K_v ė + φ(e)`` with ``φ(e) = γ sig(e)^μ`` (SMC: ``K_e = λ,
  K_v = 1, γ = 0``; PDSMC: ``γ = 0``; NSMC: all terms), ``sig(e)^μ = sign(e)|e|^μ``;
- the equivalent control ``τ_eq = C q̇ + G + B [q̈_d − K_v⁻¹ (K_e ė + φ'(e) ė)]`` on the
  nominal model, ``φ'(e) ė = γ μ |e|^(μ−1) ė``;
- the reaching term: ``decoupled`` ``−B K_v⁻¹ K_s w(s)``, ``torque`` ``−K_s w(s)``,
  ``paper`` ``+K_s sign(s)`` (eq. 22 as printed);
- switching ``w``: ``sign``, ``sat`` = clip(s/φ, −1, 1), ``tanh`` = tanh(s/φ);
- PD ``τ = −k_p e − k_d ė`` and computed torque ``τ = B (q̈_d − k_p e − k_d ė) + C q̇ + G``;
- the plant ``q̈ = B_p⁻¹ (sat(τ) − C_p q̇ − G_p) + d``.

Runtime inputs (so one compiled library serves every candidate): the gain vector
``p = [kp1, kd1, …, kpn, kdn, Ks, gamma, mu]`` (:func:`armsmc.params.gain_names`), the
nominal and plant parameters ``[M1 … Mn, L1 … Ln, g]``, and
``cfg = [phi, tau_lim1 … tau_limn]`` (an infinite limit means none). Structural choices
(arm model, law, reaching, switching, reference) are compile-time; every size comes from
the arm's joint count (:class:`Layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import casadi as ca

from ..errors import ParameterError, check_choice
from ..expr import reference_functions
from ..models import paper as model
from ..models.symcas import matrix_to_casadi
from ..params import (
    CONTROLLERS,
    REACHING,
    SLIDING,
    SWITCHING,
    Scenario,
    arm_joints,
    arm_param_names,
)

#: Which compiled law each controller uses.
LAW_OF = {"pd": "pd", "smc": "sliding", "pdsmc": "sliding", "nsmc": "sliding", "ctlqr": "ct"}
LAWS = ("sliding", "pd", "ct")
#: Laws whose closed loop simplifies when the plant is the nominal model (``B⁻¹ B = I``).
NOMINAL_LAWS = ("sliding", "ct")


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
class LawSpec:
    """The compile-time structure of a closed loop.

    Attributes
    ----------
    law : str
        ``sliding`` (SMC, PDSMC, NSMC), ``pd`` or ``ct`` (computed torque / LQR).
    reaching, switching : str
        See module docstring; ignored by ``pd`` and ``ct``.
    reference : tuple of str
        ``q_d(t)`` expressions.
    """

    law: str = "sliding"
    reaching: str = "decoupled"
    switching: str = "sign"
    reference: tuple[str, ...] = ("sin(4.17*t)", "1.2*sin(5.11*t)")
    nominal_plant: bool = False
    arm: str = "paper"

    def __post_init__(self) -> None:
        check_choice("law", self.law, LAWS)
        check_choice("reaching", self.reaching, REACHING)
        check_choice("switching", self.switching, SWITCHING)
        n = arm_joints(self.arm)
        if len(self.reference) != n:
            raise ParameterError(
                f"LawSpec.reference needs {n} expressions for the {self.arm} arm; "
                f"got {len(self.reference)}"
            )
        if not isinstance(self.nominal_plant, bool):
            raise ParameterError(f"nominal_plant must be True or False; got {self.nominal_plant!r}")
        if self.nominal_plant and self.law not in NOMINAL_LAWS:
            raise ParameterError(
                f"nominal_plant=True is only defined for the laws {', '.join(NOMINAL_LAWS)} "
                f"(where B⁻¹B cancels); got law {self.law!r}"
            )

    @classmethod
    def for_scenario(cls, scn: Scenario, controller: str | None = None) -> LawSpec:
        """The structure used by ``controller`` (default: the scenario's) in ``scn``."""
        c = check_choice("controller", controller or scn.controller, CONTROLLERS)
        arm = scn.arm.model
        if c in SLIDING:
            return cls("sliding", scn.reaching, scn.switching, tuple(scn.reference), arm=arm)
        # reaching/switching do not enter PD or CT: normalise so they share one library.
        return cls(LAW_OF[c], "decoupled", "sign", tuple(scn.reference), arm=arm)

    @classmethod
    def for_rollout(cls, scn: Scenario, controller: str | None = None) -> LawSpec:
        """The structure the fast rollouts use for ``controller`` in ``scn``.

        This is :meth:`for_scenario` with ``nominal_plant=True`` exactly when the
        specialisation is valid: the plant equals the nominal model (same five parameters)
        and there is no torque limit, and the law cancels ``B⁻¹ B`` (sliding family, computed
        torque). Otherwise it is :meth:`for_scenario` unchanged.
        """
        spec = cls.for_scenario(scn, controller)
        if spec.law in NOMINAL_LAWS and nominal_applies(scn):
            return replace(spec, nominal_plant=True)
        return spec

    @property
    def n(self) -> int:
        """Number of joints of the arm."""
        return arm_joints(self.arm)

    @property
    def layout(self) -> Layout:
        return Layout(self.n)

    @property
    def tag(self) -> str:
        nom = "_nominal" if self.nominal_plant else ""
        arm = "" if self.arm == "paper" else "_" + self.arm.replace("-", "")
        if self.law == "sliding":
            return f"sliding_{self.reaching}_{self.switching}{nom}{arm}"
        return f"{self.law}{nom}{arm}"


def nominal_applies(scn: Scenario) -> bool:
    """Whether ``scn`` simulates the nominal model without a torque limit (the condition of
    the ``nominal_plant`` specialisation)."""
    return scn.torque_limit is None and scn.plant_params.as_vector() == scn.arm.as_vector()


@dataclass(frozen=True)
class ArmSX:
    """``B``, ``C q̇`` and ``G`` as SX in given state and parameter symbols."""

    B: ca.SX
    Cq: ca.SX
    G: ca.SX


@lru_cache(maxsize=8)
def _model_functions(arm: str = "paper") -> tuple[ca.Function, ca.Function, ca.Function]:
    """``B``, ``C q̇``, ``G`` of the arm model ``arm`` as CasADi functions of
    ``(x, par)``."""
    if arm != "paper":
        from ..models.arm import load_arm

        return load_arm(arm).casadi_functions()
    m = model.derive()
    names = model.STATE_NAMES + model.PARAM_NAMES
    X = {n: ca.SX.sym(n) for n in names}
    env = {m.syms[n]: X[n] for n in names}
    args = [ca.vertcat(*(X[n] for n in model.STATE_NAMES)),
            ca.vertcat(*(X[n] for n in model.PARAM_NAMES))]  # fmt: skip
    fB = ca.Function("B", args, [matrix_to_casadi(m.B, env)])
    fCq = ca.Function("Cq", args, [matrix_to_casadi(m.Cqdot, env)])
    fG = ca.Function("G", args, [matrix_to_casadi(m.G, env)])
    return fB, fCq, fG


def arm_sx(x: ca.SX, par: ca.SX, arm: str = "paper") -> ArmSX:
    """The model ``arm`` at state ``x = (q, q̇)`` and parameters ``par = [M1 … g]``."""
    fB, fCq, fG = _model_functions(arm)
    return ArmSX(fB(x, par), fCq(x, par), fG(x, par))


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


def sig(e: ca.SX, mu: ca.SX) -> ca.SX:
    """``sig(e)^μ = sign(e) |e|^μ`` elementwise."""
    return ca.sign(e) * ca.fabs(e) ** mu


def _abs_pow_m1(e: ca.SX, mu: ca.SX) -> ca.SX:
    """``|e|^(μ−1)``, the one ``pow`` per joint that ``s`` and ``φ'`` share."""
    return ca.fabs(e) ** (mu - 1)


def surface(e: ca.SX, de: ca.SX, p: ca.SX) -> ca.SX:
    """``s = K_e e + K_v ė + γ sig(e)^μ`` (per joint).

    ``sig(e)^μ`` is formed as ``e |e|^(μ−1)`` (``sign(e)|e| = e`` exactly) so that it
    shares its ``pow`` with :func:`dphi_de`: one ``pow`` per joint and stage instead of
    two, equal to ``sign(e)|e|^μ`` up to rounding.
    """
    Ke, Kv, _, gamma, mu = unpack_gains(p)
    return Ke * e + Kv * de + gamma * (e * _abs_pow_m1(e, mu))


def dphi_de(e: ca.SX, p: ca.SX) -> ca.SX:
    """``φ'(e) = γ μ |e|^(μ−1)`` elementwise (``|0|^0 = 1``, as C's ``pow`` gives)."""
    _, _, _, gamma, mu = unpack_gains(p)
    return gamma * mu * _abs_pow_m1(e, mu)


def switch(s: ca.SX, kind: str, phi: ca.SX) -> ca.SX:
    """The switching function ``w(s)``."""
    check_choice("switching", kind, SWITCHING)
    if kind == "sign":
        return ca.sign(s)
    if kind == "sat":
        return ca.fmin(ca.fmax(s / phi, -1.0), 1.0)
    return ca.tanh(s / phi)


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


def control(
    spec: LawSpec,
    x: ca.SX,
    ref: Reference,
    p: ca.SX,
    arm: ca.SX,
    cfg: ca.SX,
    *,
    parts: bool = False,
):
    """The control torque ``τ`` (before any torque limit) and the surface ``s``.

    Parameters
    ----------
    spec : LawSpec
    x : SX (2n)
        ``(q, q̇)``.
    ref : Reference
        ``q_d`` and derivatives, in the symbol ``ref.t``.
    p, arm, cfg : SX
        Gains (2n + 3), nominal parameters, ``[phi, lim1 … limn]``.
    parts : bool
        Also return ``(τ_eq, τ_s)`` for the sliding law (for the audit).

    Returns
    -------
    tau, s : SX (n), SX (n)
        For ``pd`` and ``ct``, ``s = K_e e + K_v ė`` (the PD "surface", for plots only).
    """
    lay = spec.layout
    q, dq = x[lay.q], x[lay.dq]
    e = q - ref.qd
    de = dq - ref.dqd
    Ke, Kv, Ks, _, _ = unpack_gains(p)
    nom = arm_sx(x, arm, spec.arm)
    if spec.law == "pd":
        tau = -Ke * e - Kv * de
        s = Ke * e + Kv * de
        return (tau, s, tau, ca.SX.zeros(lay.n)) if parts else (tau, s)
    if spec.law == "ct":
        v = ref.ddqd - Ke * e - Kv * de
        tau = ca.mtimes(nom.B, v) + nom.Cq + nom.G
        s = Ke * e + Kv * de
        return (tau, s, tau, ca.SX.zeros(lay.n)) if parts else (tau, s)
    s = surface(e, de, p)
    tau_eq = nom.Cq + nom.G + ca.mtimes(nom.B, ref.ddqd - (Ke * de + dphi_de(e, p) * de) / Kv)
    if spec.reaching == "decoupled":
        tau_s = -ca.mtimes(nom.B, Ks * switch(s, spec.switching, cfg[0]) / Kv)
    elif spec.reaching == "torque":
        tau_s = -Ks * switch(s, spec.switching, cfg[0])
    else:  # "paper": eq. 22 exactly as printed
        tau_s = Ks * ca.sign(s)
    tau = tau_eq + tau_s
    return (tau, s, tau_eq, tau_s) if parts else (tau, s)


def limit(tau: ca.SX, cfg: ca.SX) -> ca.SX:
    """Per-joint torque limit ``clip(τ, −lim, lim)`` (``lim = inf``: no limit)."""
    lim = cfg[Layout(tau.numel()).tau_lim]
    return ca.fmin(ca.fmax(tau, -lim), lim)


def plant_accel(x: ca.SX, tau: ca.SX, plant: ca.SX, d: ca.SX, arm: str = "paper") -> ca.SX:
    """``q̈ = B_p⁻¹ (τ − C_p q̇ − G_p) + d`` of the model ``arm``."""
    pl = arm_sx(x, plant, arm)
    return solve_spd(pl.B, tau - pl.Cq - pl.G) + d


def nominal_accel(
    spec: LawSpec, x: ca.SX, ref: Reference, p: ca.SX, arm: ca.SX, cfg: ca.SX, d: ca.SX
) -> ca.SX:
    """``q̈`` of the closed loop with ``τ = τ_eq + τ_s`` substituted into the nominal plant.

    Valid only when the plant *is* the nominal model and ``τ`` is not limited
    (``spec.nominal_plant``): then ``B⁻¹ (τ − C q̇ − G)`` cancels to

    - sliding, ``decoupled``: ``q̈ = q̈_d − K_v⁻¹ (K_e ė + φ'(e) ė + K_s w(s)) + d``;
    - sliding, ``torque``/``paper``: ``q̈ = q̈_d − K_v⁻¹ (K_e ė + φ'(e) ė) + B⁻¹ τ_s + d``;
    - computed torque: ``q̈ = q̈_d − k_p e − k_d ė + d``.

    Mathematically equal to :func:`plant_accel` of :func:`control` there, with no ``C``,
    ``G`` and (decoupled, CT) no ``B`` left to evaluate; the two differ by rounding only.
    """
    if not spec.nominal_plant:
        raise ParameterError("nominal_accel needs a LawSpec with nominal_plant=True")
    lay = spec.layout
    e = x[lay.q] - ref.qd
    de = x[lay.dq] - ref.dqd
    Ke, Kv, Ks, _, _ = unpack_gains(p)
    if spec.law == "ct":
        return ref.ddqd - Ke * e - Kv * de + d
    s = surface(e, de, p)
    if spec.reaching == "decoupled":
        w = switch(s, spec.switching, cfg[0])
        return ref.ddqd - (Ke * de + dphi_de(e, p) * de + Ks * w) / Kv + d
    if spec.reaching == "torque":
        tau_s = -Ks * switch(s, spec.switching, cfg[0])
    else:  # "paper"
        tau_s = Ks * ca.sign(s)
    B = arm_sx(x, arm, spec.arm).B
    return ref.ddqd - (Ke * de + dphi_de(e, p) * de) / Kv + solve_spd(B, tau_s) + d


@dataclass(frozen=True)
class ClosedLoop:
    """Symbols and expressions of one closed loop, shared by codegen and the audit."""

    spec: LawSpec
    x: ca.SX  # (2n)
    t: ca.SX
    p: ca.SX
    arm: ca.SX
    plant: ca.SX
    cfg: ca.SX
    d: ca.SX
    tau: ca.SX  # applied (limited) torque
    tau_raw: ca.SX
    s: ca.SX
    e: ca.SX
    de: ca.SX
    xdot: ca.SX  # (2n)
    ref: Reference


def closed_loop(spec: LawSpec) -> ClosedLoop:
    """Build the closed loop ``ẋ = f(x, t, p, arm, plant, cfg, d)`` for ``spec``."""
    ref = reference(spec.reference)
    lay = spec.layout
    n_par = len(arm_param_names(spec.arm))
    x = ca.SX.sym("x", 2 * lay.n)
    p = ca.SX.sym("p", lay.n_p)
    arm = ca.SX.sym("arm", n_par)
    plant = ca.SX.sym("plant", n_par)
    cfg = ca.SX.sym("cfg", lay.n_cfg)
    d = ca.SX.sym("d", lay.n)
    tau_raw, s = control(spec, x, ref, p, arm, cfg)
    tau = limit(tau_raw, cfg)
    if spec.nominal_plant:
        ddq = nominal_accel(spec, x, ref, p, arm, cfg, d)
    else:
        ddq = plant_accel(x, tau, plant, d, spec.arm)
    xdot = ca.vertcat(x[lay.dq], ddq)
    return ClosedLoop(
        spec=spec,
        x=x,
        t=ref.t,
        p=p,
        arm=arm,
        plant=plant,
        cfg=cfg,
        d=d,
        tau=tau,
        tau_raw=tau_raw,
        s=s,
        e=x[lay.q] - ref.qd,
        de=x[lay.dq] - ref.dqd,
        xdot=xdot,
        ref=ref,
    )
