"""The symbolic audit of a control law and the dynamics on the sliding surface.

- :func:`symbolic_audit` — with ``τ = τ_eq + τ_s`` on the nominal model, the closed-loop
  ``ṡ`` equals its intended form (``−K_s w(s) + K_v d`` for ``decoupled``), checked by
  CasADi evaluation at random points against an independent NumPy/SymPy evaluation, to
  :data:`SYMBOLIC_TOL`.
- :func:`sliding_dynamics` — the dynamics on ``s = 0`` per joint with python-control.

Both are parts of the audit (:mod:`armsmc.analysis.audit`) and usable on their own.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..control import laws
from ..control.registry import FAMILIES
from ..control.scenario import Gains
from ..errors import ParameterError
from ..params import ArmParams

#: Tolerance (relative to the cancellation scale) of the symbolic audit.
SYMBOLIC_TOL = 1e-9
#: Settling criterion of the sliding-phase table (python-control's default, 2 %).
SETTLE_FRACTION = 0.02


_SDOT_FORM = {
    "decoupled": "ṡ = −K_s w(s) + K_v d",
    "torque": "ṡ = −K_s K_v B⁻¹ w(s) + K_v d",
    "paper": "ṡ = +K_s K_v B⁻¹ sign(s) + K_v d",
}
_VDOT_FORM = {
    "decoupled": (
        "sᵀṡ = −K_s sᵀw(s) + sᵀK_v d: with d = 0 negative for every s ≠ 0 "
        "(sᵀsign(s) = ‖s‖₁, s_i·sat(s_i/φ) > 0, s_i·tanh(s_i/φ) > 0); with sign, sᵀṡ ≤ "
        "−(K_s − ‖K_v d‖∞)‖s‖₁ < 0 whenever K_s > ‖K_v d‖∞"
    ),
    "torque": (
        "sᵀṡ = −K_s sᵀK_v B⁻¹ w(s) + sᵀK_v d: not sign-definite — B⁻¹ is not diagonal, so "
        "the coupling term can outweigh the diagonal one; only the trajectory audit decides"
    ),
    "paper": (
        "sᵀṡ = +K_s sᵀK_v B⁻¹ sign(s) + sᵀK_v d: not sign-definite either (B⁻¹ is not "
        "diagonal), and positive wherever the diagonal of K_v B⁻¹ dominates: eq. 22 as "
        "printed pushes s away from 0 when e = q − q_d"
    ),
}

#: The distribution of the random points of the symbolic audit (written into reports).
RANDOM_POINTS = (
    "q ~ U(−π, π)², q̇ ~ U(−5, 5)² rad/s, t ~ U(0, 10) s, gains ~ U(default tuning bounds) "
    "per entry, φ ~ U(0.01, 1), d ~ N(0, 2²) per joint; nominal arm"
)


def _numeric_B(arm: ArmParams):
    """``(q1, …, qn) → B`` lambdified from the SymPy derivation (independent of the CasADi
    path); for a described arm, the Lagrangian-by-AD ``B`` (independent of its CRBA)."""
    import sympy as sp

    from ..models.arm import describe

    desc = describe(arm.model)
    if not desc.closed_form:
        # A described arm: B from its Lagrangian by AD, not from the CRBA the law uses.
        import numpy as np

        fB = desc.lagrangian_functions()[0]
        par = np.array(arm.as_vector(), float)
        zeros = np.zeros(arm.n)
        return lambda *q: np.array(fB(np.concatenate([np.asarray(q, float), zeros]), par))
    if arm.model == "paper":
        from ..models.paper import derive

        m = derive()
    else:
        from ..models.arm import load_arm

        m = load_arm(arm.model).model()
    Bn = m.B.subs({m.syms[k]: v for k, v in arm.as_dict().items()})
    return sp.lambdify([m.syms[f"q{i}"] for i in range(1, arm.n + 1)], Bn, "numpy")


def symbolic_audit(
    spec: laws.LawSpec,
    *,
    arm: ArmParams | None = None,
    n_points: int = 500,
    seed: int = 0,
    control=None,
) -> dict:
    """Check the control law of ``spec`` against its intended closed loop.

    With ``τ = τ_eq + τ_s`` (from ``control``, default :func:`armsmc.control.laws.control`, looked
    up
    at call time so a test may monkeypatch it or :func:`armsmc.control.laws.dphi_de`) on the nominal
    model, ``ṡ = ∂s/∂x · ẋ + ∂s/∂t`` is evaluated by CasADi at ``n_points`` random points and
    compared with the intended form computed independently in NumPy (``s`` from its
    definition, ``B`` from the SymPy derivation): the equivalent control alone must give
    ``ṡ = K_v d`` and the whole law ``ṡ`` of its reaching variant (``−K_s w(s) + K_v d`` for
    ``decoupled``). The error is relative to the cancellation scale
    ``1 + Σ_j |∂s_i/∂x_j ẋ_j| + |∂s_i/∂t|``; pass at :data:`SYMBOLIC_TOL`.

    For computed torque the check is ``ë = −k_p e − k_d ė + d``; PD has nothing to check.

    Returns
    -------
    dict
        ``applicable``, ``passed``, ``checks`` (name, form, max_rel_error, passed),
        ``sdot_form``, ``vdot_form``, ``sign_definite``, ``fraction_vdot_negative`` (of the
        random points, with ``d = 0``), ``n_points``, ``seed``, ``points``.

    Examples
    --------
    >>> r = symbolic_audit(laws.LawSpec("sliding", "decoupled", "sign"), n_points=50)
    >>> r["passed"], r["fraction_vdot_negative"]
    (True, 1.0)
    """
    if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 1:
        raise ParameterError(f"n_points must be an integer >= 1; got {n_points!r}")
    arm = arm or ArmParams(spec.arm)
    if arm.model != spec.arm:
        raise ParameterError(f"symbolic_audit: arm is {arm.model}, the law's is {spec.arm}")
    base = {
        "law": spec.law,
        "reaching": spec.reaching if spec.law == "sliding" else None,
        "switching": spec.switching if spec.law == "sliding" else None,
        "n_points": n_points,
        "seed": seed,
        "points": RANDOM_POINTS,
        "tolerance": SYMBOLIC_TOL,
    }
    if spec.law == "pd":
        return {
            **base,
            "applicable": False,
            "passed": None,
            "checks": [],
            "sdot_form": None,
            "vdot_form": None,
            "sign_definite": None,
            "fraction_vdot_negative": None,
            "note": "PD uses no model and no equivalent control: there is no closed-loop "
            "identity to check (its error obeys B ë = −k_p e − k_d ė − C q̇ − G − B q̈_d + B d).",
        }
    f = _symbolic_closed_loop(spec, arm, control or laws.control)
    X, T, P, A, CFG, D = _random_points(spec, arm, n_points, seed)
    out = [np.array(v, float) for v in f.map(n_points)(X, T, P, A, CFG, D)]
    if spec.law == "ct":
        return _ct_check(base, spec.layout, out, P, D)
    if spec.law == "stsmc":
        return _stsmc_checks(base, spec, out, X, P, D)
    return _sliding_checks(base, spec, arm, out, X, P, CFG[0], D)


def _symbolic_closed_loop(spec: laws.LawSpec, arm: ArmParams, control) -> ca.Function:
    """``(x, t, p, arm, cfg, d) →`` ``s``, ``ṡ`` of ``τ_eq`` alone and of the whole law (each
    with its cancellation scale), ``e``, ``ė``, ``ë`` and the scale of ``ë``, on the nominal
    model."""
    nj = spec.n
    ref = laws.reference(spec.reference)
    lay = spec.layout
    x = ca.SX.sym("x", 2 * nj + spec.law_object.states * nj)  # (q, q̇) and the law's states
    p = ca.SX.sym("p", spec.law_object.n_params(nj))
    a = ca.SX.sym("arm", len(arm.names()))
    cfg = ca.SX.sym("cfg", lay.n_cfg)
    d = ca.SX.sym("d", nj)
    out = control(spec, x[: 2 * nj], ref, p, a, cfg, x[2 * nj :], parts=True)
    s, tau_eq, tau_s = out.s, out.tau_eq, out.tau_s
    nom = laws.arm_sx(x[: 2 * nj], a, spec.arm)
    Js, st = ca.jacobian(s, x), ca.jacobian(s, ref.t)

    def closed(tau):
        ddq = laws.solve_spd(nom.B, tau - nom.Cq - nom.G) + d
        xdot = ca.vertcat(x[lay.dq], ddq, out.state_dot)
        sd = ca.mtimes(Js, xdot) + st
        scale = 1 + ca.mtimes(ca.fabs(Js), ca.fabs(xdot)) + ca.fabs(st)
        return ddq, sd, scale

    ddq_eq, sd_eq, sc_eq = closed(tau_eq)
    ddq, sd, sc = closed(tau_eq + tau_s)
    e = x[lay.q] - ref.qd
    de = x[lay.dq] - ref.dqd
    if spec.law_object.states == 0:
        x = x[: 2 * nj]
    return ca.Function(
        "symaudit",
        [x, ref.t, p, a, cfg, d],
        [s, sd_eq, sc_eq, sd, sc, e, de, ddq - ref.ddqd, 1 + ca.fabs(ddq) + ca.fabs(ref.ddqd)],
    )


def law_box(law: str, n: int) -> dict[str, tuple[float, float]]:
    """The default box of a law's vector: that of the family whose gains are the law's own
    vector (NSMC for the sliding law)."""
    for f in FAMILIES.values():
        if f.law.name == law and f.gain_names(n) == f.law_names(n):
            return {k: f.param(k).box for k in f.gain_names(n)}
    raise ParameterError(f"no family runs the law {law!r} with its own vector")


def _random_points(spec: laws.LawSpec, arm: ArmParams, N: int, seed: int) -> tuple:
    """``X, T, P, A, CFG, D`` at ``N`` points drawn as :data:`RANDOM_POINTS` says."""
    nj = spec.n
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.uniform(-math.pi, math.pi, (nj, N)), rng.uniform(-5, 5, (nj, N)),
                   rng.uniform(-5, 5, (spec.law_object.states * nj, N))])  # fmt: skip
    T = rng.uniform(0, 10, (1, N))
    box = law_box(spec.law, nj)
    P = np.vstack([rng.uniform(*box[k], N) for k in spec.law_object.param_names(nj)])
    A = np.tile(np.array(arm.as_vector(), float)[:, None], (1, N))
    phi = rng.uniform(0.01, 1.0, N)
    CFG = np.vstack([phi, *(np.full(N, math.inf) for _ in range(nj))])
    D = rng.normal(0.0, 2.0, (nj, N))
    return X, T, P, A, CFG, D


def _ct_check(base: dict, lay: laws.Layout, out: list, P: np.ndarray, D: np.ndarray) -> dict:
    """Computed torque: ``ë = −k_p e − k_d ė + d`` at the random points."""
    _, _, _, _, _, e_n, de_n, eddot, sc_e = out
    kp, kd = P[lay.kp], P[lay.kd]
    intended = -kp * e_n - kd * de_n + D
    err = float(np.max(np.abs(eddot - intended) / sc_e))
    check = {
        "name": "closed loop",
        "form": "ë = −k_p e − k_d ė + d",
        "max_rel_error": err,
        "passed": err <= SYMBOLIC_TOL,
    }
    return {
        **base,
        "applicable": True,
        "passed": check["passed"],
        "checks": [check],
        "sdot_form": "ë = −k_p e − k_d ė + d (exact on the nominal model)",
        "vdot_form": None,
        "sign_definite": None,
        "fraction_vdot_negative": None,
        "note": "computed torque has no sliding surface; the check is its error dynamics.",
    }


def _stsmc_checks(base: dict, spec: laws.LawSpec, out: list, X: np.ndarray, P: np.ndarray,
                  D: np.ndarray) -> dict:  # fmt: skip
    """Super-twisting: ``s``, and ``ṡ`` of ``τ_eq`` alone (``K_v d``) and of the whole law
    (``−k1 |s|^½ sign(s) + v + K_v d``), against NumPy."""
    s_c, sd_eq_c, sc_eq_c, sd_c, sc_c, e_n, de_n, _, _ = out
    nj = spec.n
    g = dict(zip(spec.law_object.param_names(nj), P, strict=True))
    kp = np.array([g[f"kp{i}"] for i in range(1, nj + 1)])
    kd = np.array([g[f"kd{i}"] for i in range(1, nj + 1)])
    s_n = kp * e_n + kd * de_n + g["gamma"] * np.sign(e_n) * np.abs(e_n) ** g["mu"]
    v = X[2 * nj :]
    reach = -g["k1"] * np.sqrt(np.abs(s_n)) * np.sign(s_n) + v
    Kvd = kd * D
    checks = [
        {"name": "surface", "form": "s = K_p e + K_d ė + γ sig(e)^μ",
         "max_rel_error": float(np.max(np.abs(s_c - s_n) / (1 + np.abs(s_n))))},
        {"name": "equivalent control alone", "form": "ṡ = K_v d",
         "max_rel_error": float(np.max(np.abs(sd_eq_c - Kvd) / sc_eq_c))},
        {"name": "closed loop", "form": "ṡ = −k1 |s|^½ sign(s) + v + K_v d",
         "max_rel_error": float(np.max(np.abs(sd_c - (reach + Kvd)) / sc_c))},
    ]  # fmt: skip
    for c in checks:
        c["passed"] = c["max_rel_error"] <= SYMBOLIC_TOL
    return {
        **base,
        "applicable": True,
        "passed": all(c["passed"] for c in checks),
        "checks": checks,
        "sdot_form": "ṡ = −k1 |s|^½ sign(s) + v + K_v d, v̇ = −k2 sign(s) (the super-twisting "
        "algorithm)",
        "vdot_form": "V = ζᵀPζ, ζ = (|s|^½ sign(s), v): V̇ = −|s|^(−½) ζᵀQζ + (terms in K_v d)",
        "sign_definite": True,
        "fraction_vdot_negative": None,
        "note": "",
    }


def _sliding_checks(base: dict, spec: laws.LawSpec, arm: ArmParams, out: list, X: np.ndarray,
                    P: np.ndarray, phi: np.ndarray, D: np.ndarray) -> dict:  # fmt: skip
    """A sliding law: ``s``, ``ṡ`` of ``τ_eq`` alone and of the whole law against their
    intended forms, computed independently in NumPy (``B`` from the SymPy derivation)."""
    s_c, sd_eq_c, sc_eq_c, sd_c, sc_c, e_n, de_n, _, _ = out
    nj, N, lay = spec.n, X.shape[1], spec.layout
    kp, kd = P[lay.kp], P[lay.kd]
    Ks, gam, mu = P[lay.Ks], P[lay.gamma], P[lay.mu]
    Kvd = kd * D
    # independent NumPy side
    s_n = kp * e_n + kd * de_n + gam * np.sign(e_n) * np.abs(e_n) ** mu
    fB = _numeric_B(arm)
    Binv = np.array([np.linalg.inv(np.array(fB(*X[:nj, k]), float)) for k in range(N)])
    if spec.reaching == "paper":
        w = np.sign(s_n)
    elif spec.switching == "sign":
        w = np.sign(s_n)
    elif spec.switching == "sat":
        w = np.clip(s_n / phi, -1.0, 1.0)
    else:
        w = np.tanh(s_n / phi)
    Binv_w = np.einsum("kij,jk->ik", Binv, w)
    reach = {
        "decoupled": -Ks * w,
        "torque": -Ks * kd * Binv_w,
        "paper": Ks * kd * Binv_w,
    }[spec.reaching]
    checks = []
    err_s = float(np.max(np.abs(s_c - s_n) / (1 + np.abs(s_n))))
    checks.append(
        {"name": "surface", "form": "s = K_p e + K_d ė + γ sig(e)^μ", "max_rel_error": err_s}
    )
    err_eq = float(np.max(np.abs(sd_eq_c - Kvd) / sc_eq_c))
    checks.append(
        {"name": "equivalent control alone", "form": "ṡ = K_v d", "max_rel_error": err_eq}
    )
    err = float(np.max(np.abs(sd_c - (reach + Kvd)) / sc_c))
    checks.append(
        {"name": "closed loop τ_eq + τ_s", "form": _SDOT_FORM[spec.reaching], "max_rel_error": err}
    )
    for c in checks:
        c["passed"] = c["max_rel_error"] <= SYMBOLIC_TOL
    vdot0 = np.sum(s_n * reach, axis=0)
    return {
        **base,
        "applicable": True,
        "passed": all(c["passed"] for c in checks),
        "checks": checks,
        "sdot_form": _SDOT_FORM[spec.reaching],
        "vdot_form": _VDOT_FORM[spec.reaching],
        "sign_definite": spec.reaching == "decoupled",
        "fraction_vdot_negative": float(np.mean(vdot0 < 0)),
        "note": "",
    }


# =========================================================================== sliding phase


def _settle_time(kp: float, kd: float, gamma: float, mu: float, e0: float, frac: float) -> float:
    """Time for ``k_d ė + k_p e + γ sig(e)^μ = 0`` to take ``|e|`` from ``e0`` to
    ``frac·e0``: the scalar ODE is separable, ``t = ∫ k_d d(ln e) / (k_p + γ e^(μ−1))``,
    integrated with :func:`scipy.integrate.quad`."""
    from scipy.integrate import quad

    if e0 <= 0:
        return 0.0

    def integrand(u: float) -> float:
        x = (mu - 1.0) * u
        return kd / (kp + gamma * (math.exp(x) if x < 709.0 else math.inf))

    val, _ = quad(integrand, math.log(frac * e0), math.log(e0), epsabs=0.0, epsrel=1e-10)
    return float(val)


def sliding_dynamics(gains: Gains, e0) -> dict:
    """Per-joint dynamics on ``s = 0`` with python-control.

    Each joint obeys ``k_d ė + k_p e + γ sig(e)^μ = 0``. For ``μ = 1`` (or ``γ = 0``) it is
    linear with the pole ``−(k_p + γ)/k_d``; for ``μ > 1`` the ``γ`` term vanishes to first
    order at ``e = 0`` and the linearisation has the pole ``−k_p/k_d``, valid only for small
    ``|e|`` — so the large-error behaviour is reported too: the local rate
    ``(k_p + γ μ |e|^(μ−1))/k_d`` at ``|e| = |e(0)|`` and the time from ``|e(0)|`` to
    ``2 % |e(0)|`` of the nonlinear scalar ODE. The (linearised) first-order system is
    ``control.tf([a], [1, a])``; its pole from ``control.poles`` and its 2 % settling time
    from ``control.step_info`` (for a linear first-order system the step response and the
    decay from an initial error settle at the same time).

    Computed torque: the exact (nominal) error dynamics ``ë + k_d ė + k_p e = 0`` as
    ``control.ss``. PD: not applicable.

    Parameters
    ----------
    gains : Gains
    e0 : array_like (2,)
        The error at which the large-error figures are taken (``e(0)``).

    Returns
    -------
    dict
        ``applicable``, ``kind`` and ``joints`` (one dict per joint).

    Examples
    --------
    >>> r = sliding_dynamics(PRESETS["pdsmc"], [1.0, 1.0])
    >>> round(r["joints"][0]["pole"], 4)
    -6.6667
    """
    e0 = np.abs(np.asarray(e0, float))
    c = gains.controller
    if c == "pd":
        return {
            "applicable": False,
            "kind": None,
            "joints": [],
            "note": "PD has no sliding surface and its error dynamics B(q) ë + … depend on "
            "the state: there is no fixed linear model to analyse.",
        }
    joints = []
    Ke, Kv, g, mu = gains.family.surface_gains(gains)
    for j in range(gains.n):
        kp, kd = float(Ke[j]), float(Kv[j])
        if c == "ctlqr":
            joints.append(_ct_joint(j, kp, kd))
        else:
            joints.append(_sliding_joint(j, kp, kd, g, mu, float(e0[j])))
    kind = "error dynamics (computed torque)" if c == "ctlqr" else "sliding phase"
    return {"applicable": True, "kind": kind, "joints": joints, "note": ""}


def _ct_joint(j: int, kp: float, kd: float) -> dict:
    """Joint ``j`` (0-based) of computed torque: ``ë + k_d ė + k_p e = 0`` as ``control.ss``."""
    import control

    A = np.array([[0.0, 1.0], [-kp, -kd]])
    sys = control.ss(A, [[0.0], [kp]], [[1.0, 0.0]], [[0.0]])
    poles = np.sort_complex(control.poles(sys))
    info = control.step_info(sys, SettlingTimeThreshold=SETTLE_FRACTION)
    wn = math.sqrt(kp)
    return {
        "joint": j + 1,
        "equation": f"ë + {kd:.6g} ė + {kp:.6g} e = 0",
        "poles": [[float(z.real), float(z.imag)] for z in poles],
        "natural_frequency": wn,
        "damping": kd / (2 * wn),
        "time_constant": 1.0 / float(np.min(np.abs(poles.real))),
        "settling_time": float(info["SettlingTime"]),
        "overshoot_percent": float(info["Overshoot"]),
    }


def _sliding_joint(j: int, kp: float, kd: float, g: float, mu: float, ej: float) -> dict:
    """Joint ``j`` (0-based) on ``s = 0``: ``k_d ė + k_p e + γ sig(e)^μ = 0`` (see
    :func:`sliding_dynamics`); ``ej = |e_j(0)|``."""
    import control

    linear = mu == 1.0 or g == 0.0
    with np.errstate(all="ignore"):  # extreme gains: a or the rate may overflow to inf
        a = float(np.float64(kp + g) / kd if linear else np.float64(kp) / kd)
        rate = (
            np.float64(kp + g * mu * np.float64(ej) ** (mu - 1.0)) / kd
            if ej > 0 or mu == 1.0
            else np.float64(kp) / kd
        )
    if 1e-6 < a < 1e12:  # python-control's step_info is numerical: keep it in range
        sys = control.tf([a], [1.0, a])
        pole = float(np.real(control.poles(sys))[0])
        info = control.step_info(sys, SettlingTimeThreshold=SETTLE_FRACTION)
    else:  # python-control cannot take it; the first-order system's exact figures
        pole = -a
        info = {"SettlingTime": math.log(1.0 / SETTLE_FRACTION) / a if a else math.inf}
    return {
        "joint": j + 1,
        "equation": f"{kd:.6g} ė + {kp:.6g} e + {g:.6g} sig(e)^{mu:.6g} = 0",
        "kind": "linear" if linear else "linearised at e = 0",
        "pole": pole,
        "time_constant": -1.0 / pole if pole else math.inf,
        "settling_time": float(info["SettlingTime"]),
        "e0": ej,
        "rate_at_e0": float(rate),
        "time_to_2pct_from_e0": _settle_time(kp, kd, g, mu, ej, SETTLE_FRACTION),
        "linear_time_to_2pct": math.log(1.0 / SETTLE_FRACTION) / a if a else math.inf,
    }
