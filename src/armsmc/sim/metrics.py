"""Numbers computed from one simulated trajectory (a :class:`armsmc.sim.simulate.SimResult`).

Used by ``armsmc simulate`` (its printed summary and ``--json``) and by ``armsmc
reproduce`` (the report's tables), so both quote the same definitions:

- settling time: the smallest ``t_s`` with ``|e(t)| <= band`` for every ``t >= t_s``;
- overshoot: the largest ``|e|`` after the error first enters the band;
- peak torque ``max |τ_j|``, control effort ``∫ τ_j² dt`` and chattering, the total
  variation ``Σ_k |τ_j(t_{k+1}) − τ_j(t_k)|`` divided by the horizon (N m/s).

A diverged run has infinite effort and chattering (like its ISE) and no settling time
(``inf``); its peak torque is taken over the samples before the divergence.
"""

from __future__ import annotations

import math

import numpy as np

#: Error band for "settled" (|e| stays below it from then on) — our assumption.
SETTLE_BAND = 0.05  # rad
#: Velocity band for "velocity settled" (|ė| stays below it) — our assumption.
SETTLE_BAND_V = 0.25  # rad/s


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """Smallest ``t_s`` with ``|err(t)| <= band`` for all ``t >= t_s`` (``inf`` if never,
    including when the run diverged: NaN samples count as outside the band)."""
    inside = np.abs(err) <= band  # NaN → False
    if not inside[-1]:
        return math.inf
    outside = np.flatnonzero(~inside)
    return float(t[0]) if outside.size == 0 else float(t[outside[-1] + 1])


def overshoot(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """Largest ``|err|`` after the error first enters the band (NaN if it never does)."""
    inside = np.flatnonzero(np.abs(err) <= band)
    if inside.size == 0:
        return math.nan
    return float(np.nanmax(np.abs(err[inside[0] :])))


def peak_torque(sim) -> list[float]:
    """``max_t |τ_j(t)|`` per joint [N m] over the finite samples (NaN if there are none)."""
    return [
        float(np.nanmax(np.abs(sim.tau[:, j]))) if np.isfinite(sim.tau[:, j]).any() else math.nan
        for j in range(sim.tau.shape[1])
    ]


def control_effort(sim) -> list[float]:
    """``∫ τ_j² dt`` per joint [N² m² s] (trapezoidal rule; ``inf`` if the run diverged)."""
    if sim.diverged:
        return [math.inf] * sim.tau.shape[1]
    tau2 = np.asarray(sim.tau, float) ** 2
    dt = np.diff(np.asarray(sim.t, float))
    return [float(np.sum(0.5 * (tau2[1:, j] + tau2[:-1, j]) * dt)) for j in range(sim.tau.shape[1])]


def chattering(sim) -> list[float]:
    """Total variation of ``τ_j`` per second, ``Σ_k |Δτ_j| / T`` [N m/s] (``inf`` if the
    run diverged). A smooth torque gives about its mean ``|dτ/dt|``; a switching one grows
    with the number of sign changes."""
    if sim.diverged:
        return [math.inf] * sim.tau.shape[1]
    span = float(sim.t[-1] - sim.t[0])
    tv = np.sum(np.abs(np.diff(np.asarray(sim.tau, float), axis=0)), axis=0)
    return [float(x) / span if span > 0 else math.nan for x in tv]


def limit_fractions(sim) -> list[float | None] | None:
    """Per joint, the share of the samples at which the applied torque sits on its limit
    (``|τ_j| ≥ lim_j (1 − 10⁻¹²)``, the rule of ``tune --max-saturation``; samples after a
    divergence count as off it); ``None`` for a joint without a limit, and ``None`` in all
    when no joint has one (:attr:`~armsmc.control.scenario.Scenario.effective_torque_limit`)."""
    lim = sim.scenario.effective_torque_limit
    if lim is None:
        return None
    tau = np.abs(np.asarray(sim.tau, float))
    out: list[float | None] = []
    for j, v in enumerate(lim):
        out.append(None if math.isinf(v) else float(np.mean(tau[:, j] >= v * (1 - 1e-12))))
    return out


def arm_independent(scn, controller: str | None = None) -> bool:
    """Whether the error dynamics of ``controller`` in ``scn`` do not depend on the arm's
    parameters: the plant is the nominal model with no torque limit and the law cancels it
    completely (sliding family with ``decoupled`` reaching, or computed torque; see
    :func:`armsmc.control.laws.nominal_accel`). Then changing ``[arm]`` changes only the torque."""
    from ..control.laws import LawSpec

    spec = LawSpec.for_rollout(scn, controller)
    return spec.nominal_plant and (spec.law == "ct" or spec.reaching == "decoupled")


ARM_NOTE = (
    "plant = nominal model and the law cancels it, so the error dynamics do not depend on "
    "the arm parameters ([arm] alone changes only the torque)"
)


def simulation_metrics(sim) -> dict:
    """The numbers ``armsmc simulate`` adds to :meth:`SimResult.summary`."""
    e, t = sim.e, sim.t
    indep = arm_independent(sim.scenario, sim.gains.controller)
    effort = control_effort(sim)
    lim = sim.scenario.effective_torque_limit
    return {
        "effort": effort,
        "effort_total": float(sum(effort)),
        "chattering": chattering(sim),
        "settle_band": SETTLE_BAND,
        "settling_time": [settling_time(t, e[:, j], SETTLE_BAND) for j in range(sim.tau.shape[1])],
        "overshoot": [overshoot(t, e[:, j], SETTLE_BAND) for j in range(sim.tau.shape[1])],
        "arm_independent": indep,
        "arm_note": ARM_NOTE if indep else "",
        "torque_limit": None if lim is None else [None if math.isinf(v) else v for v in lim],
        "on_torque_limit": limit_fractions(sim),
    }


def run_metrics(sim) -> dict:
    """The numbers of one simulated run that the report's tables use."""
    e, de, t = sim.e, sim.de, sim.t
    return {
        "controller": sim.gains.controller,
        "gains": sim.gains.as_dict(),
        "J": sim.J,
        "ise": [float(x) for x in sim.ise],
        "diverged": sim.diverged,
        "t_diverged": sim.t_diverged,
        "diagnosis": sim.diagnosis,
        "dt": sim.scenario.dt,
        "settling_time": [settling_time(t, e[:, j], SETTLE_BAND) for j in range(sim.tau.shape[1])],
        "velocity_settling_time": [
            settling_time(t, de[:, j], SETTLE_BAND_V) for j in range(sim.tau.shape[1])
        ],
        "overshoot": [overshoot(t, e[:, j], SETTLE_BAND) for j in range(sim.tau.shape[1])],
        "peak_torque": peak_torque(sim),
        "effort_total": float(sum(control_effort(sim))),
        "chattering": chattering(sim),
        "max_abs_error_last_second": [
            float(np.nanmax(np.abs(e[t >= t[-1] - 1.0, j]))) if not sim.diverged else math.inf
            for j in range(sim.tau.shape[1])
        ],
    }
