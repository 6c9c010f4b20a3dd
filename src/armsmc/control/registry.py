"""The controllers and what each owns: its tuning vector, its default box, its presets.

Every compiled law takes one gain vector, ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu``
(:func:`armsmc.params.gain_names`; :class:`armsmc.params.Gains` holds it). A controller
tunes only its own part of it, under its own names:

======== ======================================= =========================================
name     tuning vector (n joints)                 how it fills the compiled vector
======== ======================================= =========================================
pd       ``kp1, kd1, …, kpn, kdn``                ``τ = −kp e − kd ė``; Ks, γ, μ unused
smc      ``lam1 … lamn, Ks``                      ``s = ė + λ e``: ``kp = λ, kd = 1, γ = 0, μ = 1``
pdsmc    ``kp1, kd1, …, kpn, kdn, Ks``            ``s = kp e + kd ė``: ``γ = 0, μ = 1``
nsmc     ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu`` the vector itself (eq. 14; Ks, γ, μ shared)
ctlqr    ``qe, qv``                               ``kp, kd`` of LQR on each joint's error
                                                   double integrator, ``Q = diag(qe, qv)``,
                                                   ``R = 1`` (only qe/r and qv/r matter)
======== ======================================= =========================================

The reaching gain and the NSMC term are shared by the joints (one ``Ks``, ``γ``, ``μ``),
as in the paper; the surface gains are per joint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError, check_choice, closest, shorten
from ..params import (
    CONTROLLERS,
    DEFAULT_BOUNDS,
    PRESETS,
    Gains,
    default_bounds,
    default_gains,
    gain_names,
    lqr_gains,
    validate_bounds,
)

#: Per-joint boxes of the names without their index (our assumption; README "Tuning").
_BOX = {
    "kp": DEFAULT_BOUNDS["kp1"],
    "kd": DEFAULT_BOUNDS["kd1"],
    "lam": (0.1, 50.0),
    "Ks": DEFAULT_BOUNDS["Ks"],
    "qe": (1.0, 1.0e6),
    "qv": (0.0, 1.0e3),
}
#: Names that must stay > 0 (the others >= 0).
_POSITIVE = ("kp", "kd", "lam", "Ks", "qe")


@dataclass(frozen=True)
class Controller:
    """One controller family: its name, its compiled law and its own tuning vector."""

    name: str
    law: str
    summary: str

    def tuning_names(self, n: int) -> tuple[str, ...]:
        """The names of the vector ``armsmc tune --controller NAME`` searches."""
        per = gain_names(n)[: 2 * n]
        return {
            "pd": per,
            "smc": (*(f"lam{i}" for i in range(1, n + 1)), "Ks"),
            "pdsmc": (*per, "Ks"),
            "nsmc": gain_names(n),
            "ctlqr": ("qe", "qv"),
        }[self.name]

    def default_box(self, n: int) -> dict[str, tuple[float, float]]:
        """The default search box of :meth:`tuning_names` (NSMC: :func:`default_bounds`)."""
        if self.name == "nsmc":
            return default_bounds(n)
        return {k: _BOX[k.rstrip("0123456789")] for k in self.tuning_names(n)}

    def box(self, n: int, overrides=None, base=None) -> dict[str, tuple[float, float]]:
        """The box over ``base`` (default :meth:`default_box`) with ``overrides``, checked:
        names of :meth:`tuning_names`, ``lo < hi``, and the signs the law needs."""
        names = self.tuning_names(n)
        if self.name == "nsmc":
            return validate_bounds({**dict(base or {}), **dict(overrides or {})}, n)
        out = dict(base or self.default_box(n))
        for k, v in dict(overrides or {}).items():
            if k not in names:
                raise ParameterError(
                    f"bounds: {shorten(k)} is not a tuning parameter of {self.name}"
                    f"{closest(k, names)}; allowed: {', '.join(names)}"
                )
            lo, hi = (float(x) for x in v)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                raise ParameterError(f"bounds.{k} needs finite lo < hi; got [{lo:g}, {hi:g}]")
            out[k] = (lo, hi)
        for k, (lo, _) in out.items():
            root = k.rstrip("0123456789")
            if root in _POSITIVE and lo <= 0:
                raise ParameterError(f"bounds.{k} must be > 0 (the law needs it positive)")
            if lo < 0:
                raise ParameterError(f"bounds.{k} must be >= 0")
        return {k: out[k] for k in names}

    def presets(self, n: int = 2) -> dict[str, Gains]:
        """The named gain sets of this controller for an ``n``-joint arm: its default
        (:func:`armsmc.params.default_gains`) and, on the paper's 2-joint arm, the paper's
        (Table 1: ``nsmc-gwo``, ``nsmc-egwo``)."""
        out = {self.name: default_gains(self.name, n)}
        if n == 2:
            out.update({k: g for k, g in PRESETS.items() if g.controller == self.name})
        return out

    def law_module(self):
        """The module that builds this controller's CasADi law (``torque(...)``)."""
        from .laws import FAMILY

        return FAMILY[self.law]

    def joints(self, names) -> int | None:
        """The joint count a set of tuning names implies (None for CT/LQR, whose two
        weights are shared by every joint)."""
        if self.name == "ctlqr":
            return None
        idx = [int(k.lstrip("kpdlam")) for k in names if k.lstrip("kpdlam").isdigit()]
        if not idx:
            raise ParameterError(f"{self.name}: no per-joint gain among {sorted(names)}")
        return max(idx)

    def gains(self, x, n: int) -> Gains:
        """The :class:`Gains` of the tuning vector ``x`` (in :meth:`tuning_names` order)."""
        x = [float(v) for v in x]
        names = self.tuning_names(n)
        if len(x) != len(names):
            raise ParameterError(
                f"{self.name}: a tuning vector has {len(names)} entries ({', '.join(names)}); "
                f"got {len(x)}"
            )
        v = dict(zip(names, x, strict=True))
        if self.name == "nsmc":
            return Gains.from_vector("nsmc", x)
        if self.name == "ctlqr":
            return lqr_gains(qe=v["qe"], qv=v["qv"], r=1.0, n=n)
        base = default_gains(self.name, n).as_dict()
        if self.name == "smc":
            for i in range(1, n + 1):
                base[f"kp{i}"] = v[f"lam{i}"]
            base["Ks"] = v["Ks"]
        else:
            base.update(v)
        return Gains(self.name, n=n, **base)

    def vector(self, gains: Gains) -> list[float]:
        """The tuning vector of ``gains`` (inverse of :meth:`gains`; CT/LQR: not defined,
        its weights are not recoverable from the gains)."""
        if gains.controller != self.name:
            raise ParameterError(f"gains are {gains.controller}'s, not {self.name}'s")
        d = gains.as_dict()
        if self.name == "smc":
            d.update({f"lam{i}": d[f"kp{i}"] for i in range(1, gains.n + 1)})
        if self.name == "ctlqr":
            raise ParameterError("ctlqr gains do not determine their LQR weights")
        return [d[k] for k in self.tuning_names(gains.n)]

    def compiled_rows(self, X: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows of tuning vectors → ``(rows of the compiled vector, valid)``; a row the
        controller rejects (a non-positive gain, say) is marked invalid, not raised."""
        if self.name == "nsmc":
            return X, np.ones(len(X), bool)
        out = np.full((len(X), 2 * n + 3), np.nan)
        valid = np.zeros(len(X), bool)
        for i, row in enumerate(X):
            try:
                out[i] = self.gains(row, n).as_vector()
                valid[i] = True
            except ParameterError:
                pass
        return out, valid


CONTROLLER_REGISTRY: dict[str, Controller] = {
    "pd": Controller("pd", "pd", "PD, τ = −kp e − kd ė (no model)"),
    "smc": Controller("smc", "sliding", "SMC, s = ė + λ e"),
    "pdsmc": Controller("pdsmc", "sliding", "PD sliding surface, s = kp e + kd ė (eq. 6)"),
    "nsmc": Controller("nsmc", "sliding", "the paper's NSMC, s = kp e + kd ė + γ sig(e)^μ"),
    "ctlqr": Controller("ctlqr", "ct", "computed torque with LQR outer-loop gains"),
}


def controller(name: str) -> Controller:
    """The registry entry of ``name`` (one of :data:`armsmc.params.CONTROLLERS`)."""
    return CONTROLLER_REGISTRY[check_choice("controller", name, CONTROLLERS)]
