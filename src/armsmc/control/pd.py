"""PD control, ``τ = −k_p e − k_d ė`` (no model); its "surface" ``k_p e + k_d ė`` is for
plots only."""

from __future__ import annotations

import casadi as ca

from .base import ArmSX, Reference, unpack_gains


def torque(spec, e: ca.SX, de: ca.SX, ref: Reference, p: ca.SX, cfg: ca.SX, nom: ArmSX):
    """``(τ, s, τ, 0)``."""
    Ke, Kv, _, _, _ = unpack_gains(p)
    tau = -Ke * e - Kv * de
    s = Ke * e + Kv * de
    return tau, s, tau, ca.SX.zeros(spec.layout.n)
