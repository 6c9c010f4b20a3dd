"""Computed torque with LQR outer-loop gains (the baseline beyond the paper):
``τ = B (q̈_d − k_p e − k_d ė) + C q̇ + G`` on the nominal model, ``k_p, k_d`` from LQR on
each joint's error double integrator ``ë = v`` with ``Q = diag(qe, qv)``, ``R = r``
(python-control ``control.lqr``; exactly ``k_p = sqrt(qe/r)``,
``k_d = sqrt((qv + 2 sqrt(qe r))/r)``)."""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ..errors import ParameterError, nonnegative, positive
from .base import ArmSX, Law, LawOutput, Reference
from .family import Family, Gains, Param


def torque(spec, e: ca.SX, de: ca.SX, ref: Reference, p: ca.SX, cfg: ca.SX, nom: ArmSX,
           xc: ca.SX | None = None) -> LawOutput:  # fmt: skip
    """``τ = B (q̈_d − k_p e − k_d ė) + C q̇ + G`` with the plot-only ``s = k_p e + k_d ė``."""
    g = LAW.unpack(p)
    Ke, Kv = g["kp"], g["kd"]
    v = ref.ddqd - Ke * e - Kv * de
    if nom.bias is None:
        tau = ca.mtimes(nom.B, v) + nom.Cq + nom.G
    else:
        tau = nom.inverse_dynamics(v)
    s = Ke * e + Kv * de
    return LawOutput(tau, s, tau, ca.SX.zeros(e.numel()), ca.SX(0, 1))


def nominal_accel(spec, x, e, de, ref: Reference, p, arm, cfg, d, xc=None) -> ca.SX:
    """``q̈ = q̈_d − k_p e − k_d ė + d`` (the nominal plant cancels ``B``, ``C``, ``G``)."""
    g = LAW.unpack(p)
    return ref.ddqd - g["kp"] * e - g["kd"] * de + d


#: The compiled computed-torque law: ``kp1, kd1, …, kpn, kdn``.
LAW = Law("ct", (("kp", True), ("kd", True)), torque, nominal_accel)


@lru_cache(maxsize=256)
def lqr_kpkd(qe: float = 1.0e4, qv: float = 1.0, r: float = 1.0) -> tuple[float, float]:
    """``(kp, kd)`` of LQR on the error double integrator ``ë = v`` for ``Q = diag(qe, qv)``,
    ``R = r`` (python-control ``control.lqr``), one line if the weights are too extreme."""
    import control

    qe = positive("gains", "qe", qe)
    qv = nonnegative("gains", "qv", qv)
    r = positive("gains", "r", r)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    Bm = np.array([[0.0], [1.0]])
    try:
        K, _, _ = control.lqr(A, Bm, np.diag([qe, qv]), np.array([[r]]))
        kp, kd = float(K[0, 0]), float(K[0, 1])
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        kp = kd = math.nan
    # Extreme weights break the solver (no solution, or a wrong sign): one line, not a
    # traceback.
    if not (math.isfinite(kp) and math.isfinite(kd) and kp > 0 and kd > 0):
        raise ParameterError(
            f"gains qe={qe:g}, qv={qv:g}, r={r:g}: the LQR solver finds no stabilising gains "
            "for weights this extreme; use less extreme ratios qe/r and qv/r"
        )
    return kp, kd


def lqr_gains(qe: float = 1.0e4, qv: float = 1.0, r: float = 1.0, n: int = 2) -> Gains:
    """Computed-torque gains ``kp_i, kd_i`` (every joint the same) of :func:`lqr_kpkd`."""
    kp, kd = lqr_kpkd(qe, qv, r)
    per = {f"{k}{i}": (kp if k == "kp" else kd) for i in range(1, n + 1) for k in ("kp", "kd")}
    return Gains("ctlqr", n=n, **per)


#: LQR weights of the default gains (``R = 1``; only the ratios matter).
WEIGHTS = {"qe": 1.0e4, "qv": 1.0, "r": 1.0}
#: The tuned weights' default box (our assumption).
QE = Param("qe", False, WEIGHTS["qe"], (1.0, 1.0e6))
QV = Param("qv", False, WEIGHTS["qv"], (0.0, 1.0e3), rule="nonnegative")


class CTLQR(Family):
    """Computed torque whose gains ``kp_i, kd_i`` come from LQR weights: ``--gains`` takes
    the weights ``qe, qv, r`` (shared by the joints) or the gains themselves, and tuning
    searches ``qe, qv`` (``r = 1``)."""

    def user_names(self, n: int) -> tuple[str, ...]:
        return (*self.gain_names(n), "qe", "qv", "r")

    def tuning_names(self, n: int) -> tuple[str, ...]:
        return ("qe", "qv")

    def param(self, name: str) -> Param:
        return {"qe": QE, "qv": QV}.get(name) or super().param(name)

    def defaults(self, n: int) -> dict[str, float]:
        kp, kd = lqr_kpkd(**WEIGHTS)
        return {k: (kp if k.startswith("kp") else kd) for k in self.gain_names(n)}

    def from_user(self, values, n: int, base: Gains | None = None) -> Gains:
        weights = {k: values[k] for k in ("qe", "qv", "r") if k in values}
        if weights:
            if len(weights) != len(values):
                raise ParameterError("ctlqr gains: give the LQR weights qe, qv, r or kp, kd")
            return lqr_gains(**{**WEIGHTS, **weights}, n=n)
        return super().from_user(values, n, base)

    def from_tuning(self, x, n: int) -> Gains:
        x = [float(v) for v in x]
        if len(x) != 2:
            raise ParameterError(f"ctlqr: a tuning vector has 2 entries (qe, qv); got {len(x)}")
        return lqr_gains(qe=x[0], qv=x[1], r=1.0, n=n)

    def tuning_vector(self, gains: Gains) -> list[float]:
        raise ParameterError("ctlqr gains do not determine their LQR weights")

    def joints_of(self, names) -> int | None:
        return super().joints_of([k for k in names if k not in ("qe", "qv", "r")])


FAMILY = CTLQR(
    "ctlqr",
    "computed torque with LQR outer-loop gains",
    LAW,
    (Param("kp", True, 100.0, (1.0, 500.0)), Param("kd", True, 14.18, (1.0, 50.0))),
    condition="tracking",
)
