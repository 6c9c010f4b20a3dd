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

from ..control.laws import LawSpec, reference
from ..control.registry import controller as controller_entry
from ..errors import ParameterError
from ..io import write_output_text
from ..limits import check_memory, trajectory_bytes
from ..params import SLIDING, Gains, Scenario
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
    n = scn.n_steps
    x0 = np.array([*scn.q0, *scn.dq0], float)
    p = np.array(gains.as_vector(), float)
    arm = np.array(scn.arm.as_vector(), float)
    plant = np.array(scn.plant_params.as_vector(), float)
    if gains.n != scn.n:
        raise ParameterError(f"gains are for {gains.n} joints; the scenario's arm has {scn.n}")
    lim = scn.effective_torque_limit or (math.inf,) * scn.n
    cfg = np.array([scn.phi, *lim], float)
    sc = np.array([scn.dt, scn.divergence_bound], float)
    d = scn.disturbance() if disturbance is None else np.asarray(disturbance, float)
    if d.shape != (n, scn.n):
        raise ParameterError(f"disturbance must have shape ({n}, {scn.n}); got {d.shape}")
    # (1 + joints, n) with column-major memory, the order the compiled functions read.
    U = np.column_stack([np.arange(n) * scn.dt, d]).T
    return x0, p, arm, plant, cfg, sc, U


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
    return load(BuildKey(spec), backend)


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
    return load(BuildKey(make(scn, controller), sensitivities=True), backend)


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
        of :meth:`Gains.as_vector`.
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
) -> np.ndarray:
    """Objective ``J`` of every row of ``X`` in one call: gain vectors in the order of
    ``scn.gain_names`` (shape ``(rows, 2n + 3)``), or ``controller``'s own tuning vectors
    (:meth:`armsmc.control.registry.Controller.tuning_names`, e.g. ``kp_i, kd_i`` for PD).

    Rows are evaluated by the compiled ``armsmc_batch`` map (with ``threads`` workers
    inside C; 0 means all cores). Rows that the laws would reject (``mu < 1``, non-positive
    gains) are not simulated and get ``inf``.
    """
    X = np.atleast_2d(np.asarray(X, float))
    width = len(scn.gain_names)
    own = controller_entry(controller)
    mapped = None
    if X.ndim == 2 and X.shape[1] != width and X.shape[1] == len(own.tuning_names(scn.n)):
        X, mapped = own.compiled_rows(X, scn.n)  # the controller's own vector
        X = np.where(mapped[:, None], X, np.asarray(scn.gains.as_vector())[None, :])
    if X.ndim != 2 or X.shape[1] != width:
        raise ParameterError(
            f"X must have shape (rows, {width}) ({', '.join(scn.gain_names)}) or "
            f"(rows, {len(own.tuning_names(scn.n))}), {controller}'s own vector "
            f"({', '.join(own.tuning_names(scn.n))}); got {X.shape}"
        )
    n = X.shape[0]
    lib = library(scn, controller, backend=backend, specialise=specialise)
    if threads <= 0:
        threads = os.cpu_count() or 1
    threads = max(1, min(int(threads), n))
    base = Gains.from_vector(controller, X[0]) if _valid_row(controller, X[0]) else None
    x0, _, arm, plant, cfg, sc, U = _inputs(scn, base or scn.gains, disturbance)
    valid = np.array([_valid_row(controller, r) for r in X])
    if mapped is not None:
        valid &= mapped
    P = np.where(valid[:, None], X, np.asarray(scn.gains.as_vector())[None, :]).T
    J = lib.call("armsmc_batch", x0, P, arm, plant, cfg, sc, U, threads=threads)[0].ravel()
    J[~valid] = np.inf
    J[~np.isfinite(J)] = np.inf
    return J


def _valid_row(controller: str, row: np.ndarray) -> bool:
    if not np.all(np.isfinite(row)):
        return False
    m = row.size - 3  # the per-joint kp, kd
    if np.any(row[:m] <= 0):
        return False
    if controller in SLIDING and (row[m] <= 0 or row[m + 1] < 0 or row[m + 2] < 1):
        return False
    return True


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
        :func:`armsmc.analysis.metrics.simulation_metrics`."""
        from ..analysis.metrics import simulation_metrics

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

    def plot(self, path, title: str | None = None) -> None:
        """Tracking, error and torque per joint in one PNG (atomically)."""
        from ..reports.figures import plot_simulation

        plot_simulation(self, path, title=title)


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
    nq = lay.n_x
    n = scn.n_steps
    t = np.arange(n + 1) * scn.dt
    x0 = ins[0]
    states = np.empty((n + 1, nq))
    states[0] = x0
    states[1:] = X[0:nq, :].T
    flag = X[lay.flag, -1] > 0
    t_div = float(X[lay.t_div, -1]) if flag else math.nan
    z = np.array(X[lay.z, -1])
    del X
    if flag:
        k = int(round(t_div / scn.dt))  # first sample that is not a valid state
        states[k:, :] = np.nan
    tau, s, qd, dqd = (a.T for a in lib.call("armsmc_signals", states.T, t, *ins[1:3], ins[4]))
    if gains.controller not in SLIDING:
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
    )
    if flag:
        res.diagnosis = diagnose(scn, gains, t_div)
    return res


def stiffness(scn: Scenario, gains: Gains, e: np.ndarray | None = None) -> float:
    """Largest rate ``(k_p + γ μ |e|^(μ−1)) / k_d`` [1/s] of the sliding dynamics at ``e``
    (default the initial error), the fastest eigenvalue RK4 must resolve."""
    if e is None:
        fref = _reference_function(tuple(scn.reference))
        e = np.array(scn.q0) - np.array(fref(0.0)[0], float).ravel()
    e = np.abs(np.asarray(e, float))
    kp, kd = gains.kp, gains.kd
    if gains.controller in SLIDING:
        rate = (kp + gains.gamma * gains.mu * e ** (gains.mu - 1)) / kd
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
    if gains.controller in SLIDING and ratio > RK4_LIMIT:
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
