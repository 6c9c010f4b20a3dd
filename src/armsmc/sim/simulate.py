"""Rollouts of the compiled closed loop: objective, trajectories, batches, diagnosis.

Stage 4 of the pipeline. :func:`rollout` returns the objective of eq. 27 for one gain set;
:func:`rollout_batch` evaluates a whole population in one call into the compiled library;
:func:`simulate` returns a :class:`SimResult` with the full trajectory (fixed shapes,
named signals, ``to_csv`` and ``plot``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from ..control.family import family
from ..control.laws import LawSpec, reference
from ..control.scenario import Gains, Scenario
from ..errors import ParameterError
from ..io import write_output_text
from ..limits import check_memory, trajectory_bytes
from .codegen import BuildKey, Library, load

#: Classic RK4's stability limit on the negative real axis, |λ dt| <= 2.785.
RK4_LIMIT = 2.785
#: Below this step [s] the diagnosis of a stiff loop suggests smaller gains, not a --dt.
MIN_SUGGESTED_DT = 1e-9

#: Groups of the trajectory CSV, each with one column per joint after ``t``.
CSV_GROUPS = ("q", "dq", "qd", "e", "tau", "s")


def csv_columns(n: int) -> tuple[str, ...]:
    """Columns of the trajectory CSV of an ``n``-joint arm: ``t``, then ``q1 … qn``,
    ``dq1 … dqn``, ``qd…``, ``e…``, ``tau…``, ``s…``."""
    return ("t", *(f"{g}{i}" for g in CSV_GROUPS for i in range(1, n + 1)))


#: The CSV columns of the paper's arm.
CSV_COLUMNS = csv_columns(2)


def _inputs(scn: Scenario, gains: Gains, disturbance: np.ndarray | None):
    """The compiled inputs, as a tuple in the order of :data:`armsmc.sim.codegen.CALLS`
    (:meth:`armsmc.control.scenario.Scenario.inputs`, the one place that packs them)."""
    return tuple(scn.inputs(gains, disturbance))


def library(
    scn: Scenario, controller: str | None = None, *, backend: str = "auto",
    specialise: bool = True,
) -> Library:  # fmt: skip
    """The loaded library for ``controller`` (default the scenario's) under ``scn``.

    With ``specialise`` (the default) the library is the one of
    :meth:`LawSpec.for_rollout`: when ``scn`` simulates the nominal model without a torque
    limit, the closed loop with ``B⁻¹ B`` cancelled (see :func:`armsmc.control.laws.nominal_accel`);
    its compiled functions must then be called with ``plant == arm`` and infinite limits
    (they return NaN otherwise). ``specialise=False`` gives the general closed loop.
    """
    if specialise:
        spec = LawSpec.for_rollout(scn, controller)
    else:
        spec = LawSpec.for_scenario(scn, controller)
    return load(BuildKey(spec, integrator=scn.numerics.integrator), backend)


@dataclass(frozen=True)
class RolloutResult:
    """Objective of one rollout.

    Attributes
    ----------
    J : float
        ``Σ_i sqrt(∫e_i²)``; ``inf`` if the rollout diverged.
    ise : ndarray (n,)
        Per-joint integral of squared error (``inf`` if diverged).
    diverged : bool
    t_diverged : float
        Time of divergence, ``nan`` if none.
    """

    J: float
    ise: np.ndarray
    diverged: bool
    t_diverged: float


def rollout(
    scn: Scenario,
    gains: Gains,
    *,
    backend: str = "auto",
    disturbance: np.ndarray | None = None,
    specialise: bool = True,
) -> RolloutResult:
    """Run one rollout of ``gains`` under ``scn`` through the compiled library.

    ``specialise=False`` forces the general closed loop (see :func:`library`); both give
    the same ``J`` up to rounding.
    """
    lib = library(scn, gains.controller, backend=backend, specialise=specialise)
    J, ise, div, tdiv, _ = lib.call("armsmc_rollout", *_inputs(scn, gains, disturbance))
    diverged = bool(div.item() > 0)
    return RolloutResult(
        J=J.item(),
        ise=ise.ravel(),
        diverged=diverged,
        t_diverged=tdiv.item() if diverged else math.nan,
    )


def load_sensitivities(
    scn: Scenario, controller: str | None = None, *, backend: str = "auto",
    specialise: bool = True,
) -> Library:  # fmt: skip
    """The library with forward sensitivities for ``controller`` under ``scn`` (see
    :func:`library`; a library of its own, compiled and cached like the rollout's)."""
    make = LawSpec.for_rollout if specialise else LawSpec.for_scenario
    key = BuildKey(make(scn, controller), sensitivities=True, integrator=scn.numerics.integrator)
    return load(key, backend)


def rollout_grad(
    scn: Scenario,
    gains: Gains,
    *,
    backend: str = "auto",
    disturbance: np.ndarray | None = None,
    specialise: bool = True,
) -> tuple[RolloutResult, np.ndarray]:
    """``J`` of one rollout and its exact gradient with respect to the gain vector.

    The gradient is carried through the same RK4 steps as forward sensitivities generated
    by CasADi's AD (:func:`armsmc.sim.codegen.sensitivity_step_function`) and compiled into a
    library of its own (cached like the rollout's). It is the derivative of the discrete
    map: exact for smooth switching (``tanh``, and ``sat`` away from its corners); with
    ``sign`` switching it holds the side of ``sign(s)`` taken at each stage, so it is the
    derivative wherever no step crosses ``s = 0`` and only a one-sided one where steps do
    (chattering on the surface). NaN when the rollout diverged.

    Returns
    -------
    RolloutResult, ndarray
        The rollout (same ``J`` as :func:`rollout`, bit for bit) and ``dJ/dp`` in the order
        of :meth:`Gains.law_vector` (the compiled law's vector).
    """
    lib = load_sensitivities(scn, gains.controller, backend=backend, specialise=specialise)
    J, ise, div, tdiv, _, grad = lib.call("armsmc_rollout_grad", *_inputs(scn, gains, disturbance))
    diverged = bool(div.item() > 0)
    res = RolloutResult(
        J=J.item(),
        ise=ise.ravel(),
        diverged=diverged,
        t_diverged=tdiv.item() if diverged else math.nan,
    )
    return res, grad.ravel()


def rollout_batch(
    scn: Scenario,
    controller: str,
    X: np.ndarray,
    *,
    backend: str = "auto",
    threads: int = 0,
    disturbance: np.ndarray | None = None,
    specialise: bool = True,
    lanes: str = "exact",
) -> np.ndarray:
    """Objective ``J`` of every row of ``X`` in one call: ``controller``'s own tuning
    vectors (:meth:`armsmc.control.family.Family.tuning_names`, e.g. ``kp_i, kd_i`` for
    PD, ``kp1, kd1, …, Ks, gamma, mu`` for NSMC).

    Rows are evaluated by the compiled ``armsmc_batch`` map (with ``threads`` workers
    inside C; 0 means all cores), in groups of candidates that share one pass of the step
    (``lanes``: ``"exact"``, the default, bit-identical to one rollout at a time; ``"vector"``
    with vector libm, last-bit differences; ``"off"``; see :mod:`armsmc.sim.lanes`). Rows
    the family rejects (``mu < 1``, non-positive gains, non-finite entries) are not
    simulated and get ``inf``.
    """
    fam = family(controller)
    X = np.atleast_2d(np.asarray(X, float))
    names = fam.tuning_names(scn.n)
    if X.ndim != 2 or X.shape[1] != len(names):
        raise ParameterError(
            f"X must have shape (rows, {len(names)}), {controller}'s own vector "
            f"({', '.join(names)}); got {X.shape}"
        )
    P, valid = fam.law_rows(X, scn.n)
    n = X.shape[0]
    lib = library(scn, controller, backend=backend, specialise=specialise)
    if threads <= 0:
        threads = os.cpu_count() or 1
    threads = max(1, min(int(threads), n))
    base = fam.default_gains(scn.n)
    x0, _, arm, plant, cfg, sc, U = _inputs(scn, base, disturbance)
    P = np.where(valid[:, None], P, np.asarray(base.law_vector())[None, :]).T
    J = lib.call("armsmc_batch", x0, P, arm, plant, cfg, sc, U, threads=threads, lanes=lanes)
    J = J[0].ravel()
    J[~valid] = np.inf
    J[~np.isfinite(J)] = np.inf
    return J


# --------------------------------------------------------------------------- trajectories


@lru_cache(maxsize=16)
def _reference_function(texts: tuple[str, ...]) -> ca.Function:
    ref = reference(texts)
    return ca.Function("ref", [ref.t], [ref.qd, ref.dqd, ref.ddqd])


@dataclass
class SimResult:
    """One simulated trajectory with named signals; every array has ``n_steps + 1`` rows.

    After a divergence the samples from the diverging step on are NaN.

    Attributes
    ----------
    t : ndarray (n+1,)
    q, dq, qd, dqd, e, de, tau, s : ndarray (n+1, joints)
    J : float
    ise : ndarray (joints,)
    diverged : bool
    t_diverged : float
    diagnosis : str
        One line: why it diverged and what to try, or "" when it did not.
    xc : ndarray (n+1, states)
        The law's own states per sample (super-twisting's ``v``); no columns for a law
        without them.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    qd: np.ndarray
    dqd: np.ndarray
    tau: np.ndarray
    s: np.ndarray
    J: float
    ise: np.ndarray
    diverged: bool
    t_diverged: float
    scenario: Scenario
    gains: Gains
    backend: str
    diagnosis: str = ""
    disturbance: np.ndarray | None = field(default=None, repr=False)
    xc: np.ndarray | None = field(default=None, repr=False)

    @property
    def e(self) -> np.ndarray:
        return self.q - self.qd

    @property
    def de(self) -> np.ndarray:
        return self.dq - self.dqd

    @property
    def x(self) -> np.ndarray:
        """State ``(q, q̇)`` per sample, shape (n+1, 2 joints)."""
        return np.hstack([self.q, self.dq])

    def summary(self) -> dict:
        """The headline numbers (for ``--json``), with
        :func:`armsmc.sim.metrics.simulation_metrics`."""
        from .metrics import simulation_metrics

        return {
            "controller": self.gains.controller,
            "gains": self.gains.as_dict(),
            "J": self.J,
            "ise": self.ise.tolist(),
            "diverged": self.diverged,
            "t_diverged": self.t_diverged,
            "diagnosis": self.diagnosis,
            "peak_torque": np.nanmax(np.abs(self.tau), axis=0).tolist()
            if np.isfinite(self.tau).any()
            else [math.nan] * self.scenario.n,
            **self._velocity_check(),
            "horizon": self.scenario.horizon,
            "dt": self.scenario.dt,
            "backend": self.backend,
            "scenario": self.scenario.name,
            "scenario_digest": self.scenario.digest(),
        } | simulation_metrics(self)

    def _velocity_check(self) -> dict:
        """Peak ``|q̇|`` per joint against the arm's velocity limits (a described arm's;
        the simulation does not clamp velocities, it reports them)."""
        from ..models.arm import load_arm

        lim = load_arm(self.scenario.arm.model).velocity_limits
        if all(math.isinf(v) for v in lim):
            return {}
        peak = (np.nanmax(np.abs(self.dq), axis=0) if np.isfinite(self.dq).any()
                else np.full(self.scenario.n, math.nan))  # fmt: skip
        return {
            "peak_velocity": peak.tolist(),
            "velocity_limit": [None if math.isinf(v) else v for v in lim],
            "velocity_limit_exceeded": [
                i + 1 for i, (p, v) in enumerate(zip(peak, lim, strict=True)) if p > v
            ],
        }

    def to_csv(self, path) -> None:
        """Write the trajectory with the columns of docs/architecture.md (atomically; ``-``
        or ``/dev/stdout``: to standard output)."""
        cols = np.column_stack([self.t, self.q, self.dq, self.qd, self.e, self.tau, self.s])
        lines = [",".join(csv_columns(self.scenario.n))]
        lines += [",".join(f"{v:.17g}" for v in row) for row in cols]
        write_output_text(path, "\n".join(lines) + "\n")


def simulate(
    scn: Scenario,
    gains: Gains | None = None,
    *,
    backend: str = "auto",
    disturbance: np.ndarray | None = None,
    specialise: bool = True,
) -> SimResult:
    """Simulate ``gains`` (default the scenario's) under ``scn`` and record everything.

    Examples
    --------
    >>> from armsmc.params import PAPER, preset
    >>> r = simulate(PAPER.replace(horizon=0.5), preset("pd"))
    >>> r.q.shape, r.diverged
    ((501, 2), False)
    """
    gains = gains or scn.gains
    check_memory(
        f"a run of {scn.n_steps} steps of {scn.n} joints",
        trajectory_bytes(scn.n_steps, scn.n),
        reduce="a shorter --horizon or a larger --dt",
    )
    lib = library(scn, gains.controller, backend=backend, specialise=specialise)
    ins = _inputs(scn, gains, disturbance)
    X = lib.call("armsmc_traj", *ins)[0]  # (n_x, n), a view of an (n, n_x) array
    lay = lib.layout
    nq, ns = lay.n_x, lay.n_signal
    n = scn.n_steps
    t = np.arange(n + 1) * scn.dt
    x0 = ins[0]
    states = np.zeros((n + 1, ns))  # (q, q̇, the law's own states)
    states[0, :nq] = x0
    states[1:, :nq] = X[0:nq, :].T
    states[1:, nq:] = X[lay.xc, :].T
    flag = X[lay.flag, -1] > 0
    t_div = float(X[lay.t_div, -1]) if flag else math.nan
    z = np.array(X[lay.z, -1])
    held = np.array(X[lay.tau_h, :].T) if lay.held else None  # the torque of each step
    del X
    if flag:
        k = int(round(t_div / scn.dt))  # first sample that is not a valid state
        states[k:, :] = np.nan
    tau, s, qd, dqd = (a.T for a in lib.call("armsmc_signals", states.T, t, *ins[1:3], ins[4]))
    if held is not None:
        tau = _held_torque(scn, tau, held, ins[4])
    if not gains.family.has_surface:
        s = np.full_like(s, np.nan)
    nj = scn.n
    J = math.inf if flag else float(sum(np.sqrt(z[i]) for i in range(nj)))
    ise = np.full(nj, math.inf) if flag else np.array(z, float)
    res = SimResult(
        t=t,
        q=states[:, 0:nj],
        dq=states[:, nj : 2 * nj],
        qd=qd,
        dqd=dqd,
        tau=tau,
        s=s,
        J=J,
        ise=ise,
        diverged=bool(flag),
        t_diverged=t_div,
        scenario=scn,
        gains=gains,
        backend=lib.backend,
        disturbance=ins[6][1 : 1 + nj].T,
        xc=states[:, nq:],
    )
    if flag:
        res.diagnosis = diagnose(scn, gains, t_div)
    return res


def _held_torque(scn: Scenario, at_samples: np.ndarray, held: np.ndarray, cfg) -> np.ndarray:
    """The applied torque of a held law per sample: sample ``k`` (time ``t_k``) shows the
    torque held over the step that starts there (row ``k`` of ``held``, limited as the plant
    applies it); the last sample the law's own at ``t_N`` if a control instant falls there,
    else the torque still held."""
    lim = np.asarray(cfg, float)[1 : 1 + scn.n]
    out = np.empty_like(at_samples)
    out[:-1] = np.clip(held, -lim, lim)
    m, N = scn.numerics.hold_steps, scn.n_steps
    out[-1] = at_samples[-1] if N % m == 0 else out[-2]
    return np.where(np.isnan(at_samples), np.nan, out)  # none after a divergence


def stiffness(scn: Scenario, gains: Gains, e: np.ndarray | None = None) -> float:
    """Largest rate ``(k_p + γ μ |e|^(μ−1)) / k_d`` [1/s] of the sliding dynamics at ``e``
    (default the initial error), the fastest eigenvalue RK4 must resolve."""
    if e is None:
        fref = _reference_function(tuple(scn.reference))
        e = np.array(scn.q0) - np.array(fref(0.0)[0], float).ravel()
    e = np.abs(np.asarray(e, float))
    kp, kd, gamma, mu = gains.family.surface_gains(gains)
    if gains.family.has_surface:
        rate = (kp + gamma * mu * e ** (mu - 1)) / kd
    else:
        rate = np.array([kd.max(), math.sqrt(kp.max())])
    return float(np.max(rate))


def diagnose(scn: Scenario, gains: Gains, t_div: float) -> str:
    """One line on why a rollout diverged and what to try."""
    head = f"diverged at t = {t_div:.4g} s"
    bad = _bad_reference(scn, t_div)
    if bad:
        return (
            f"{head}: the reference ({bad}) is not finite there or exceeds the bound "
            f"{scn.divergence_bound:g} (a division by zero, a function outside its domain "
            "or a blow-up in the expression); change the reference"
        )
    with np.errstate(all="ignore"):
        lam = stiffness(scn, gains)
    ratio = lam * scn.dt
    if gains.family.has_surface and ratio > RK4_LIMIT:
        dt_ok = 0.9 * RK4_LIMIT / lam
        if not (math.isfinite(dt_ok) and dt_ok >= MIN_SUGGESTED_DT):
            return (
                f"{head}: the closed loop is stiff beyond any practical step — "
                f"(kp + gamma*mu*|e(0)|^(mu-1))/kd = {lam:.3g} 1/s (dt*rate = {ratio:.3g} > "
                f"{RK4_LIMIT}, RK4's stability limit); use smaller gains (a smaller mu or "
                "gamma, a larger kd)"
            )
        return (
            f"{head}: the closed loop is stiff — (kp + gamma*mu*|e(0)|^(mu-1))/kd = "
            f"{lam:.3g} 1/s, so dt*rate = {ratio:.3g} > {RK4_LIMIT} (RK4's stability limit); "
            f"try --dt {_nice_dt(dt_ok, scn.horizon)} or smaller, or check it "
            "with a CVODES reference run (armsmc simulate --integrator cvodes)"
        )
    return (
        f"{head}: the state left the bound {scn.divergence_bound:g} or became non-finite "
        f"(stiffness estimate dt*rate = {ratio:.3g}); try a smaller --dt, smaller gains, or "
        "a torque limit"
    )


def _bad_reference(scn: Scenario, t_div: float) -> str:
    """The reference signals (q_d and its first two derivatives, per joint) that are not
    finite, or larger than the divergence bound, at the RK4 stage times of the step that
    ended at ``t_div``, as text; "" if there are none."""
    if not math.isfinite(t_div):
        return ""
    ts = np.array([[t_div - scn.dt, t_div - scn.dt / 2, t_div]])
    R = _reference_function(tuple(scn.reference)).map(3)(ts)
    names = []
    for label, arr in zip(("q_d", "dq_d/dt", "d2q_d/dt2"), R, strict=True):
        a = np.abs(np.array(arr, float))
        for j in range(scn.n):
            if not np.all(a[j] <= scn.divergence_bound):  # NaN fails too
                names.append(f"{label} of joint {j + 1}")
    return ", ".join(names)


def _nice_dt(dt: float, horizon: float) -> str:
    """A round step below ``dt`` that divides the horizon (``dt`` itself, formatted, when
    it is not a positive finite number or too small for a round one; never raises)."""
    if not (math.isfinite(dt) and dt > 0):
        return f"{dt:g}"
    e = math.floor(math.log10(dt))
    for m in (5, 2, 1):
        cand = m * 10.0**e
        if 0 < cand <= dt:
            n = horizon / cand
            if math.isfinite(n) and abs(n - round(n)) < 1e-9 * n:
                return f"{cand:g}"
    cand = 10.0**e
    return f"{cand:g}" if 0 < cand <= dt else f"{dt:g}"
