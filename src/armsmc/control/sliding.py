"""The sliding-mode family (SMC, PDSMC and the paper's NSMC share one law).

``s = K_e e + K_v ė + γ sig(e)^μ`` (SMC: ``K_e = λ, K_v = 1, γ = 0``; PDSMC: ``γ = 0``);
the equivalent control ``τ_eq = C q̇ + G + B [q̈_d − K_v⁻¹ (K_e ė + φ'(e) ė)]`` on the
nominal model; the reaching term ``decoupled`` ``−B K_v⁻¹ K_s w(s)``, ``torque``
``−K_s w(s)`` or ``paper`` ``+K_s sign(s)`` (eq. 22 as printed); the switching function
``w``: ``sign``, ``sat`` = clip(s/φ, −1, 1), ``tanh`` = tanh(s/φ).
"""

from __future__ import annotations

import casadi as ca

from ..errors import check_choice
from .base import ArmSX, Law, LawOutput, Reference, arm_sx, solve_spd, unpack_gains

#: Switching functions ``w(s)`` of the sliding laws (``--switching``).
SWITCHING = ("sign", "sat", "tanh")
#: Reaching terms (``--reaching``): see the module docstring.
REACHING = ("decoupled", "torque", "paper")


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


def torque(spec, e: ca.SX, de: ca.SX, ref: Reference, p: ca.SX, cfg: ca.SX, nom: ArmSX,
           xc: ca.SX | None = None) -> LawOutput:  # fmt: skip
    """The sliding law (before any torque limit): ``τ``, ``s``, ``τ_eq``, ``τ_s``."""
    return LawOutput(*_torque(spec, e, de, ref, p, cfg, nom), ca.SX(0, 1))


def _torque(spec, e: ca.SX, de: ca.SX, ref: Reference, p: ca.SX, cfg: ca.SX, nom: ArmSX):
    Ke, Kv, Ks, _, _ = unpack_gains(p)
    s = surface(e, de, p)
    a_eq = ref.ddqd - (Ke * de + dphi_de(e, p) * de) / Kv
    if nom.rnea is not None and spec.reaching == "decoupled":
        # A described arm: one Newton–Euler pass gives B a + C q̇ + G for the whole law.
        tau = nom.inverse_dynamics(a_eq - Ks * switch(s, spec.switching, cfg[0]) / Kv)
        tau_eq = nom.inverse_dynamics(a_eq)
        return tau, s, tau_eq, tau - tau_eq
    tau_eq = nom.h + ca.mtimes(nom.B, a_eq) if nom.rnea is None else nom.inverse_dynamics(a_eq)
    if spec.reaching == "decoupled":
        tau_s = -ca.mtimes(nom.B, Ks * switch(s, spec.switching, cfg[0]) / Kv)
    elif spec.reaching == "torque":
        tau_s = -Ks * switch(s, spec.switching, cfg[0])
    else:  # "paper": eq. 22 exactly as printed
        tau_s = Ks * ca.sign(s)
    return tau_eq + tau_s, s, tau_eq, tau_s


def nominal_accel(spec, x, e, de, ref: Reference, p, arm, cfg, d, xc=None) -> ca.SX:
    """``q̈`` with the law substituted into the nominal plant (see
    :func:`armsmc.control.laws.nominal_accel`)."""
    Ke, Kv, Ks, _, _ = unpack_gains(p)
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


#: The compiled sliding law of SMC, PDSMC and NSMC (they differ in the gains they fill in).
LAW = Law(
    "sliding",
    (("kp", True), ("kd", True), ("Ks", False), ("gamma", False), ("mu", False)),
    torque,
    nominal_accel,
    options=True,
)
