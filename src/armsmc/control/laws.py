"""The closed loop, built symbolically with CasADi from one controller family's law.

Stage 2 of the pipeline: docs/mathematics.md written as CasADi SX expressions. Each family
builds its torque in a module of its own (:mod:`.sliding`, :mod:`.pd`,
:mod:`.computed_torque`, on the blocks of :mod:`.base`); this module holds the compile-time
structure (:class:`LawSpec`), the torque limit, the plant and :func:`closed_loop`:

- surfaces ``s = K_e e + K_v ė + φ(e)`` with ``φ(e) = γ sig(e)^μ`` (SMC: ``K_e = λ,
  K_v = 1, γ = 0``; PDSMC: ``γ = 0``; NSMC: all terms), ``sig(e)^μ = sign(e)|e|^μ``;
- the equivalent control ``τ_eq = C q̇ + G + B [q̈_d − K_v⁻¹ (K_e ė + φ'(e) ė)]`` on the
  nominal model, ``φ'(e) ė = γ μ |e|^(μ−1) ė``;
- the reaching term: ``decoupled`` ``−B K_v⁻¹ K_s w(s)``, ``torque`` ``−K_s w(s)``,
  ``paper`` ``+K_s sign(s)`` (eq. 22 as printed);
- switching ``w``: ``sign``, ``sat`` = clip(s/φ, −1, 1), ``tanh`` = tanh(s/φ);
- PD ``τ = −k_p e − k_d ė`` and computed torque ``τ = B (q̈_d − k_p e − k_d ė) + C q̇ + G``;
- the plant ``q̈ = B_p⁻¹ (sat(τ) − C_p q̇ − G_p − F_p(q̇)) + d`` (``F_p``: joint friction of
  a described arm; the laws do not compensate it).

Runtime inputs (so one compiled library serves every candidate): the gain vector
``p = [kp1, kd1, …, kpn, kdn, Ks, gamma, mu]`` (:func:`armsmc.params.gain_names`), the
nominal and plant parameters ``[M1 … Mn, L1 … Ln, g]``, and
``cfg = [phi, tau_lim1 … tau_limn]`` (an infinite limit means none). Structural choices
(arm model, law, reaching, switching, reference) are compile-time; every size comes from
the arm's joint count (:class:`Layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca

from ..errors import ParameterError, check_choice
from ..params import (
    CONTROLLERS,
    REACHING,
    SLIDING,
    SWITCHING,
    Scenario,
    arm_has_friction,
    arm_joints,
    arm_param_names,
)
from . import computed_torque, pd, sliding
from .base import (
    ArmSX,
    Layout,
    Reference,
    _model_functions,  # noqa: F401  (warmed by the benchmark's cold start)
    arm_sx,
    forward_dynamics,
    reference,
    solve_spd,
    unpack_gains,
)
from .sliding import dphi_de, sig, surface, switch

#: The closed loop and, for its users (the audits, the region check), the building blocks
#: it is made of, re-exported from :mod:`.base` and :mod:`.sliding`.
__all__ = [
    "FAMILY", "LAWS", "LAW_OF", "NOMINAL_LAWS", "ArmSX", "ClosedLoop", "LawSpec", "Layout",
    "Reference", "arm_sx", "closed_loop", "control", "dphi_de", "limit", "nominal_accel",
    "nominal_applies", "plant_accel", "reference", "sig", "solve_spd", "surface", "switch",
    "unpack_gains",
]  # fmt: skip

#: The module that builds each law (:func:`control`, :func:`nominal_accel`).
FAMILY = {"sliding": sliding, "pd": pd, "ct": computed_torque}

#: Which compiled law each controller uses.
LAW_OF = {"pd": "pd", "smc": "sliding", "pdsmc": "sliding", "nsmc": "sliding", "ctlqr": "ct"}
LAWS = ("sliding", "pd", "ct")
#: Laws whose closed loop simplifies when the plant is the nominal model (``B⁻¹ B = I``).
NOMINAL_LAWS = ("sliding", "ct")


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
        from ..models.arm import c_tag

        nom = "_nominal" if self.nominal_plant else ""
        arm = "" if self.arm == "paper" else "_" + c_tag(self.arm)
        if self.law == "sliding":
            return f"sliding_{self.reaching}_{self.switching}{nom}{arm}"
        return f"{self.law}{nom}{arm}"


def nominal_applies(scn: Scenario) -> bool:
    """Whether ``scn`` simulates the nominal model without a torque limit and without
    friction (the condition of the ``nominal_plant`` specialisation)."""
    return (
        scn.effective_torque_limit is None
        and scn.plant_params.as_vector() == scn.arm.as_vector()
        and not arm_has_friction(scn.arm.model)
    )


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
    nom = arm_sx(x, arm, spec.arm)
    tau, s, tau_eq, tau_s = FAMILY[spec.law].torque(spec, e, de, ref, p, cfg, nom)
    return (tau, s, tau_eq, tau_s) if parts else (tau, s)


def limit(tau: ca.SX, cfg: ca.SX) -> ca.SX:
    """Per-joint torque limit ``clip(τ, −lim, lim)`` (``lim = inf``: no limit)."""
    lim = cfg[Layout(tau.numel()).tau_lim]
    return ca.fmin(ca.fmax(tau, -lim), lim)


def plant_accel(x: ca.SX, tau: ca.SX, plant: ca.SX, d: ca.SX, arm: str = "paper") -> ca.SX:
    """``q̈ = B_p⁻¹ (τ − C_p q̇ − G_p − F_p(q̇)) + d`` of the model ``arm`` (``F_p``: its
    joint friction, none for the planar arms), by the cheaper of CRBA + solve and the
    articulated-body algorithm (:func:`armsmc.control.base.forward_dynamics`)."""
    return forward_dynamics(x, tau, plant, arm) + d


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
    return FAMILY[spec.law].nominal_accel(spec, x, e, de, ref, p, arm, cfg, d)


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
