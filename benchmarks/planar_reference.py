"""Plain-NumPy reference of the n-joint planar closed loop (point masses at the link tips).

An *independent* implementation for cross-checking the compiled rollouts of ``planar-N``
arms: it imports nothing from ``armsmc`` and uses no SymPy. Where
``benchmarks/numpy_reference.py`` writes the paper's 2-joint model out by hand, this module
builds the dynamics of any number of links from kinematics (d'Alembert's principle for point
masses), not from a Lagrangian:

    phi_i = q_1 + ... + q_i                      (absolute angle of link i, from the upward
                                                  vertical; joint angles relative)
    p_k   = sum_{i<=k} L_i (sin phi_i, cos phi_i)        (tip k)
    J_k[:, j] = sum_{j<=i<=k} L_i (cos phi_i, -sin phi_i)  (dp_k/dq_j)
    a_k^0 = sum_{i<=k} L_i (-sin phi_i, -cos phi_i) phi_i'^2   (tip acceleration at q'' = 0)

    B(q)      = sum_k M_k J_k^T J_k
    C(q,q')q' = sum_k M_k J_k^T a_k^0
    G(q)      = sum_k M_k g J_k^T (0, 1)          (P = sum_k M_k g y_k)

The controllers and the RK4 loop follow docs/mathematics.md as ``numpy_reference.py`` does
(NSMC / PDSMC / SMC surfaces, equivalent control on the nominal model, the reaching terms,
PD, computed torque), with ``x = (q, q', z)``, ``z' = e*e`` and ``J = sum_i sqrt(z_i(T))``.
"""

from __future__ import annotations

import math

import numpy as np


def _tips(q, L):
    phi = np.cumsum(q)
    return phi, np.sin(phi), np.cos(phi)


def inertia(q, M, L):
    """``B(q)`` from the tip Jacobians."""
    n = len(q)
    _, s, c = _tips(q, L)
    B = np.zeros((n, n))
    for k in range(n):
        J = np.zeros((2, n))
        for j in range(k + 1):
            for i in range(j, k + 1):
                J[0, j] += L[i] * c[i]
                J[1, j] -= L[i] * s[i]
        B += M[k] * J.T @ J
    return B


def bias(q, dq, M, L, g):
    """``C(q, q') q' + G(q)`` from the tip Jacobians and velocity-product accelerations."""
    n = len(q)
    _, s, c = _tips(q, L)
    w = np.cumsum(dq)  # phi_i'
    out = np.zeros(n)
    for k in range(n):
        J = np.zeros((2, n))
        for j in range(k + 1):
            for i in range(j, k + 1):
                J[0, j] += L[i] * c[i]
                J[1, j] -= L[i] * s[i]
        a0 = np.zeros(2)
        for i in range(k + 1):
            a0 += L[i] * np.array([-s[i], -c[i]]) * w[i] ** 2
        out += M[k] * (J.T @ a0 + g * J.T @ np.array([0.0, 1.0]))
    return out


def simulate(
    gains,
    reference,
    *,
    controller="nsmc",
    reaching="decoupled",
    switching="sign",
    phi=0.05,
    M,
    L,
    g=9.81,
    plant=None,
    q0,
    dq0,
    dt=1e-3,
    T=10.0,
    bound=1e6,
):
    """RK4 rollout; returns ``{"J", "ise", "diverged", "x_final"}``.

    ``gains``: dict with ``kp1..kpn, kd1..kdn, Ks, gamma, mu`` (PD and CT read kp, kd);
    ``reference``: ``(qd(t), dqd(t), ddqd(t))`` returning arrays of n; ``plant``: optional
    ``(M, L, g)`` of the simulated arm (default the nominal one).
    """
    n = len(q0)
    M, L = np.asarray(M, float), np.asarray(L, float)
    Mp, Lp, gp = (M, L, g) if plant is None else (np.asarray(plant[0]), np.asarray(plant[1]),
                                                  plant[2])  # fmt: skip
    kp = np.array([gains[f"kp{i}"] for i in range(1, n + 1)], float)
    kd = np.array([gains[f"kd{i}"] for i in range(1, n + 1)], float)
    Ks, gam, mu = float(gains["Ks"]), float(gains["gamma"]), float(gains["mu"])
    qd, dqd, ddqd = reference

    def w(s):
        if switching == "sign" or reaching == "paper":
            return np.sign(s)
        if switching == "sat":
            return np.clip(s / phi, -1.0, 1.0)
        return np.tanh(s / phi)

    def control(t, q, dq):
        e, de = q - qd(t), dq - dqd(t)
        if controller == "pd":
            return -kp * e - kd * de
        B = inertia(q, M, L)
        h = bias(q, dq, M, L, g)
        if controller == "ctlqr":
            return B @ (ddqd(t) - kp * e - kd * de) + h
        ae = np.abs(e)
        s = kp * e + kd * de + gam * np.sign(e) * ae**mu
        dphi = gam * mu * ae ** (mu - 1.0) * de
        tau_eq = h + B @ (ddqd(t) - (kp * de + dphi) / kd)
        if reaching == "decoupled":
            tau_s = -B @ (Ks * w(s) / kd)
        elif reaching == "torque":
            tau_s = -Ks * w(s)
        else:
            tau_s = Ks * np.sign(s)
        return tau_eq + tau_s

    def f(t, x):
        q, dq = x[:n], x[n : 2 * n]
        tau = control(t, q, dq)
        ddq = np.linalg.solve(inertia(q, Mp, Lp), tau - bias(q, dq, Mp, Lp, gp))
        e = q - qd(t)
        return np.concatenate((dq, ddq, e * e))

    x = np.concatenate([np.asarray(q0, float), np.asarray(dq0, float), np.zeros(n)])
    N = int(round(T / dt))
    with np.errstate(all="ignore"):
        for k in range(N):
            t = k * dt
            k1 = f(t, x)
            k2 = f(t + dt / 2, x + dt / 2 * k1)
            k3 = f(t + dt / 2, x + dt / 2 * k2)
            k4 = f(t + dt, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(x)) or np.max(np.abs(x[: 2 * n])) > bound:
                return {"J": math.inf, "ise": np.full(n, math.inf), "diverged": True,
                        "x_final": x}  # fmt: skip
    ise = x[2 * n :]
    return {"J": float(np.sum(np.sqrt(ise))), "ise": ise, "diverged": False, "x_final": x}
