"""The controller families armsmc knows, by name: one line per family, each defined in its
own module (:mod:`armsmc.control.family` says what a family owns).

======== ========================================= =======================================
name     gains (n joints)                           law
======== ========================================= =======================================
pd       ``kp1, kd1, …, kpn, kdn``                  ``τ = −kp e − kd ė``
smc      ``lam1 … lamn, Ks``                        sliding, ``s = ė + λ e``
pdsmc    ``kp1, kd1, …, kpn, kdn, Ks``              sliding, ``s = kp e + kd ė``
nsmc     ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu``   sliding, eq. 14 (Ks, γ, μ shared)
ctlqr    ``kp_i, kd_i`` from LQR weights ``qe, qv`` computed torque
stsmc    ``kp_i, kd_i, gamma, mu, k1, k2``          super-twisting on the NSMC surface
======== ========================================= =======================================
"""

from __future__ import annotations

from . import computed_torque, nsmc, pd, pdsmc, smc, stsmc
from .family import Family, family, register

#: Every family by name, in the order of the help texts (one line per family).
FAMILIES: dict[str, Family] = register(
    pd.FAMILY,
    smc.FAMILY,
    pdsmc.FAMILY,
    nsmc.FAMILY,
    computed_torque.FAMILY,
    stsmc.FAMILY,
)

#: The controllers' names.
CONTROLLERS = tuple(FAMILIES)


def controller(name: str) -> Family:
    """The family called ``name`` (one of :data:`CONTROLLERS`)."""
    return family(name)


def laws() -> dict:
    """Every compiled law by its key (from the families: a family brings its law)."""
    return {f.law.name: f.law for f in FAMILIES.values()}
