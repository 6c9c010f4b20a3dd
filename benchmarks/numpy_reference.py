"""Plain-NumPy reference simulation of the closed loop of docs/mathematics.md.

This module is an *independent* implementation, written by hand from the equations
(it imports nothing from ``armsmc`` and uses no SymPy), used to cross-check the
project's CasADi / generated-C rollouts.  It is deliberately an ordinary per-step
Python loop over small NumPy arrays so that it can be read line by line against
docs/mathematics.md.

Model (point masses M1, M2 at the link tips, angles from the upward vertical)::

    B(q) q'' + C(q, q') q' + G(q) = tau

    h   = M2 L1 L2 sin q2
    B   = [[(M1+M2) L1^2 + M2 L2^2 + 2 M2 L1 L2 cos q2,  M2 L2^2 + M2 L1 L2 cos q2],
           [M2 L2^2 + M2 L1 L2 cos q2,                    M2 L2^2                 ]]
    C   = [[-h q2',  -h (q1' + q2')],            (Christoffel-symbol matrix)
           [ h q1',   0            ]]
    C q' = [-h (2 q1' q2' + q2'^2),  +h q1'^2]    (the paper's Appendix A prints the
                                                   second entry as -h q1' q2': wrong)
    G   = [-(M1+M2) g L1 sin q1 - M2 g L2 sin(q1+q2),  -M2 g L2 sin(q1+q2)]

These follow from L = T - P with x1 = L1 sin q1, y1 = L1 cos q1,
x2 = x1 + L2 sin(q1+q2), y2 = y1 + L2 cos(q1+q2), T = 1/2 M1 |v1|^2 + 1/2 M2 |v2|^2,
P = M1 g y1 + M2 g y2.

Controllers, with e = q - q_d(t), e' = q' - q_d'(t), all sliding surfaces written as
s = K_e e + K_v e' + gamma sig(e)^mu (K_e, K_v diagonal, sig(e)^mu = sign(e)|e|^mu):

    "smc"    s = e' + lam e            (K_e = lam, K_v = 1, gamma = 0)
    "pdsmc"  s = kp e + kd e'          (gamma = 0, mu = 1 unless given)
    "nsmc"   s = kp e + kd e' + gamma sig(e)^mu,  mu >= 1
    "pd"     tau = -kp e - kd e'
    "none"   tau = 0

    tau_eq = C q' + G + B [q_d'' - K_v^-1 (K_e e' + gamma mu |e|^(mu-1) e')]  (|0|^0 = 1)
    tau    = tau_eq + tau_s, with the reaching term
        "decoupled"  tau_s = -B K_v^-1 K_s w(s)     (nominal loop: s' = -K_s w(s))
        "torque"     tau_s = -K_s w(s)
        "paper"      tau_s = +K_s sign(s)            (eq. 22 as printed; always sign)
    w(s): "sign" np.sign(s), "sat" clip(s/phi, -1, 1), "tanh" tanh(s/phi).

Plant: q'' = B_p^-1 (tau - C_p q' - G_p) + d_k, with optional torque saturation of tau.
Integration: classic RK4 with fixed step dt on x = (q1, q2, q1', q2', z1, z2),
z' = e*e; the controller is evaluated in every RK4 stage (continuous-time law);
d_k is held over step k.  J = sqrt(z1(T)) + sqrt(z2(T)).
"""

from __future__ import annotations

import math
import time

import numpy as np

# --------------------------------------------------------------------------------------
# Parameters, reference, presets
# --------------------------------------------------------------------------------------

DEFAULT_ARM = {"M1": 1.0, "M2": 1.0, "L1": 1.0, "L2": 1.0, "g": 9.81}

CONTROLLERS = ("smc", "pdsmc", "nsmc", "pd", "none")
REACHINGS = ("decoupled", "torque", "paper")
SWITCHINGS = ("sign", "sat", "tanh")

