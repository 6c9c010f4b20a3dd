"""A CVODES reference run of the closed loop (``armsmc simulate --integrator cvodes``).

The compiled rollouts integrate with fixed-step RK4; for a stiff closed loop (Table 1's
NSMC row, ``γ = 800, μ = 5`` from ``e = π``) RK4 at ``dt = 1 ms`` leaves its stability
region and diverges. This module integrates the *same* closed-loop ODE, the one
:func:`armsmc.control.laws.closed_loop` builds, with CasADi's interface to SUNDIALS CVODES (BDF,
adaptive step and order, error control), so that such a case can be checked without
guessing a step:

- the disturbance ``d_k`` is held constant over each interval ``[t_k, t_k + dt)`` exactly as
  in the RK4 rollout, and the integrator is restarted at every interval boundary (the
  right-hand side jumps there);
- the state is reported on the same ``dt`` grid, so a :class:`~armsmc.sim.simulate.SimResult`
  from here has the shapes of one from :func:`armsmc.sim.simulate.simulate`;
- ``J`` (eq. 27) comes from the same two quadrature states ``ż = e∘e``, integrated with the
  arm under the same error control;
- a rollout has diverged when CVODES fails on an interval or when, at the end of an
  interval, ``q`` or ``q̇`` is non-finite or above ``divergence_bound`` (as for RK4).

It runs the closed loop in CasADi's virtual machine, one CVODES call per interval: a 10 s
run at ``dt = 1 ms`` takes a few seconds. It is a reference for checking, not a tuning
back-end.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ..control.laws import LawSpec, closed_loop, reference
from ..control.scenario import Gains, Scenario
from ..errors import ParameterError
from .integrators import integrator
from .simulate import SimResult

#: Default tolerances of the reference run (tight: it is the yardstick for RK4).
RELTOL = 1e-10
ABSTOL = 1e-10
#: Most internal CVODES steps per ``dt`` interval.
MAX_NUM_STEPS = 100_000


@lru_cache(maxsize=8)
def _functions(spec: LawSpec, dt: float, reltol: float, abstol: float, max_num_steps: int):
    """``(integrator over one interval, signals map builder, reference function)``."""
    cl = closed_loop(spec)
    f = ca.Function(
        "f",
        [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d],
        [ca.vertcat(cl.xdot, cl.e * cl.e)],
    )
    nx = cl.x.numel()
    y = ca.SX.sym("y", nx + nx // 2)  # (q, q̇, z)
    tloc = ca.SX.sym("tloc")  # time since t_k
    tk = ca.SX.sym("tk")
    par = ca.vertcat(cl.p, cl.arm, cl.plant, cl.cfg, cl.d, tk)
    ode = f(y[0:nx], tk + tloc, cl.p, cl.arm, cl.plant, cl.cfg, cl.d)
    opts = {
        "reltol": reltol,
        "abstol": abstol,
        "max_num_steps": max_num_steps,
        "disable_internal_warnings": True,
    }
    ode = {"x": y, "t": tloc, "p": par, "ode": ode}
    F = integrator("cvodes").interval("armsmc_cvodes", ode, dt, opts)
    sig = ca.Function("signals", [cl.x, cl.t, cl.p, cl.arm, cl.cfg], [cl.tau, cl.s])
    ref = reference(spec.reference)
    fref = ca.Function("ref", [ref.t], [ref.qd, ref.dqd])
    return F, sig, fref


def simulate_cvodes(
    scn: Scenario,
    gains: Gains | None = None,
    *,
    disturbance: np.ndarray | None = None,
    reltol: float = RELTOL,
    abstol: float = ABSTOL,
    max_num_steps: int = MAX_NUM_STEPS,
) -> SimResult:
    """Simulate ``gains`` (default the scenario's) under ``scn`` with CVODES.

    The result has the fields and shapes of :func:`armsmc.sim.simulate.simulate` (``backend``
    is ``"cvodes"``); after a divergence the samples from the failing interval's end on are
    NaN and ``J = inf``.

    Examples
    --------
    >>> from armsmc.params import PAPER, preset
    >>> r = simulate_cvodes(PAPER.replace(horizon=0.01), preset("nsmc"))
    >>> r.q.shape, r.diverged, r.backend
    ((11, 2), False, 'cvodes')
    """
    gains = gains or scn.gains
    for name, v in (("reltol", reltol), ("abstol", abstol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"cvodes {name} must be a number > 0; got {v!r}")
    if isinstance(max_num_steps, bool) or not isinstance(max_num_steps, int) or max_num_steps < 1:
        raise ParameterError(f"cvodes max_num_steps must be an integer >= 1; got {max_num_steps!r}")
    spec = LawSpec.for_scenario(scn, gains.controller)
    if spec.held or spec.law_object.states:
        raise ParameterError(
            "the CVODES reference run takes a continuous-time law without states of its own; "
            f"got {gains.controller}" + (" with a control period" if spec.held else "")
        )
    F, sig, fref = _functions(spec, float(scn.dt), float(reltol), float(abstol), max_num_steps)
    n, dt = scn.n_steps, scn.dt
    d = scn.disturbance() if disturbance is None else np.asarray(disturbance, float)
    nj = scn.n
    if d.shape != (n, nj):
        raise ParameterError(f"disturbance must have shape ({n}, {nj}); got {d.shape}")
    ins = scn.inputs(gains, d)  # the one packing of the compiled inputs
    p, arm, cfg = ins.p, ins.arm, ins.cfg
    par = np.concatenate([p, arm, ins.plant, cfg, np.zeros(nj + 1)])
    Y = np.full((n + 1, 3 * nj), np.nan)
    Y[0] = [*scn.q0, *scn.dq0, *np.zeros(nj)]
    t_div = math.nan
    bound = scn.divergence_bound
    for k in range(n):
        par[-1 - nj : -1] = d[k]
        par[-1] = k * dt
        try:
            y = np.array(F(x0=Y[k], p=par)["xf"], float).ravel()
        except RuntimeError:  # CVODES gave up on this interval (too many steps, h -> hmin)
            y = None
        if y is None or not np.all(np.abs(y[0 : 2 * nj]) < bound) or not np.all(np.isfinite(y)):
            t_div = (k + 1) * dt
            break
        Y[k + 1] = y
    diverged = math.isfinite(t_div)
    t = np.arange(n + 1) * dt
    R = fref.map(n + 1)(t[None, :])
    qd = np.array(R[0], float).T
    dqd = np.array(R[1], float).T
    tau, s = sig.map(n + 1)(Y[:, 0 : 2 * nj].T, t[None, :], p, arm, cfg)
    tau = np.array(tau, float).T
    s = np.array(s, float).T
    if not gains.family.has_surface:
        s = np.full_like(s, np.nan)
    z = Y[n, 2 * nj :]
    res = SimResult(
        t=t,
        q=Y[:, 0:nj],
        dq=Y[:, nj : 2 * nj],
        qd=qd,
        dqd=dqd,
        tau=tau,
        s=s,
        J=math.inf if diverged else float(sum(np.sqrt(z[i]) for i in range(nj))),
        ise=np.full(nj, math.inf) if diverged else np.array(z, float),
        diverged=diverged,
        t_diverged=t_div,
        scenario=scn,
        gains=gains,
        backend="cvodes",
        disturbance=d,
    )
    if diverged:
        res.diagnosis = (
            f"diverged at t = {t_div:.4g} s under CVODES (reltol {reltol:g}, abstol "
            f"{abstol:g}): CVODES failed on the interval or the state left the bound "
            f"{bound:g}; the closed loop itself blows up (not a step-size problem of RK4)"
        )
    return res
