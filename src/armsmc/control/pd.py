"""PD control, ``τ = −k_p e − k_d ė`` (no model), the paper's "typical PD"; its "surface"
``k_p e + k_d ė`` is for plots only."""

from __future__ import annotations

import casadi as ca

from .base import ArmSX, Law, LawOutput, Reference
from .family import Family, Param


def torque(spec, e: ca.SX, de: ca.SX, ref: Reference, p: ca.SX, cfg: ca.SX, nom: ArmSX,
           xc: ca.SX | None = None) -> LawOutput:  # fmt: skip
    """``τ = −k_p e − k_d ė``."""
    g = LAW.unpack(p)
    tau = -g["kp"] * e - g["kd"] * de
    s = g["kp"] * e + g["kd"] * de
    return LawOutput(tau, s, tau, ca.SX.zeros(e.numel()), ca.SX(0, 1))


#: The compiled PD law: ``kp1, kd1, …, kpn, kdn``.
LAW = Law("pd", (("kp", True), ("kd", True)), torque)

#: Gains per joint; default box our assumption (it contains the paper's kp = 200, kd = 30).
KP = Param("kp", True, 200.0, (1.0, 500.0))
KD = Param("kd", True, 30.0, (1.0, 50.0))

FAMILY = Family("pd", "PD, τ = −kp e − kd ė (no model)", LAW, (KP, KD), condition="tracking")
