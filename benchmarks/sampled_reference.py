"""Plain-NumPy references for the paper's arm under two controllers beyond the paper:
super-twisting SMC and sampled-data (held) control.

Independent of ``armsmc`` (it uses the hand-written model of :mod:`numpy_reference`), an
ordinary per-step loop, to be read against docs/mathematics.md:

Super-twisting on the NSMC surface ``s = K_e e + K_v e' + gamma sig(e)^mu``::

    a_eq  = q_d'' - K_v^-1 (K_e e' + gamma mu |e|^(mu-1) e')
    w     = k1 sqrt(|s|) sign(s) - v,        v' = -k2 sign(s)
    tau   = C q' + G + B (a_eq - K_v^-1 w)

``v`` (one per joint, v(0) = 0) is integrated with the arm by the same RK4 steps.

Sampled-data control with period T = m dt: at the start of every m-th step (t_k = k T) the
law is evaluated from the state then and its torque (after the limit) held until the next
control instant — every RK4 stage in between uses it; a super-twisting ``v`` advances at the
control instants by one explicit Euler step of length T.
"""

from __future__ import annotations

import math

import numpy as np

try:  # as a module of the repository's benchmarks/ package, or as a script beside it
    from benchmarks.numpy_reference import (
        _arm_params,
        coriolis,
        gravity,
        inertia,
        make_controller,
        paper_reference,
        rk4_step,
        solve2,
    )
except ImportError:  # pragma: no cover
    from numpy_reference import (  # type: ignore[no-redef]
        _arm_params,
        coriolis,
        gravity,
        inertia,
        make_controller,
        paper_reference,
        rk4_step,
        solve2,
    )


def stsmc_law(gains, arm=None, reference=None):
    """``law(t, q, dq, v) -> (tau, s, vdot)`` of super-twisting on the NSMC surface."""
    p = _arm_params(arm)
    qd, dqd, ddqd = paper_reference() if reference is None else reference
    Ke = np.array([gains["kp1"], gains["kp2"]], float)
    Kv = np.array([gains["kd1"], gains["kd2"]], float)
    gamma, mu = float(gains["gamma"]), float(gains["mu"])
    k1, k2 = float(gains["k1"]), float(gains["k2"])

    def law(t, q, dq, v):
        e = q - qd(t)
        de = dq - dqd(t)
        s = Ke * e + Kv * de + gamma * np.sign(e) * np.abs(e) ** mu
        a_eq = ddqd(t) - (Ke * de + gamma * mu * np.abs(e) ** (mu - 1.0) * de) / Kv
        w = k1 * np.sqrt(np.abs(s)) * np.sign(s) - v
        tau = coriolis(q, dq, p) @ dq + gravity(q, p) + inertia(q, p) @ (a_eq - w / Kv)
        return tau, s, -k2 * np.sign(s)

    return law


def _plant(pp, qd):
    def accel(t, q, dq, tau, d):
        rhs = tau - coriolis(q, dq, pp) @ dq - gravity(q, pp)
        return solve2(inertia(q, pp), rhs) + d

    return accel


def simulate(controller, gains, *, dt=1e-3, T=10.0, control_period=None, q0=(math.pi, -math.pi),
             dq0=(0.0, 0.0), arm=None, plant=None, torque_limit=None, reaching="decoupled",
             switching="sign", phi=0.05, bound=1e6):  # fmt: skip
    """The closed loop of ``controller`` ("stsmc", or any of :mod:`numpy_reference`'s) on the
    paper's arm and reference; continuous-time when ``control_period`` is None, else held.

    Returns a dict with ``J``, ``ise``, ``diverged``, ``t_diverged``, ``x`` (N+1, 4),
    ``v`` (N+1, 2) (super-twisting's state; zeros otherwise) and ``tau`` (N+1, 2) the
    applied torque of each sample (for a held law: the torque held over the step that
    starts there; the last row the law's at t_N if that is a control instant, else the
    torque still held)."""
    N = int(round(T / dt))
    p_nom = _arm_params(arm)
    p_pl = p_nom if plant is None else _arm_params(plant)
    reference = paper_reference()
    qd = reference[0]
    lim = None if torque_limit is None else np.broadcast_to(np.asarray(torque_limit, float), (2,))

    def limit(tau):
        return tau if lim is None else np.clip(tau, -lim, lim)

    if controller == "stsmc":
        st = stsmc_law(gains, p_nom, reference)

        def law(t, q, dq, v):
            tau, s, vdot = st(t, q, dq, v)
            return limit(tau), vdot
    else:
        ctl = make_controller(controller, gains, reaching=reaching, switching=switching,
                              phi=phi, arm=p_nom, torque_limit=torque_limit,
                              reference=reference)  # fmt: skip

        def law(t, q, dq, v):
            return ctl(t, q, dq)[0], np.zeros(2)

    accel = _plant(p_pl, qd)
    m = None if control_period is None else int(round(control_period / dt))
    x = np.array([*q0, *dq0, 0.0, 0.0], float)  # q, dq, z
    v = np.zeros(2)
    xs, vs, taus = [x[0:4].copy()], [v.copy()], []
    held = np.zeros(2)
    diverged, t_div = False, math.nan
    with np.errstate(all="ignore"):
        for k in range(N):
            t = k * dt
            if m is None:

                def f(tt, y, d):
                    q, dq, vv = y[0:2], y[2:4], y[6:8]
                    tau, vdot = law(tt, q, dq, vv)
                    return np.concatenate((dq, accel(tt, q, dq, tau, d), (q - qd(tt)) ** 2, vdot))

                taus.append(law(t, x[0:2], x[2:4], v)[0])
                y = rk4_step(f, t, np.concatenate((x, v)), dt, np.zeros(2))
                x, v = y[0:6], y[6:8]
            else:
                if k % m == 0:
                    held, vdot = law(t, x[0:2], x[2:4], v)
                    v = v + m * dt * vdot
                taus.append(held.copy())

                def f(tt, y, d, tau=held):
                    q, dq = y[0:2], y[2:4]
                    return np.concatenate((dq, accel(tt, q, dq, tau, d), (q - qd(tt)) ** 2))

                x = rk4_step(f, t, x, dt, np.zeros(2))
            xs.append(x[0:4].copy())
            vs.append(v.copy())
            if not np.all(np.isfinite(x)) or np.max(np.abs(x[0:4])) > bound:
                diverged, t_div = True, (k + 1) * dt
                break
    if m is None or N % m == 0:
        taus.append(law(N * dt, x[0:2], x[2:4], v)[0])
    else:
        taus.append(held.copy())
    J = math.inf if diverged else math.sqrt(x[4]) + math.sqrt(x[5])
    return {
        "J": J,
        "ise": np.array([math.inf, math.inf]) if diverged else x[4:6].copy(),
        "diverged": diverged,
        "t_diverged": t_div,
        "x": np.array(xs),
        "v": np.array(vs),
        "tau": np.array(taus),
    }
