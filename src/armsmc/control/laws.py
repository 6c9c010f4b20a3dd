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
from ..expr import canonical
from ..params import arm_joints, arm_param_names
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
from .family import family
from .registry import laws as _laws
from .scenario import Scenario
from .sliding import REACHING, SWITCHING, dphi_de, sig, surface, switch

#: The closed loop and, for its users (the audits, the region check), the building blocks
#: it is made of, re-exported from :mod:`.base` and :mod:`.sliding`.
__all__ = [
    "LAWS", "NOMINAL_LAWS", "ArmSX", "ClosedLoop", "LawSpec", "Layout",
    "Reference", "arm_sx", "closed_loop", "control", "dphi_de", "limit", "nominal_accel",
    "nominal_applies", "plant_accel", "reference", "sig", "solve_spd", "surface", "switch",
    "unpack_gains",
]  # fmt: skip

#: Every compiled law by its key (each family brings its own: :mod:`.registry`).
LAWS = _laws()
#: Laws whose closed loop simplifies when the plant is the nominal model (``B⁻¹ B = I``).
NOMINAL_LAWS = tuple(k for k, law in LAWS.items() if law.nominal_accel is not None)


@dataclass(frozen=True)
class LawSpec:
    """The compile-time structure of a closed loop.

    Attributes
    ----------
    law : str
        The compiled law (:data:`LAWS`: ``sliding`` for SMC, PDSMC and NSMC, ``pd``,
        ``ct`` for computed torque / LQR, …).
    reaching, switching : str
        See module docstring; only the laws that take them (the sliding law) use them.
    reference : tuple of str
        ``q_d(t)`` expressions (kept as their canonical text).
    nominal_plant : bool
        The closed loop with ``B⁻¹ B`` cancelled (valid only for the nominal plant).
    arm : str
        The arm's key.
    held : bool
        A sampled-data controller: the law is evaluated at the control instants and its
        torque held (:class:`~armsmc.params.Numerics` ``control_period``).
    """

    law: str = "sliding"
    reaching: str = "decoupled"
    switching: str = "sign"
    reference: tuple[str, ...] = ("sin(4.17*t)", "1.2*sin(5.11*t)")
    nominal_plant: bool = False
    arm: str = "paper"
    held: bool = False

    def __post_init__(self) -> None:
        check_choice("law", self.law, list(LAWS))
        check_choice("reaching", self.reaching, REACHING)
        check_choice("switching", self.switching, SWITCHING)
        n = arm_joints(self.arm)
        if isinstance(self.reference, str) or len(self.reference) != n:
            raise ParameterError(
                f"LawSpec.reference needs {n} expressions for the {self.arm} arm; "
                f"got {len(self.reference)}"
            )
        # Only the canonical text of each expression is kept (it names the library and is
        # what the generated code is built from; the user's string goes no further).
        ref = tuple(canonical(x, what=f"reference.qd{i + 1}") for i, x in enumerate(self.reference))
        object.__setattr__(self, "reference", ref)
        for flag in ("nominal_plant", "held"):
            if not isinstance(getattr(self, flag), bool):
                raise ParameterError(f"{flag} must be True or False; got {getattr(self, flag)!r}")
        if self.nominal_plant and self.law not in NOMINAL_LAWS:
            raise ParameterError(
                f"nominal_plant=True is only defined for the laws {', '.join(NOMINAL_LAWS)} "
                f"(where B⁻¹B cancels); got law {self.law!r}"
            )
        if self.nominal_plant and self.held:
            raise ParameterError("nominal_plant=True needs the law at every stage (held=False)")

    @classmethod
    def for_scenario(cls, scn: Scenario, controller: str | None = None) -> LawSpec:
        """The structure used by ``controller`` (default: the scenario's) in ``scn``."""
        law = family(controller or scn.controller).law
        held = scn.numerics.hold_steps > 0
        ref, arm = tuple(scn.reference), scn.arm.model
        if law.options:
            return cls(law.name, scn.reaching, scn.switching, ref, arm=arm, held=held)
        # reaching/switching do not enter the law: normalise so they share one library.
        return cls(law.name, "decoupled", "sign", ref, arm=arm, held=held)

    @classmethod
    def for_rollout(cls, scn: Scenario, controller: str | None = None) -> LawSpec:
        """The structure the fast rollouts use for ``controller`` in ``scn``.

        This is :meth:`for_scenario` with ``nominal_plant=True`` exactly when the
        specialisation is valid: the plant equals the nominal model (same parameters, no
        friction) and there is no torque limit, the law cancels ``B⁻¹ B`` (sliding family,
        computed torque) and it is evaluated at every stage (not held). Otherwise it is
        :meth:`for_scenario` unchanged.
        """
        spec = cls.for_scenario(scn, controller)
        if spec.law in NOMINAL_LAWS and not spec.held and nominal_applies(scn):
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
    def law_object(self):
        """The :class:`~armsmc.control.base.Law` of :attr:`law`."""
        return LAWS[self.law]

    @property
    def tag(self) -> str:
        from ..models.arm import c_tag

        nom = "_nominal" if self.nominal_plant else ""
        held = "_held" if self.held else ""
        arm = "" if self.arm == "paper" else "_" + c_tag(self.arm)
        if self.law_object.options:
            return f"{self.law}_{self.reaching}_{self.switching}{nom}{held}{arm}"
        return f"{self.law}{nom}{held}{arm}"


