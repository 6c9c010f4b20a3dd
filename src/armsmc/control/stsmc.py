"""Super-twisting sliding-mode control (Levant's second-order sliding mode) on the NSMC
surface.

The surface is the paper's, ``s = K_e e + K_v ė + γ sig(e)^μ`` (per-joint ``kp_i, kd_i``,
shared ``γ, μ``). In place of the switching term, each joint gets the super-twisting input,
entering as the decoupled reaching term does::

    q̈_cmd = q̈_d − K_v⁻¹ (K_e ė + φ'(e) ė) − K_v⁻¹ w,
    w_i   = k1 |s_i|^½ sign(s_i) − v_i,     v̇_i = −k2 sign(s_i),

``τ = B q̈_cmd + C q̇ + G`` on the nominal model, and ``v`` is a state of the closed loop
(integrated with the plant; with a control period, advanced by one period at each control
instant). On the nominal plant the surface obeys ``ṡ = −k1 |s|^½ sign(s) + v + K_v d``,
``v̇ = −k2 sign(s)``: the super-twisting algorithm, which reaches ``s = ṡ = 0`` in finite
time when the derivative of the perturbation ``K_v ḋ`` is bounded by ``L`` and the gains
are large enough (e.g. ``k1 = 1.5 √L``, ``k2 = 1.1 L``). The audit holds it to the decrease of
the Moreno–Osorio Lyapunov function ``V = ζᵀ P ζ``, ``ζ = (|s|^½ sign(s), v)``
(:func:`lyapunov`).

Gains ``k1, k2`` are shared by the joints; defaults (our choice) ``k1 = 10``, ``k2 = 20``
with the PD surface of the paper's presets (``kp = 200``, ``kd = 30``, ``γ = 0``, ``μ = 1``);
default box ``k1 ∈ [0.1, 100]``, ``k2 ∈ [0.1, 1000]`` and NSMC's for the surface.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .base import ArmSX, Law, LawOutput, Reference
from .family import Family, Param
from .nsmc import KD, KP, MU

GAMMA = Param("gamma", False, 0.0, (0.0, 1000.0), rule="nonnegative")
MU1 = Param("mu", False, 1.0, MU.box, rule="atleast1", why=MU.why)
K1 = Param("k1", False, 10.0, (0.1, 100.0))
K2 = Param("k2", False, 20.0, (0.1, 1000.0))


def _surface(e: ca.SX, de: ca.SX, g: dict) -> tuple[ca.SX, ca.SX]:
    """``s`` and ``φ'(e) = γ μ |e|^(μ−1)`` (one ``pow`` per joint, shared)."""
    a = ca.fabs(e) ** (g["mu"] - 1)
    return g["kp"] * e + g["kd"] * de + g["gamma"] * (e * a), g["gamma"] * g["mu"] * a


def _parts(e, de, ref: Reference, p, xc):
    g = LAW.unpack(p)
    s, dphi = _surface(e, de, g)
    a_eq = ref.ddqd - (g["kp"] * de + dphi * de) / g["kd"]
    w = g["k1"] * ca.sqrt(ca.fabs(s)) * ca.sign(s) - xc
    return g, s, a_eq, w


def torque(spec, e: ca.SX, de: ca.SX, ref: Reference, p: ca.SX, cfg: ca.SX, nom: ArmSX,
           xc: ca.SX | None = None) -> LawOutput:  # fmt: skip
    """``τ = B (a_eq − K_v⁻¹ w) + C q̇ + G``, ``τ_eq = B a_eq + C q̇ + G``, ``v̇ = −k2 sign(s)``."""
    g, s, a_eq, w = _parts(e, de, ref, p, xc)
    a = a_eq - w / g["kd"]
    if nom.rnea is not None:
        tau, tau_eq = nom.inverse_dynamics(a), nom.inverse_dynamics(a_eq)
    else:
        tau, tau_eq = nom.h + ca.mtimes(nom.B, a), nom.h + ca.mtimes(nom.B, a_eq)
    return LawOutput(tau, s, tau_eq, tau - tau_eq, -g["k2"] * ca.sign(s))


def nominal_accel(spec, x, e, de, ref: Reference, p, arm, cfg, d, xc) -> ca.SX:
    """``q̈ = a_eq − K_v⁻¹ w + d`` (the nominal plant cancels ``B``, ``C``, ``G``)."""
    g, _, a_eq, w = _parts(e, de, ref, p, xc)
    return a_eq - w / g["kd"] + d


#: The compiled super-twisting law: ``kp1, kd1, …, kpn, kdn, gamma, mu, k1, k2``; its state
#: ``v`` (one per joint).
LAW = Law(
    "stsmc",
    (("kp", True), ("kd", True), ("gamma", False), ("mu", False), ("k1", False), ("k2", False)),
    torque,
    nominal_accel,
    states=1,
)

FAMILY = Family(
    "stsmc",
    "super-twisting SMC on the NSMC surface, w = k1 |s|^½ sign(s) − v, v̇ = −k2 sign(s)",
    LAW,
    (KP, KD, GAMMA, MU1, K1, K2),
    condition="stsmc",
)


def lyapunov(s: np.ndarray, v: np.ndarray, sdot: np.ndarray, vdot: np.ndarray, k1: float,
             k2: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``(V, V̇)`` per sample and joint of Moreno and Osorio's strict Lyapunov function of
    the super-twisting algorithm, ``V = ζᵀ P ζ`` with ``ζ = (|s|^½ sign(s), v)`` and
    ``P = ½ [[4 k2 + k1², −k1], [−k1, 2]]`` (positive definite for ``k1, k2 > 0``):

    ``V = p11 |s| + 2 p12 |s|^½ sign(s) v + p22 v²``, and along the closed loop
    ``V̇ = p11 sign(s) ṡ + p12 (|s|^(−½) ṡ v + 2 |s|^½ sign(s) v̇) + 2 p22 v v̇`` — exact,
    from the exact ``ṡ`` and ``v̇``; not defined at ``s = 0`` (``|s|^(−½)``), which the audit
    leaves to its band. On the unperturbed loop ``V̇ = −|s|^(−½) ζᵀ Q ζ < 0`` with
    ``Q = (k1/2) [[2 k2 + k1², −k1], [−k1, 1]]`` (Moreno & Osorio, CDC 2008).
    """
    p11, p12, p22 = 0.5 * (4 * k2 + k1 * k1), -0.5 * k1, 1.0
    a = np.abs(s)
    r = np.sqrt(a)
    sg = np.sign(s)
    V = p11 * a + 2 * p12 * r * sg * v + p22 * v * v
    with np.errstate(divide="ignore", invalid="ignore"):
        Vdot = p11 * sg * sdot + p12 * (sdot * v / r + 2 * r * sg * vdot) + 2 * p22 * v * vdot
    return V, Vdot
