"""The condition the audit holds each controller to, along one trajectory.

Every family says which (:attr:`armsmc.control.family.Family.condition`), and a
sampled-data controller is held to a sampled one:

``reaching`` (SMC, PDSMC, NSMC, evaluated at every stage)
    ``V̇ = sᵀṡ < 0`` at every sample off the surface (``‖s‖∞`` above the band), ``ṡ``
    exact (:func:`armsmc.analysis.audit.sdot_function`).
``stsmc`` (super-twisting)
    Per joint, the decrease of Moreno and Osorio's Lyapunov function
    ``V_i = ζ_iᵀ P ζ_i``, ``ζ_i = (|s_i|^½ sign(s_i), v_i)``
    (:func:`armsmc.control.stsmc.lyapunov`): ``V̇_i < 0`` wherever ``|s_i|`` is above the
    band (``V`` has no derivative at ``s_i = 0``).
``sampled`` (any controller with a surface and a control period ``T``)
    At the control instants ``t_k = kT``: ``|s_i(t_{k+1})| < |s_i(t_k)|`` for every joint
    outside the quasi-sliding band, the discrete reaching condition of a sampled-data
    sliding-mode controller.
``none`` (PD, computed torque)
    No surface and no reaching law: nothing to check (the audit reports the error
    dynamics only).

Each function returns a :class:`Condition`: the audited times, the surface, a per-sample
"decrease" quantity ``Vdot`` that must be negative off the band (for ``reaching`` ``sᵀṡ``;
for the others the largest over the joints off the band of their own quantity), the band
and its rule in words.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The sign band is this many times the switching term's largest one-step change of ``s``.
BAND_FACTOR = 2.0
#: Words of each condition, for the reports.
TEXT = {
    "reaching": "the reaching condition V̇ = sᵀṡ < 0 off the surface (ṡ exact)",
    "stsmc": "the decrease of the super-twisting Lyapunov function V_i = ζ_iᵀPζ_i, "
    "ζ_i = (|s_i|^½ sign(s_i), v_i) (Moreno–Osorio), V̇_i < 0 for |s_i| above the band",
    "sampled": "the sampled reaching condition |s_i(t_{k+1})| < |s_i(t_k)| at the control "
    "instants t_k = kT, for every joint outside the quasi-sliding band",
    "none": "none: no sliding surface and no reaching law",
}
#: The name of the decrease quantity, for the reports.
QUANTITY = {
    "reaching": "V̇ = sᵀṡ",
    "stsmc": "max_i V̇_i",
    "sampled": "max_i (|s_i(t_{k+1})| − |s_i(t_k)|)",
    "none": "V̇ = sᵀṡ",
}


def intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(first, last), ...]`` sample indices of the runs of True in ``mask``."""
    m = np.asarray(mask, bool)
    if not m.any():
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def on_limit(res, at: np.ndarray) -> np.ndarray | None:
    """``(m, n)``: whether each joint's applied torque sits on its limit at the samples
    ``at`` of ``res`` (``|τ_j| ≥ lim_j (1 − 10⁻¹²)``, the rule of ``tune
    --max-saturation`` and ``simulate``); ``None`` when no joint has a limit."""
    lim = res.scenario.effective_torque_limit
    if lim is None:
        return None
    return np.abs(np.asarray(res.tau, float)[at]) >= np.asarray(lim, float) * (1 - 1e-12)


def cause(vdot_nominal: np.ndarray, saturated: np.ndarray | None) -> str:
    """The cause of one violation interval from its samples. Each sample is
    ``disturbance`` when ``V̇`` at the same state with ``d = 0`` is negative; otherwise
    ``saturation`` when some joint's applied torque sits on its limit (the plant does not
    get the law's torque, so the cancellation the condition rests on is broken — for every
    joint, through ``B⁻¹``), else ``law`` (the law itself, or a model mismatch). The
    interval's cause is its samples' if they agree, ``mixed`` if not, ``unknown`` when
    ``V̇`` with ``d = 0`` is not defined (a sampled-data condition)."""
    v0 = np.asarray(vdot_nominal, float)
    if np.isnan(v0).all():
        return "unknown"
    sat = np.zeros(len(v0), bool) if saturated is None else np.any(saturated, axis=1)
    kinds = set(np.where(v0 < 0, "disturbance", np.where(sat, "saturation", "law")).tolist())
    return kinds.pop() if len(kinds) == 1 else "mixed"


@dataclass
class Condition:
    """What one condition looks at (see the module docstring)."""

    kind: str
    t: np.ndarray  # (m,) audited times
    s: np.ndarray  # (m, n)
    sdot: np.ndarray  # (m, n): ṡ, or for ``sampled`` the change of s over a period / T
    V: np.ndarray  # (m,)
    Vdot: np.ndarray  # (m,): negative where the condition holds
    band: float
    rule: str
    Vdot_nominal: np.ndarray | None = None  # (m,): the same with d = 0 (None: not separable)

    @property
    def text(self) -> str:
        return TEXT[self.kind]