def nominal_applies(scn: Scenario) -> bool:
    """Whether ``scn`` simulates the nominal model without a torque limit and without
    friction (the condition of the ``nominal_plant`` specialisation)."""
    return scn.system.nominal


def control(
    spec: LawSpec,
    x: ca.SX,
    ref: Reference,
    p: ca.SX,
    arm: ca.SX,
    cfg: ca.SX,
    xc: ca.SX | None = None,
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
        The law's vector (:meth:`armsmc.control.base.Law.param_names`), nominal parameters,
        ``[phi, lim1 … limn]``.
    xc : SX, optional
        The law's own states (super-twisting's ``v``); empty for a law without.
    parts : bool
        Return the whole :class:`~armsmc.control.base.LawOutput` (``τ_eq``, ``τ_s`` for the
        audit, the states' derivative).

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
    xc = ca.SX(0, 1) if xc is None else xc
    out = spec.law_object.torque(spec, e, de, ref, p, cfg, nom, xc)
    return out if parts else (out.tau, out.s)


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
    spec: LawSpec, x: ca.SX, ref: Reference, p: ca.SX, arm: ca.SX, cfg: ca.SX, d: ca.SX,
    xc: ca.SX | None = None,
) -> ca.SX:  # fmt: skip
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
    xc = ca.SX(0, 1) if xc is None else xc
    return spec.law_object.nominal_accel(spec, x, e, de, ref, p, arm, cfg, d, xc)


@dataclass(frozen=True)
class ClosedLoop:
    """Symbols and expressions of one closed loop, shared by codegen and the audit.

    ``xdot`` is ``(q̇, q̈)`` with the law's torque (limited) applied at the same instant;
    ``xc_dot`` the derivative of the law's own states ``xc`` (empty for most laws). For a
    held (sampled-data) spec, ``xdot_held`` is ``(q̇, q̈)`` driven by the held torque
    ``tau_h`` (a symbol; the limit applied) instead.
    """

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
    xc: ca.SX = ca.SX(0, 1)
    xc_dot: ca.SX = ca.SX(0, 1)
    tau_h: ca.SX = ca.SX(0, 1)
    xdot_held: ca.SX = ca.SX(0, 1)


def closed_loop(spec: LawSpec) -> ClosedLoop:
    """Build the closed loop ``ẋ = f(x, t, p, arm, plant, cfg, d)`` for ``spec``."""
    ref = reference(spec.reference)
    lay = spec.layout
    law = spec.law_object
    n_par = len(arm_param_names(spec.arm))
    x = ca.SX.sym("x", 2 * lay.n)
    p = ca.SX.sym("p", law.n_params(lay.n))
    arm = ca.SX.sym("arm", n_par)
    plant = ca.SX.sym("plant", n_par)
    cfg = ca.SX.sym("cfg", lay.n_cfg)
    d = ca.SX.sym("d", lay.n)
    xc = ca.SX.sym("xc", law.states * lay.n)
    out = control(spec, x, ref, p, arm, cfg, xc, parts=True)
    tau_raw, s = out.tau, out.s
    tau = limit(tau_raw, cfg)
    if spec.nominal_plant:
        ddq = nominal_accel(spec, x, ref, p, arm, cfg, d, xc)
    else:
        ddq = plant_accel(x, tau, plant, d, spec.arm)
    xdot = ca.vertcat(x[lay.dq], ddq)
    tau_h, xdot_held = ca.SX(0, 1), ca.SX(0, 1)
    if spec.held:
        tau_h = ca.SX.sym("tau_h", lay.n)
        xdot_held = ca.vertcat(x[lay.dq], plant_accel(x, limit(tau_h, cfg), plant, d, spec.arm))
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
        xc=xc,
        xc_dot=out.state_dot,
        tau_h=tau_h,
        xdot_held=xdot_held,
    )