# Gain presets of the paper (section 6 and Table 1).
PRESETS = {
    "pd": ("pd", {"kp1": 200.0, "kd1": 30.0, "kp2": 200.0, "kd2": 30.0}),
    "smc": ("smc", {"lam1": 0.1, "lam2": 0.1, "Ks": 10.0}),
    "pdsmc": ("pdsmc", {"kp1": 200.0, "kd1": 30.0, "kp2": 200.0, "kd2": 30.0, "Ks": 10.0}),
    "nsmc": (
        "nsmc",
        {"kp1": 200.0, "kd1": 30.0, "kp2": 200.0, "kd2": 30.0, "Ks": 10.0}
        | {"gamma": 800.0, "mu": 5.0},
    ),
    "nsmc-gwo": (
        "nsmc",
        {"kp1": 325.4975, "kd1": 11.7131, "kp2": 323.9779, "kd2": 18.4774, "Ks": 5.3635}
        | {"gamma": 876.8679, "mu": 1.0410},
    ),
    "nsmc-egwo": (
        "nsmc",
        {"kp1": 345.1600, "kd1": 10.0639, "kp2": 353.9430, "kd2": 10.7992, "Ks": 5.1602}
        | {"gamma": 821.2728, "mu": 1.0031},
    ),
}


def paper_reference():
    """The paper's reference q_d = (sin 4.17 t, 1.2 sin 5.11 t) and its derivatives."""
    w1, w2, a2 = 4.17, 5.11, 1.2

    def qd(t):
        return np.array([math.sin(w1 * t), a2 * math.sin(w2 * t)])

    def dqd(t):
        return np.array([w1 * math.cos(w1 * t), a2 * w2 * math.cos(w2 * t)])

    def ddqd(t):
        return np.array([-w1 * w1 * math.sin(w1 * t), -a2 * w2 * w2 * math.sin(w2 * t)])

    return qd, dqd, ddqd


def _arm_params(arm):
    """Complete a (possibly partial) parameter dict with the defaults."""
    p = dict(DEFAULT_ARM)
    if arm is not None:
        unknown = set(arm) - set(DEFAULT_ARM)
        if unknown:
            raise ValueError(f"unknown arm parameter(s): {sorted(unknown)}")
        p.update({k: float(v) for k, v in arm.items()})
    return p


# --------------------------------------------------------------------------------------
# Model: B, C, G (and B', energy for the tests)
# --------------------------------------------------------------------------------------


def inertia(q, p):
    """Inertia matrix B(q)."""
    M1, M2, L1, L2 = p["M1"], p["M2"], p["L1"], p["L2"]
    c2 = np.cos(q[1])
    b11 = (M1 + M2) * L1**2 + M2 * L2**2 + 2.0 * M2 * L1 * L2 * c2
    b12 = M2 * L2**2 + M2 * L1 * L2 * c2
    b22 = M2 * L2**2
    return np.array([[b11, b12], [b12, b22]])


def inertia_dot(q, dq, p):
    """Time derivative of B(q) along q': dB/dt = (dB/dq2) q2'."""
    M2, L1, L2 = p["M2"], p["L1"], p["L2"]
    h = M2 * L1 * L2 * np.sin(q[1])
    return np.array([[-2.0 * h * dq[1], -h * dq[1]], [-h * dq[1], 0.0]])


def coriolis(q, dq, p):
    """Christoffel-symbol Coriolis/centrifugal matrix C(q, q')."""
    M2, L1, L2 = p["M2"], p["L1"], p["L2"]
    h = M2 * L1 * L2 * np.sin(q[1])
    return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])


def gravity(q, p):
    """Gravity vector G(q) = dP/dq."""
    M1, M2, L1, L2, g = p["M1"], p["M2"], p["L1"], p["L2"], p["g"]
    s12 = np.sin(q[0] + q[1])
    return np.array([-(M1 + M2) * g * L1 * np.sin(q[0]) - M2 * g * L2 * s12, -M2 * g * L2 * s12])


def energy(q, dq, p):
    """Total mechanical energy T + P = 1/2 q'^T B q' + M1 g y1 + M2 g y2."""
    M1, M2, L1, L2, g = p["M1"], p["M2"], p["L1"], p["L2"], p["g"]
    kinetic = 0.5 * dq @ inertia(q, p) @ dq
    y1 = L1 * np.cos(q[0])
    y2 = y1 + L2 * np.cos(q[0] + q[1])
    return kinetic + M1 * g * y1 + M2 * g * y2


