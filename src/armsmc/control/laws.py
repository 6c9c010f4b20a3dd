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
``p = [kp1, kd1, kp2, kd2, Ks, gamma, mu]``, the nominal and plant parameters
``[M1, M2, L1, L2, g]``, and ``cfg = [phi, tau_lim1, tau_lim2]`` (an infinite limit means
none). Structural choices (law, reaching, switching, reference) are compile-time.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import casadi as ca

from ..errors import ParameterError, check_choice
from ..expr import reference_functions
from ..models import paper as model
from ..models.symcas import matrix_to_casadi
from ..params import CONTROLLERS, REACHING, SLIDING, SWITCHING, Scenario

#: Which compiled law each controller uses.
LAW_OF = {"pd": "pd", "smc": "sliding", "pdsmc": "sliding", "nsmc": "sliding", "ctlqr": "ct"}
LAWS = ("sliding", "pd", "ct")
#: Laws whose closed loop simplifies when the plant is the nominal model (``B⁻¹ B = I``).
NOMINAL_LAWS = ("sliding", "ct")

N_P, N_ARM, N_CFG = 7, 5, 3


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
    reference: tuple[str, str] = ("sin(4.17*t)", "1.2*sin(5.11*t)")
    nominal_plant: bool = False

    def __post_init__(self) -> None:
        check_choice("law", self.law, LAWS)
        check_choice("reaching", self.reaching, REACHING)
        check_choice("switching", self.switching, SWITCHING)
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
        if c in SLIDING:
            return cls("sliding", scn.reaching, scn.switching, tuple(scn.reference))
        # reaching/switching do not enter PD or CT: normalise so they share one library.
        return cls(LAW_OF[c], "decoupled", "sign", tuple(scn.reference))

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
    def tag(self) -> str:
        nom = "_nominal" if self.nominal_plant else ""
        if self.law == "sliding":
            return f"sliding_{self.reaching}_{self.switching}{nom}"
        return f"{self.law}{nom}"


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


@lru_cache(maxsize=1)
def _model_functions() -> tuple[ca.Function, ca.Function, ca.Function]:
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


def arm_sx(x: ca.SX, par: ca.SX) -> ArmSX:
    """The derived model at state ``x = (q, q̇)`` and parameters ``par = [M1..g]``."""
    fB, fCq, fG = _model_functions()
    return ArmSX(fB(x, par), fCq(x, par), fG(x, par))


def solve2(B: ca.SX, rhs: ca.SX) -> ca.SX:
    """Closed-form ``B⁻¹ rhs`` for a 2×2 matrix (no symbolic factorisation)."""
    det = B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0]
    return ca.vertcat(
        (B[1, 1] * rhs[0] - B[0, 1] * rhs[1]) / det,
        (B[0, 0] * rhs[1] - B[1, 0] * rhs[0]) / det,
    )


def unpack_gains(p: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """``(K_e, K_v, K_s, γ, μ)`` from ``p = [kp1, kd1, kp2, kd2, Ks, gamma, mu]``."""
    Ke = ca.vertcat(p[0], p[2])
    Kv = ca.vertcat(p[1], p[3])
    return Ke, Kv, p[4], p[5], p[6]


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


def reference(texts: tuple[str, str]) -> Reference:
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
    x : SX (4)
        ``(q, q̇)``.
    ref : Reference
        ``q_d`` and derivatives, in the symbol ``ref.t``.
    p, arm, cfg : SX
        Gains (7), nominal parameters (5), ``[phi, lim1, lim2]``.
    parts : bool
        Also return ``(τ_eq, τ_s)`` for the sliding law (for the audit).

    Returns
    -------
    tau, s : SX (2), SX (2)
        For ``pd`` and ``ct``, ``s = K_e e + K_v ė`` (the PD "surface", for plots only).
    """
    q, dq = x[0:2], x[2:4]
    e = q - ref.qd
    de = dq - ref.dqd
    Ke, Kv, Ks, _, _ = unpack_gains(p)
    nom = arm_sx(x, arm)
    if spec.law == "pd":
        tau = -Ke * e - Kv * de
        s = Ke * e + Kv * de
        return (tau, s, tau, ca.SX.zeros(2)) if parts else (tau, s)
    if spec.law == "ct":
        v = ref.ddqd - Ke * e - Kv * de
        tau = ca.mtimes(nom.B, v) + nom.Cq + nom.G
        s = Ke * e + Kv * de
        return (tau, s, tau, ca.SX.zeros(2)) if parts else (tau, s)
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
    lim = cfg[1:3]
    return ca.fmin(ca.fmax(tau, -lim), lim)


def plant_accel(x: ca.SX, tau: ca.SX, plant: ca.SX, d: ca.SX) -> ca.SX:
    """``q̈ = B_p⁻¹ (τ − C_p q̇ − G_p) + d``."""
    pl = arm_sx(x, plant)
    return solve2(pl.B, tau - pl.Cq - pl.G) + d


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
    e = x[0:2] - ref.qd
    de = x[2:4] - ref.dqd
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
    B = arm_sx(x, arm).B
    return ref.ddqd - (Ke * de + dphi_de(e, p) * de) / Kv + solve2(B, tau_s) + d


@dataclass(frozen=True)
class ClosedLoop:
    """Symbols and expressions of one closed loop, shared by codegen and the audit."""

    spec: LawSpec
    x: ca.SX  # (4)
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
    xdot: ca.SX  # (4)
    ref: Reference


def closed_loop(spec: LawSpec) -> ClosedLoop:
    """Build the closed loop ``ẋ = f(x, t, p, arm, plant, cfg, d)`` for ``spec``."""
    ref = reference(spec.reference)
    x = ca.SX.sym("x", 4)
    p = ca.SX.sym("p", N_P)
    arm = ca.SX.sym("arm", N_ARM)
    plant = ca.SX.sym("plant", N_ARM)
    cfg = ca.SX.sym("cfg", N_CFG)
    d = ca.SX.sym("d", 2)
    tau_raw, s = control(spec, x, ref, p, arm, cfg)
    tau = limit(tau_raw, cfg)
    if spec.nominal_plant:
        ddq = nominal_accel(spec, x, ref, p, arm, cfg, d)
    else:
        ddq = plant_accel(x, tau, plant, d)
    xdot = ca.vertcat(x[2:4], ddq)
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
        e=x[0:2] - ref.qd,
        de=x[2:4] - ref.dqd,
        xdot=xdot,
        ref=ref,
    )