def kind_of(scn, gains) -> str:
    """The condition the audit holds ``gains`` to under ``scn``."""
    fam = gains.family
    if not fam.has_surface:
        return "none"
    if scn.numerics.hold_steps:
        return "sampled"
    return fam.condition


def _worst_off_band(q: np.ndarray, s: np.ndarray, band: float) -> np.ndarray:
    """Per sample, the largest of ``q`` over the joints with ``|s_i| > band`` (−∞ if none)."""
    off = np.abs(s) > band
    if not off.size:
        return np.zeros(len(s))
    worst = np.where(off, q, -np.inf).max(axis=1)
    return np.where(off.any(axis=1), worst, 0.0)  # on the band: nothing to check


def reaching(raw: dict, scn, gains, band: float | None) -> Condition:
    """``V̇ = sᵀṡ`` (``kind`` ``reaching`` or, for PD and CT, ``none``)."""
    s, sdot, sw = raw["s"], raw["sdot"], raw["sdot_switch"]
    m = len(raw["t"])
    kind = "reaching" if gains.family.condition == "reaching" else "none"
    if band is not None:
        b, rule = band, "given (--band)"
    elif kind == "reaching" and scn.switching in ("sat", "tanh"):
        b, rule = scn.phi, f"φ (boundary layer of {scn.switching})"
    elif kind == "reaching":
        b = BAND_FACTOR * scn.dt * float(np.max(np.abs(sw))) if m else 0.0
        rule = "sign: 2·dt·max_k ‖K_v B_p(q_k)⁻¹ τ_s(x_k)‖∞ (= 2 K_s dt for decoupled, nominal)"
    else:
        b, rule = 0.0, "none (no switching term): every sample with s ≠ 0 is off the surface"
    return Condition(kind, raw["t"], s, sdot, 0.5 * np.sum(s * s, axis=1),
                     np.sum(s * sdot, axis=1), b, rule,
                     np.sum(s * raw["sdot_nominal"], axis=1))  # fmt: skip


def stsmc(raw: dict, res, band: float | None) -> Condition:
    """Moreno–Osorio's ``V_i`` per joint, ``V̇_i`` from the exact ``ṡ_i`` and
    ``v̇_i = −k2 sign(s_i)``."""
    from ..control.stsmc import lyapunov

    g = res.gains
    s, sdot = raw["s"], raw["sdot"]
    v = res.xc[: len(raw["t"])]
    k1, k2 = float(g.k1), float(g.k2)
    V, Vdot = lyapunov(s, v, sdot, -k2 * np.sign(s), k1, k2)
    if band is not None:
        b, rule = band, "given (--band)"
    else:
        dt = res.scenario.dt
        b = 10.0 * k2 * dt * dt
        rule = (
            "super-twisting: 10·k2·dt² (V_i has no derivative at s_i = 0; off it, on the "
            "nominal plant, V̇_i = −|s_i|^(−½) ζ_iᵀQζ_i < 0 exactly, so the band only keeps "
            "the samples where |s_i|^(−½) amplifies round-off)"
        )
    worst = _worst_off_band(np.where(np.isfinite(Vdot), Vdot, np.inf), s, b)
    _, Vdot0 = lyapunov(s, v, raw["sdot_nominal"], -k2 * np.sign(s), k1, k2)
    worst0 = _worst_off_band(np.where(np.isfinite(Vdot0), Vdot0, np.inf), s, b)
    return Condition("stsmc", raw["t"], s, sdot, V.sum(axis=1), worst, b, rule, worst0)


def sampled(raw: dict, res, band: float | None) -> Condition:
    """``|s_i|`` at the control instants, its change over each period."""
    scn = res.scenario
    m_steps = scn.numerics.hold_steps
    T = scn.numerics.control_period
    idx = np.arange(0, len(raw["t"]), m_steps)
    s = raw["s"][idx]
    if len(idx) < 2:
        z = np.zeros((0, s.shape[1]))
        return Condition("sampled", raw["t"][:0], z, z, np.zeros(0), np.zeros(0), 0.0, "")
    ds = np.abs(s[1:]) - np.abs(s[:-1])
    sk = s[:-1]
    if band is not None:
        b, rule = band, "given (--band)"
    elif scn.switching in ("sat", "tanh") and res.gains.family.law.options:
        b, rule = scn.phi, f"φ (boundary layer of {scn.switching})"
    elif res.gains.family.condition == "stsmc":
        b = BAND_FACTOR * T * float(np.nanmax(np.abs(res.xc[idx])))
        rule = "quasi-sliding band: 2·T·max_k ‖v_k‖∞ (on the surface the input is −v)"
    else:
        sw = raw["sdot_switch"][idx]
        b = BAND_FACTOR * T * float(np.max(np.abs(sw)))
        rule = "quasi-sliding band: 2·T·max_k ‖K_v B_p(q_k)⁻¹ τ_s(x_k)‖∞ at the control instants"
    worst = _worst_off_band(np.where(np.isfinite(ds), ds, np.inf), sk, b)
    rate = (s[1:] - s[:-1]) / T
    return Condition("sampled", raw["t"][idx[:-1]], sk, rate, 0.5 * np.sum(sk * sk, axis=1),
                     worst, b, rule)  # fmt: skip