def solve2(A, b):
    """Solve the 2x2 system A x = b (Cramer's rule)."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return np.array(
        [(A[1, 1] * b[0] - A[0, 1] * b[1]) / det, (A[0, 0] * b[1] - A[1, 0] * b[0]) / det]
    )


# --------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------


def surface_gains(controller, gains):
    """Map a controller's gains dict to (K_e, K_v, gamma, mu, K_s) of
    s = K_e e + K_v e' + gamma sig(e)^mu.  K_e, K_v are length-2 arrays (diagonals)."""
    g = dict(gains)
    if controller == "smc":
        Ke = np.array([g["lam1"], g["lam2"]], dtype=float)
        Kv = np.ones(2)
        gamma, mu = 0.0, 1.0
    elif controller == "pdsmc":
        Ke = np.array([g["kp1"], g["kp2"]], dtype=float)
        Kv = np.array([g["kd1"], g["kd2"]], dtype=float)
        gamma, mu = float(g.get("gamma", 0.0)), float(g.get("mu", 1.0))
    elif controller == "nsmc":
        Ke = np.array([g["kp1"], g["kp2"]], dtype=float)
        Kv = np.array([g["kd1"], g["kd2"]], dtype=float)
        gamma, mu = float(g["gamma"]), float(g["mu"])
    else:
        raise ValueError(f"{controller!r} has no sliding surface")
    Ks = float(g["Ks"])
    if np.any(Kv <= 0):
        raise ValueError(f"K_v must be positive, got {Kv}")
    if mu < 1.0:
        raise ValueError(f"mu must be >= 1 (the equivalent control is singular at e=0), got {mu}")
    return Ke, Kv, gamma, mu, Ks


def make_controller(
    controller,
    gains,
    *,
    reaching="decoupled",
    switching="sign",
    phi=0.05,
    arm=None,
    torque_limit=None,
    reference=None,
):
    """Return control(t, q, dq) -> (tau, s), the continuous-time control law.

    ``s`` is NaN for the controllers without a sliding surface ("pd", "none").
    ``tau`` is the applied torque (after the optional torque limit)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if reaching not in REACHINGS:
        raise ValueError(f"reaching must be one of {REACHINGS}, got {reaching!r}")
    if switching not in SWITCHINGS:
        raise ValueError(f"switching must be one of {SWITCHINGS}, got {switching!r}")
    if switching != "sign" and not phi > 0:
        raise ValueError(f"boundary layer phi must be > 0, got {phi}")
    p = _arm_params(arm)
    qd, dqd, ddqd = paper_reference() if reference is None else reference
    lim = None if torque_limit is None else np.broadcast_to(np.asarray(torque_limit, float), (2,))
    no_surface = np.full(2, np.nan)

    def limit(tau):
        return tau if lim is None else np.clip(tau, -lim, lim)

    if controller == "none":

        def control(t, q, dq):
            return limit(np.zeros(2)), no_surface

        return control

    if controller == "pd":
        kp = np.array([gains["kp1"], gains["kp2"]], dtype=float)
        kd = np.array([gains["kd1"], gains["kd2"]], dtype=float)

        def control(t, q, dq):
            e = q - qd(t)
            de = dq - dqd(t)
            return limit(-kp * e - kd * de), no_surface

        return control

    Ke, Kv, gamma, mu, Ks = surface_gains(controller, gains)

    def w(s):
        if switching == "sign":
            return np.sign(s)
        if switching == "sat":
            return np.clip(s / phi, -1.0, 1.0)
        return np.tanh(s / phi)

    def control(t, q, dq):
        e = q - qd(t)
        de = dq - dqd(t)
        abs_e = np.abs(e)
        s = Ke * e + Kv * de + gamma * np.sign(e) * abs_e**mu
        dphi_de = gamma * mu * abs_e ** (mu - 1.0) * de  # phi'(e) e'; numpy: 0.0**0.0 == 1
        B = inertia(q, p)
        tau_eq = coriolis(q, dq, p) @ dq + gravity(q, p) + B @ (ddqd(t) - (Ke * de + dphi_de) / Kv)
        if reaching == "decoupled":
            tau_s = -B @ (Ks * w(s) / Kv)
        elif reaching == "torque":
            tau_s = -Ks * w(s)
        else:  # "paper": eq. 22 as printed
            tau_s = Ks * np.sign(s)
        return limit(tau_eq + tau_s), s

    return control


# --------------------------------------------------------------------------------------
# Closed loop and RK4 rollout
# --------------------------------------------------------------------------------------


def closed_loop_rhs(control, plant_params, reference=None):
    """Return f(t, x, d) -> x' for x = (q1, q2, q1', q2', z1, z2)."""
    qd = (paper_reference() if reference is None else reference)[0]
    pp = plant_params

    def f(t, x, d):
        q, dq = x[0:2], x[2:4]
        tau, _ = control(t, q, dq)
        rhs = tau - coriolis(q, dq, pp) @ dq - gravity(q, pp)
        ddq = solve2(inertia(q, pp), rhs) + d
        e = q - qd(t)
        return np.concatenate((dq, ddq, e * e))

    return f


def rk4_step(f, t, x, dt, d):
    """One classic fourth-order Runge-Kutta step; d is held over the step."""
    k1 = f(t, x, d)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1, d)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2, d)
    k4 = f(t + dt, x + dt * k3, d)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def simulate(
    controller,
    gains,
    *,
    reaching="decoupled",
    switching="sign",
    phi=0.05,
    dt=1e-3,
    T=10.0,
    q0=(math.pi, -math.pi),
    dq0=(0.0, 0.0),
    arm=None,
    plant=None,
    disturbance=None,
    torque_limit=None,
    bound=1e6,
    reference=None,
    record=True,
):
    """Closed-loop RK4 rollout of docs/mathematics.md.

    Returns a dict with
      t (N+1,), x (N+1, 4), z (N+1, 2), tau (N+1, 2), s (N+1, 2)  -- None if record=False;
        tau and s are evaluated from the state and time of each sample; after a divergence
        the samples past the diverging step are NaN;
      J = sqrt(z1(T)) + sqrt(z2(T)) (inf if diverged), ise = (z1(T), z2(T)) (inf if diverged),
      diverged (bool), t_diverged (time at the end of the diverging step, NaN otherwise),
      x_final (6,) the last state computed.
    ``arm`` are the nominal (controller) parameters, ``plant`` the simulated ones
    (default: the nominal ones); ``disturbance`` is an (N, 2) array of d_k (default zeros).
    """
    N = int(round(T / dt))
    p_nom = _arm_params(arm)
    p_plant = p_nom if plant is None else _arm_params(plant)
    if reference is None:
        reference = paper_reference()
    if disturbance is None:
        dist = np.zeros((N, 2))
    else:
        dist = np.asarray(disturbance, dtype=float)
        if dist.shape != (N, 2):
            raise ValueError(f"disturbance must have shape ({N}, 2), got {dist.shape}")

    control = make_controller(
        controller,
        gains,
        reaching=reaching,
        switching=switching,
        phi=phi,
        arm=p_nom,
        torque_limit=torque_limit,
        reference=reference,
    )
    f = closed_loop_rhs(control, p_plant, reference)

    x = np.array([q0[0], q0[1], dq0[0], dq0[1], 0.0, 0.0], dtype=float)
    if record:
        t_rec = dt * np.arange(N + 1)
        x_rec = np.full((N + 1, 6), np.nan)
        tau_rec = np.full((N + 1, 2), np.nan)
        s_rec = np.full((N + 1, 2), np.nan)
        x_rec[0] = x
        tau_rec[0], s_rec[0] = control(0.0, x[0:2], x[2:4])

    diverged = False
    t_diverged = math.nan
    with np.errstate(all="ignore"):  # overflow during a divergence is detected below
        for k in range(N):
            x = rk4_step(f, k * dt, x, dt, dist[k])
            t_next = (k + 1) * dt
            if record:
                x_rec[k + 1] = x
                tau_rec[k + 1], s_rec[k + 1] = control(t_next, x[0:2], x[2:4])
            if not np.all(np.isfinite(x)) or np.max(np.abs(x[0:4])) > bound:
                diverged = True
                t_diverged = t_next
                break

    if diverged:
        J = math.inf
        ise = np.array([math.inf, math.inf])
    else:
        ise = x[4:6].copy()
        J = math.sqrt(ise[0]) + math.sqrt(ise[1])

    out = {
        "J": J,
        "ise": ise,
        "diverged": diverged,
        "t_diverged": t_diverged,
        "x_final": x.copy(),
        "t": None,
        "x": None,
        "z": None,
        "tau": None,
        "s": None,
    }
    if record:
        out.update(t=t_rec, x=x_rec[:, 0:4], z=x_rec[:, 4:6], tau=tau_rec, s=s_rec)
    return out


def main():
    """Print J for the paper's presets under the default scenario, and the wall time."""
    for name, (controller, gains) in PRESETS.items():
        t0 = time.perf_counter()
        r = simulate(controller, gains, record=False)
        wall = time.perf_counter() - t0
        extra = f"  diverged at t = {r['t_diverged']:.3f} s" if r["diverged"] else ""
        print(
            f"{name:10s} J = {r['J']:.6g}  ise = ({r['ise'][0]:.6g}, {r['ise'][1]:.6g})"
            f"  wall {wall:.2f} s{extra}"
        )


if __name__ == "__main__":
    main()
