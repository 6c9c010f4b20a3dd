"""Lyapunov reaching-condition audit and stability reports (``armsmc audit``).

Stage 5 of the pipeline. Four parts, each usable on its own:

- :func:`audit_trajectory` — along a simulated trajectory (:class:`~armsmc.sim.simulate.SimResult`),
  the exact ``s`` and ``ṡ = ∂s/∂x · ẋ + ∂s/∂t`` (CasADi derivatives of the closed loop of
  :func:`armsmc.control.laws.closed_loop`, ``ẋ`` its actual right-hand side with the plant, the
  torque
  limit and the disturbance held over the step; never finite differences), ``V = ½ sᵀs`` and
  ``V̇ = sᵀṡ``; samples classified as on the surface (``‖s‖∞ ≤ band``) or off it; the
  fraction of off-surface samples with ``V̇ < 0``, the worst ``V̇``, the η-reachability
  margins, the reaching time against its bound, band exits, every violation as a time
  interval with its cause, and a verdict.
- :func:`symbolic_audit` — with ``τ = τ_eq + τ_s`` on the nominal model, the closed-loop ``ṡ``
  equals its intended form (``−K_s w(s) + K_v d`` for ``decoupled``), checked by CasADi
  evaluation at random points against an independent NumPy/SymPy evaluation, to 1e-9.
- :func:`sliding_dynamics` — the dynamics on ``s = 0`` per joint with python-control.
- :class:`AuditReport` — the audit as an object and its JSON document; :func:`table1_reports`
  and :func:`symbolic_table` run the committed set. Its Markdown pages and figures are
  rendered by :mod:`armsmc.reports.audit` (which also regenerates and checks the committed
  ``reports/audit/``); the ``armsmc audit`` command is :mod:`armsmc.cli.audit`.

Definitions (also written into every report):

- **Band.** ``sat``/``tanh``: the boundary layer ``φ``. ``sign``:
  ``band = 2 · dt · max_k ‖K_v B_p(q_k)⁻¹ τ_s(x_k)‖∞``, twice the largest change of ``s``
  that the switching term can make in one step (``K_v B_p⁻¹ τ_s`` is the switching term's
  share of ``ṡ``). For ``decoupled`` reaching on the nominal plant that share is
  ``−K_s sign(s)``, so ``band = 2 K_s dt``: after ``s_i`` crosses zero within a step the
  next sample lies within ``K_s dt`` of it; the factor 2 leaves room for what the switching
  term does not cover (the disturbance ``K_v d``, model mismatch, RK4's stage mixing).
  ``--band`` overrides it. PD and computed torque have no switching term: band 0 unless
  given.
- **Norms.** On the surface means ``‖s‖∞ ≤ band``. The η-reachability margin is
  ``η = min −V̇/‖s‖₂`` over off-surface samples (Euclidean norm: ``d‖s‖₂/dt = V̇/‖s‖₂``, so
  ``‖s‖₂`` reaches 0 within ``‖s(0)‖₂/η``); the componentwise margin is
  ``η_c = min −sign(s_i) ṡ_i`` over off-band components, for which every ``|s_i|`` reaches 0
  within ``|s_i(0)|/η_c``, hence the bound ``‖s(0)‖∞/η_c`` (for ``decoupled``, ``η_c = K_s``).
  Both bounds extrapolate the margin measured on ``[0, T]``.
- **Violation.** An off-surface sample with ``V̇ ≥ 0``; consecutive ones form one interval.
  Its cause is ``disturbance`` when ``V̇`` at the same state with ``d = 0`` is negative at
  every sample of the interval, ``law`` when it is ``≥ 0`` at every sample (the law itself,
  or model mismatch or the torque limit), ``mixed`` otherwise. Each interval also says at how
  many samples ``K_s > ‖K_v d‖∞`` held (the condition that makes ``decoupled`` + ``sign``
  reach despite ``d``).
- **Verdict.** ``fail`` if the trajectory diverged, if any violation occurred, or if it
  left the band after first reaching it; ``not applicable`` for PD and computed torque
  (no sliding surface: their ``s = K_p e + K_d ė`` is audited for information only);
  ``pass`` otherwise — including when the surface is not reached within ``T`` (the report
  says so and gives the bound).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..control import laws
from ..errors import ParameterError
from ..io import jsonable as _jsonable
from ..params import (
    PAPER,
    PRESETS,
    SLIDING,
    ArmParams,
    Gains,
    Scenario,
    default_bounds,
    gain_names,
    lqr_gains,
)
from ..sim.simulate import SimResult, simulate

#: Version of the JSON schema written by :meth:`AuditReport.to_dict`.
SCHEMA = 1
#: The sign band is this many times the switching term's largest one-step change of ``s``.
BAND_FACTOR = 2.0
#: Tolerance (relative to the cancellation scale) of the symbolic audit.
SYMBOLIC_TOL = 1e-9
#: Settling criterion of the sliding-phase table (python-control's default, 2 %).
SETTLE_FRACTION = 0.02
#: Verdicts.
PASS, FAIL, NOT_APPLICABLE = "pass", "fail", "not applicable"

#: The committed reports: Table 1's presets (and the baselines) under the paper scenario,
#: plus NSMC-EGWO under the two other reaching laws. ``(preset, reaching)``.
TABLE1: tuple[tuple[str, str], ...] = (
    ("pd", "decoupled"),
    ("ctlqr", "decoupled"),
    ("smc", "decoupled"),
    ("pdsmc", "decoupled"),
    ("nsmc", "decoupled"),
    ("nsmc-gwo", "decoupled"),
    ("nsmc-egwo", "decoupled"),
    ("nsmc-egwo", "torque"),
    ("nsmc-egwo", "paper"),
)

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


# =========================================================================== helpers


def fmt(x: object, digits: int = 4) -> str:
    """The audit's number spelling (its reasons, notes and Markdown pages):
    :func:`armsmc.reports.format.num` with an ASCII minus before ∞, and the JSON string
    ``"inf"`` read as ∞."""
    from ..reports.format import num

    return num("∞" if isinstance(x, str) and x == "inf" else x, digits, neg_inf="-∞")


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(first, last), ...]`` sample indices of the runs of True in ``mask``."""
    m = np.asarray(mask, bool)
    if not m.any():
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def preset_name(gains: Gains) -> str | None:
    """The preset whose gains equal ``gains`` (``None`` if there is none)."""
    for name, g in PRESETS.items():
        if g == gains:
            return name
    if gains.controller == "ctlqr" and gains == lqr_gains():
        return "ctlqr"
    return None


def _scenario_key(scn: Scenario) -> dict:
    """The scenario without the fields the report name already carries."""
    d = scn.to_dict()
    for k in ("name", "controller", "gains", "reaching", "switching"):
        d.pop(k, None)
    if scn.switching == "sign":
        d.pop("phi", None)  # φ does not enter the sign law
    return d


def default_name(scn: Scenario, gains: Gains) -> str:
    """Report name: preset (or controller) + reaching + switching for the sliding family.

    When the scenario differs from the paper's (other than reaching and switching) or the
    gains are not a preset, an 8-digit hash of both is appended, so a custom run never
    overwrites a committed report.
    """
    label = preset_name(gains)
    parts = [label or gains.controller]
    if gains.controller in SLIDING:
        parts += [scn.reaching, scn.switching]
    if label is None or _scenario_key(scn) != _scenario_key(PAPER.replace(switching=scn.switching)):
        blob = json.dumps([_scenario_key(scn), gains.as_dict()], sort_keys=True)
        parts.append(hashlib.sha256(blob.encode()).hexdigest()[:8])
    return "-".join(parts)


def check_name(name: str) -> str:
    """Validate a report name (a file stem: letters, digits, ``.``, ``_``, ``-``)."""
    if not isinstance(name, str) or not _NAME_RE.match(name) or name.endswith("."):
        raise ParameterError(
            f"--name must be a file stem of letters, digits, '.', '_' or '-' "
            f"(at most 100, starting with a letter or digit); got {name!r}"
        )
    return name


def initial_error(scn: Scenario) -> np.ndarray:
    """``e(0) = q(0) − q_d(0)``."""
    ref = laws.reference(tuple(scn.reference))
    qd0 = np.array(ca.Function("qd", [ref.t], [ref.qd])(0.0), float).ravel()
    return np.array(scn.q0, float) - qd0


# =========================================================================== ṡ along a run


def sdot_function(spec: laws.LawSpec) -> ca.Function:
    """``(x, t, p, arm, plant, cfg, d) → (s, ṡ, ṡ_switch)`` of the closed loop of ``spec``.

    ``ṡ = ∂s/∂x · ẋ + ∂s/∂t`` with ``ẋ`` the closed loop's right-hand side (the plant, the
    torque limit and the disturbance ``d`` included), written out by the chain rule as
    ``ṡ = K_e ė + K_v ë + φ'(e) ė`` with ``ė, ë`` from ``ẋ`` and the reference's symbolic
    derivatives, and the analytic ``φ'(e) = γ μ |e|^(μ−1)`` (``|0|^0 = 1``). Automatic
    differentiation of ``γ sig(e)^μ`` itself is not used: at ``e = 0`` it gives 0 instead of
    γ for μ = 1 (through ``sign``) or NaN (through ``e |e|^(μ−1)``); away from ``e = 0`` the
    two agree, which the tests check.
    ``ṡ_switch = K_v B_p⁻¹ τ_s`` is the switching term's share of ``ṡ`` (used for the band;
    zero for PD and computed torque).

    Examples
    --------
    >>> f = sdot_function(laws.LawSpec("sliding", "decoupled", "tanh"))
    >>> f.name_in()
    ['x', 't', 'p', 'arm', 'plant', 'cfg', 'd']
    """
    cl = laws.closed_loop(spec)
    lay = spec.layout
    de_dt = cl.xdot[lay.q] - cl.ref.dqd
    dde = cl.xdot[lay.dq] - cl.ref.ddqd
    Ke_, Kv_, _, _, _ = laws.unpack_gains(cl.p)
    sdot = Ke_ * de_dt + Kv_ * dde
    if spec.law == "sliding":
        sdot = sdot + laws.dphi_de(cl.e, cl.p) * de_dt
    _, _, _, tau_s = laws.control(spec, cl.x, cl.ref, cl.p, cl.arm, cl.cfg, parts=True)
    sw = Kv_ * laws.solve_spd(laws.arm_sx(cl.x, cl.plant, spec.arm).B, tau_s)
    return ca.Function(
        "armsmc_sdot",
        [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d],
        [cl.s, sdot, sw],
        ["x", "t", "p", "arm", "plant", "cfg", "d"],
        ["s", "sdot", "sdot_switch"],
    )


@dataclass
class Signals:
    """Per-sample signals of an audited trajectory (the audited samples only).

    Attributes
    ----------
    t : ndarray (m,)
    e, de, s, sdot, sdot_switch : ndarray (m, 2)
    V, Vdot, Vdot_nominal : ndarray (m,)
        ``½ sᵀs``, ``sᵀṡ`` and ``sᵀṡ`` at the same state with ``d = 0``.
    Kvd_inf : ndarray (m,)
        ``‖K_v d‖∞`` with the disturbance held over the step that starts at the sample.
    on, violation, band_exit : ndarray (m,) of bool
    """

    t: np.ndarray
    e: np.ndarray
    de: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    sdot_switch: np.ndarray
    V: np.ndarray
    Vdot: np.ndarray
    Vdot_nominal: np.ndarray
    Kvd_inf: np.ndarray
    on: np.ndarray
    violation: np.ndarray
    band_exit: np.ndarray


def trajectory_signals(res: SimResult, n: int | None = None) -> dict[str, np.ndarray]:
    """Exact ``s``, ``ṡ`` (with and without ``d``) and ``ṡ_switch`` at the first ``n``
    samples of ``res`` (default: every sample with a finite state).

    The disturbance at sample ``k`` is ``res.disturbance[k]`` (held over step ``k``); the
    last sample reuses the last step's.
    """
    scn, gains = res.scenario, res.gains
    finite = np.all(np.isfinite(res.x), axis=1)
    if n is None:
        n = int(np.argmin(finite)) if not finite.all() else len(finite)
    spec = laws.LawSpec.for_scenario(scn, gains.controller)
    f = sdot_function(spec)
    if res.disturbance is None:
        d = np.zeros((len(res.t), scn.n))
    else:
        d = np.vstack([res.disturbance, res.disturbance[-1:]])
    lim = scn.torque_limit or (math.inf,) * scn.n
    cfg = np.array([scn.phi, *lim], float)
    args = (
        np.array(gains.as_vector(), float),
        np.array(scn.arm.as_vector(), float),
        np.array(scn.plant_params.as_vector(), float),
        cfg,
    )
    out = {"t": res.t[:n], "d": d[:n], "e": res.e[:n], "de": res.de[:n]}
    if n == 0:
        z = np.zeros((0, scn.n))
        out.update(s=z, sdot=z, sdot_switch=z, sdot_nominal=z)
        return out
    F = f.map(n)
    X, T = res.x[:n].T, res.t[None, :n]
    s, sdot, sw = (np.array(v, float).T for v in F(X, T, *args, d[:n].T))
    _, sdot0, _ = (np.array(v, float).T for v in F(X, T, *args, np.zeros((scn.n, n))))
    out.update(s=s, sdot=sdot, sdot_switch=sw, sdot_nominal=sdot0)
    return out


# =========================================================================== symbolic audit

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
    path)."""
    import sympy as sp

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
    return _sliding_checks(base, spec, arm, out, X, P, CFG[0], D)


def _symbolic_closed_loop(spec: laws.LawSpec, arm: ArmParams, control) -> ca.Function:
    """``(x, t, p, arm, cfg, d) →`` ``s``, ``ṡ`` of ``τ_eq`` alone and of the whole law (each
    with its cancellation scale), ``e``, ``ė``, ``ë`` and the scale of ``ë``, on the nominal
    model."""
    nj = spec.n
    ref = laws.reference(spec.reference)
    lay = spec.layout
    x = ca.SX.sym("x", 2 * nj)
    p = ca.SX.sym("p", lay.n_p)
    a = ca.SX.sym("arm", len(arm.names()))
    cfg = ca.SX.sym("cfg", lay.n_cfg)
    d = ca.SX.sym("d", nj)
    _, s, tau_eq, tau_s = control(spec, x, ref, p, a, cfg, parts=True)
    nom = laws.arm_sx(x, a, spec.arm)
    Js, st = ca.jacobian(s, x), ca.jacobian(s, ref.t)

    def closed(tau):
        ddq = laws.solve_spd(nom.B, tau - nom.Cq - nom.G) + d
        xdot = ca.vertcat(x[lay.dq], ddq)
        sd = ca.mtimes(Js, xdot) + st
        scale = 1 + ca.mtimes(ca.fabs(Js), ca.fabs(xdot)) + ca.fabs(st)
        return ddq, sd, scale

    ddq_eq, sd_eq, sc_eq = closed(tau_eq)
    ddq, sd, sc = closed(tau_eq + tau_s)
    e = x[lay.q] - ref.qd
    de = x[lay.dq] - ref.dqd
    return ca.Function(
        "symaudit",
        [x, ref.t, p, a, cfg, d],
        [s, sd_eq, sc_eq, sd, sc, e, de, ddq - ref.ddqd, 1 + ca.fabs(ddq) + ca.fabs(ref.ddqd)],
    )


def _random_points(spec: laws.LawSpec, arm: ArmParams, N: int, seed: int) -> tuple:
    """``X, T, P, A, CFG, D`` at ``N`` points drawn as :data:`RANDOM_POINTS` says."""
    nj = spec.n
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.uniform(-math.pi, math.pi, (nj, N)), rng.uniform(-5, 5, (nj, N))])
    T = rng.uniform(0, 10, (1, N))
    box = default_bounds(nj)
    P = np.vstack([rng.uniform(*box[k], N) for k in gain_names(nj)])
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
    for j in range(gains.n):
        kp = float(getattr(gains, f"kp{j + 1}"))
        kd = float(getattr(gains, f"kd{j + 1}"))
        if c == "ctlqr":
            joints.append(_ct_joint(j, kp, kd))
        else:
            g, mu = float(gains.gamma), float(gains.mu)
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


# =========================================================================== the audit


@dataclass
class AuditReport:
    """The audit of one trajectory: figures, intervals, symbolic audit, sliding phase.

    Attributes
    ----------
    name : str
        Report name (file stem).
    verdict : str
        ``pass``, ``fail`` or ``not applicable``.
    reasons : list of str
        Why, in sentences.
    figures : dict
        The headline figures (see :meth:`to_dict`).
    violations, band_exits : list of dict
        Every interval (``t_start``, ``t_end``, ``n_samples``, …).
    symbolic : dict
        :func:`symbolic_audit` of the law.
    sliding : dict
        :func:`sliding_dynamics` of the gains at ``e(0)``.
    sim : SimResult
    signals : Signals
    elapsed : float
        Seconds spent (not compared by ``--check``).
    """

    name: str
    verdict: str
    reasons: list[str]
    figures: dict
    violations: list[dict]
    band_exits: list[dict]
    symbolic: dict
    sliding: dict
    sim: SimResult = field(repr=False)
    signals: Signals = field(repr=False)
    elapsed: float = 0.0

    # ----------------------------------------------------------------- properties
    @property
    def passed(self) -> bool:
        return self.verdict == PASS

    @property
    def spec(self) -> laws.LawSpec:
        return laws.LawSpec.for_scenario(self.sim.scenario, self.sim.gains.controller)

    def to_dict(self) -> dict:
        """The JSON document (``run`` holds machine-dependent values, ignored by checks)."""
        scn, g = self.sim.scenario, self.sim.gains
        return _jsonable(
            {
                "schema": SCHEMA,
                "name": self.name,
                "verdict": self.verdict,
                "reasons": self.reasons,
                "controller": g.controller,
                "preset": preset_name(g),
                "law": {
                    "law": self.spec.law,
                    "reaching": scn.reaching if g.controller in SLIDING else None,
                    "switching": scn.switching if g.controller in SLIDING else None,
                },
                "figures": self.figures,
                "violations": self.violations,
                "band_exits": self.band_exits,
                "symbolic": self.symbolic,
                "sliding_phase": self.sliding,
                "assumptions": self.assumptions(),
                "run": {
                    "backend": self.sim.backend,
                    "elapsed_s": self.elapsed,
                    "armsmc": __version__,
                },
            }
        )

    def assumptions(self) -> dict:
        scn, g = self.sim.scenario, self.sim.gains
        return {
            "scenario": scn.name,
            "scenario_digest": scn.digest(),
            "arm": scn.arm.as_dict(),
            "arm_note": "the paper gives no arm parameters: these are assumed",
            "plant": scn.plant_params.as_dict(),
            "model_mismatch": scn.plant is not None and scn.plant != scn.arm,
            "reference": list(scn.reference),
            "q0": list(scn.q0),
            "dq0": list(scn.dq0),
            "horizon": scn.horizon,
            "dt": scn.dt,
            "integrator": "fixed-step RK4 (compiled CasADi rollout)",
            "noise_std": scn.noise_std,
            "seed": scn.seed,
            "torque_limit": list(scn.torque_limit) if scn.torque_limit else None,
            "phi": scn.phi,
            "gains": g.as_dict(),
            "sdot": "exact: ∂s/∂x·ẋ + ∂s/∂t by CasADi, ẋ the closed loop's with the plant, "
            "the torque limit and the step's held disturbance",
            "band_rule": self.figures["band_rule"],
            "norms": "on the surface: ‖s‖∞ ≤ band; η = min −V̇/‖s‖₂ (Euclidean); "
            "η_c = min −sign(s_i)ṡ_i over off-band components",
        }

    # ----------------------------------------------------------------- output
    # rendered by armsmc.reports.audit (imported here, when called: analysis sits below it)
    def write(self, out_dir: str | Path = "runs/audit", *, plots: bool = True) -> list[Path]:
        """Write ``<name>.md``, ``<name>.json`` and the PNGs into ``out_dir`` (atomically);
        see :func:`armsmc.reports.audit.write_report`."""
        from ..reports.audit import write_report

        return write_report(self, out_dir, plots=plots)

    def plot(self, out_dir: str | Path) -> list[Path]:
        """``<name>-lyapunov.png`` and ``<name>-phase.png``; see
        :func:`armsmc.reports.audit.plot_report`."""
        from ..reports.audit import plot_report

        return plot_report(self, out_dir)

    def to_markdown(self) -> str:
        """The Markdown report; see :func:`armsmc.reports.audit.report_markdown`."""
        from ..reports.audit import report_markdown

        return report_markdown(self)

    def summary(self) -> dict:
        """One row of the index."""
        f = self.figures
        return _jsonable(
            {
                "name": self.name,
                "controller": self.sim.gains.controller,
                "preset": preset_name(self.sim.gains),
                "reaching": self.to_dict()["law"]["reaching"],
                "switching": self.to_dict()["law"]["switching"],
                "verdict": self.verdict,
                "verdict_line": verdict_line(self),
                "fraction_vdot_negative": f["fraction_vdot_negative"],
                "worst_vdot": f["worst_vdot"],
                "eta": f["eta"],
                "t_reach": f["t_reach"],
                "t_reach_bound_inf": f["t_reach_bound_inf"],
                "n_violations": f["n_violations"],
                "diverged": f["diverged"],
                "J": f["J"],
            }
        )


def summary(rep: AuditReport) -> dict:
    """The headline row of ``rep`` (:meth:`AuditReport.summary`): name, controller, law,
    verdict (with ``verdict_line``, see :func:`verdict_line`) and the key figures."""
    return rep.summary()


def verdict_note(rep: AuditReport) -> str:
    """What a bare ``pass`` does not say, or "": a pass whose surface is not reached within
    the horizon (the reaching condition held, but the arm never slid)."""
    f = rep.figures
    if rep.verdict != PASS or f.get("reached", True) or f.get("diverged"):
        return ""
    b = f.get("t_reach_bound_inf")
    est = (
        f"estimated reaching time {b:.3g} s (‖s(0)‖∞/η_c)"
        if b
        else "no reaching-time estimate (η_c ≤ 0)"
    )
    return f"surface not reached within T = {fmt(f['horizon'])} s; {est}"


def verdict_line(rep: AuditReport, *, upper: bool = False) -> str:
    """The verdict with its note, e.g. ``pass — surface not reached within T = 10 s;
    estimated reaching time 730 s (‖s(0)‖∞/η_c)``."""
    v = rep.verdict.upper() if upper else rep.verdict
    note = verdict_note(rep)
    return f"{v} — {note}" if note else v


def _interval_rows(
    idx: list[tuple[int, int]], sig: dict, Ks: float | None, kind: str
) -> list[dict]:
    rows = []
    t, Vdot, V0, Kvd, s = sig["t"], sig["Vdot"], sig["Vdot_nominal"], sig["Kvd_inf"], sig["s"]
    for i0, i1 in idx:
        sl = slice(i0, i1 + 1)
        n = i1 - i0 + 1
        neg0 = V0[sl] < 0
        cause = "disturbance" if neg0.all() else ("law" if not neg0.any() else "mixed")
        row = {
            "t_start": float(t[i0]),
            "t_end": float(t[i1]),
            "n_samples": n,
            "worst_vdot": float(np.max(Vdot[sl])),
            "max_s_inf": float(np.max(np.abs(s[sl]))),
            "max_Kvd_inf": float(np.max(Kvd[sl])),
            "cause": cause,
        }
        if Ks is not None:
            row["n_Ks_gt_Kvd"] = int(np.sum(Ks > Kvd[sl]))
        if kind == "band_exit":
            row.pop("worst_vdot")
        rows.append(row)
    return rows


def audit_trajectory(
    res: SimResult,
    *,
    band: float | None = None,
    name: str | None = None,
    symbolic: bool = True,
    n_points: int = 500,
) -> AuditReport:
    """Audit the Lyapunov reaching condition along a simulated trajectory.

    Parameters
    ----------
    res : SimResult
        From :func:`armsmc.sim.simulate.simulate` (any controller and scenario).
    band : float, optional
        Half-width of the surface band (``‖s‖∞ ≤ band`` is on the surface); default
        ``φ`` for ``sat``/``tanh`` and ``2·dt·max‖K_v B_p⁻¹ τ_s‖∞`` for ``sign`` (see the
        module docstring).
    name : str, optional
        Report name; default :func:`default_name`.
    symbolic : bool
        Also run :func:`symbolic_audit` for the law (``n_points`` random points).

    Returns
    -------
    AuditReport

    Examples
    --------
    >>> from armsmc.params import PAPER, preset
    >>> from armsmc.sim.simulate import simulate
    >>> rep = audit_trajectory(simulate(PAPER.replace(horizon=0.5), preset("smc")))
    >>> rep.verdict, rep.figures["fraction_vdot_negative"]
    ('pass', 1.0)
    """
    from ..reports.format import finite_or_none

    t0 = time.perf_counter()
    scn, gains = res.scenario, res.gains
    sliding = gains.controller in SLIDING
    if band is not None:
        band = float(band)
        if not math.isfinite(band) or band <= 0:
            raise ParameterError(f"--band must be a positive number; got {band!r}")
    name = check_name(name) if name is not None else default_name(scn, gains)
    raw = trajectory_signals(res)
    m = len(raw["t"])
    s, sdot, sw = raw["s"], raw["sdot"], raw["sdot_switch"]
    V = 0.5 * np.sum(s * s, axis=1)
    Vdot = np.sum(s * sdot, axis=1)
    Vdot0 = np.sum(s * raw["sdot_nominal"], axis=1)
    Kv = gains.kd
    Kvd = np.max(np.abs(raw["d"] * Kv), axis=1) if m else np.zeros(0)
    band, rule = _surface_band(scn, sliding, sw, band, m)
    reaching, on, viol, exits = _reaching(raw["t"], s, sdot, Vdot, band)

    sig = {"t": raw["t"], "Vdot": Vdot, "Vdot_nominal": Vdot0, "Kvd_inf": Kvd, "s": s}
    Ks = float(gains.Ks) if sliding else None
    violations = _interval_rows(_intervals(viol), sig, Ks, "violation")
    band_exits = _interval_rows(_intervals(exits), sig, Ks, "band_exit")
    figures = {
        "n_samples": len(res.t),
        "n_audited": m,
        "t_audited_end": float(raw["t"][-1]) if m else None,
        "band": band,
        "band_rule": rule,
        **reaching,
        "n_violations": len(violations),
        "n_violation_samples": int(viol.sum()),
        "n_sdot_nonfinite": int(np.sum(~np.isfinite(Vdot))),
        "disturbance": _disturbance_margin(scn, Ks, Kvd, viol, violations),
        "diverged": res.diverged,
        "t_diverged": finite_or_none(res.t_diverged),
        "diagnosis": res.diagnosis,
        "J": res.J,
        "horizon": scn.horizon,
    }
    verdict, reasons = _verdict(res, figures, violations, band_exits, Vdot, raw["t"])

    signals = Signals(
        t=raw["t"], e=raw["e"], de=raw["de"], s=s, sdot=sdot, sdot_switch=sw, V=V, Vdot=Vdot,
        Vdot_nominal=Vdot0, Kvd_inf=Kvd, on=on, violation=viol, band_exit=exits,
    )  # fmt: skip
    spec = laws.LawSpec.for_scenario(scn, gains.controller)
    sym = symbolic_audit(spec, arm=scn.arm, n_points=n_points) if symbolic else {}
    sld = sliding_dynamics(gains, initial_error(scn))
    return AuditReport(
        name=name,
        verdict=verdict,
        reasons=reasons,
        figures=_jsonable(figures),
        violations=violations,
        band_exits=band_exits,
        symbolic=_jsonable(sym),
        sliding=_jsonable(sld),
        sim=res,
        signals=signals,
        elapsed=time.perf_counter() - t0,
    )


def _surface_band(scn: Scenario, sliding: bool, sw: np.ndarray, band: float | None,
                  m: int) -> tuple[float, str]:  # fmt: skip
    """The band (``--band``, else by the module docstring's rule) and its rule in words."""
    if band is not None:
        return band, "given (--band)"
    if sliding and scn.switching in ("sat", "tanh"):
        return scn.phi, f"φ (boundary layer of {scn.switching})"
    if sliding:
        band = BAND_FACTOR * scn.dt * float(np.max(np.abs(sw))) if m else 0.0
        return (
            band,
            "sign: 2·dt·max_k ‖K_v B_p(q_k)⁻¹ τ_s(x_k)‖∞ (= 2 K_s dt for decoupled, nominal)",
        )
    return 0.0, "none (no switching term): every sample with s ≠ 0 is off the surface"


def _reaching(t: np.ndarray, s: np.ndarray, sdot: np.ndarray, Vdot: np.ndarray, band: float):
    """The reaching figures (in the order of the JSON) and the masks of the samples on the
    surface, of the violations and of the band exits."""
    m = len(t)
    s_inf = np.max(np.abs(s), axis=1) if m else np.zeros(0)
    s_l2 = np.sqrt(np.sum(s * s, axis=1)) if m else np.zeros(0)
    on = s_inf <= band
    off = ~on
    viol = off & ~(Vdot < 0)
    n_off = int(off.sum())
    n_neg = int(np.sum(off & (Vdot < 0)))
    if n_off:
        k_worst = int(np.flatnonzero(off)[np.argmax(Vdot[off])])
        worst, t_worst = float(Vdot[k_worst]), float(t[k_worst])
        eta = float(np.min(-Vdot[off] / s_l2[off]))
    else:
        worst = t_worst = eta = None
    comp_off = np.abs(s) > band
    eta_c = float(np.min(-np.sign(s[comp_off]) * sdot[comp_off])) if comp_off.any() else None
    s0 = s[0] if m else np.full(s.shape[1], math.nan)
    s0_inf, s0_l2 = float(np.max(np.abs(s0))), float(np.sqrt(np.sum(s0**2)))
    k_reach = int(np.argmax(on)) if on.any() else None
    t_reach_joint = []
    for j in range(s.shape[1]):
        onj = np.abs(s[:, j]) <= band
        t_reach_joint.append(float(t[int(np.argmax(onj))]) if onj.any() else None)
    exits = np.zeros(m, bool)
    if k_reach is not None:
        exits[k_reach:] = off[k_reach:]
    figures = {
        "n_off_surface": n_off,
        "n_off_vdot_negative": n_neg,
        "fraction_vdot_negative": n_neg / n_off if n_off else None,
        "worst_vdot": worst,
        "t_worst_vdot": t_worst,
        "eta": eta,
        "eta_componentwise": eta_c,
        "s0": s0.tolist(),
        "s0_inf": s0_inf,
        "s0_l2": s0_l2,
        "t_reach": float(t[k_reach]) if k_reach is not None else None,
        "t_reach_joint": t_reach_joint,
        "t_reach_bound_inf": s0_inf / eta_c if eta_c is not None and eta_c > 0 else None,
        "t_reach_bound_l2": s0_l2 / eta if eta is not None and eta > 0 else None,
        "reached": k_reach is not None,
        "stays_in_band": None if k_reach is None else not exits.any(),
        "n_band_exit_samples": int(exits.sum()),
    }
    return figures, on, viol, exits


def _disturbance_margin(scn: Scenario, Ks: float | None, Kvd: np.ndarray, viol: np.ndarray,
                        violations: list[dict]) -> dict:  # fmt: skip
    """``‖K_v d‖∞`` against ``K_s`` (``None``: no sliding law) and the violation samples
    by cause."""
    m = len(Kvd)
    dist = {"noise_std": scn.noise_std, "seed": scn.seed}
    if m:
        dist["max_Kvd_inf"] = float(np.max(Kvd))
    if Ks is not None and m:
        ok = Ks > Kvd
        dist["fraction_Ks_gt_Kvd"] = float(np.mean(ok))
        dist["violation_samples_Ks_gt_Kvd"] = int(np.sum(viol & ok))
        dist["violation_samples_Ks_le_Kvd"] = int(np.sum(viol & ~ok))
    causes = {c: sum(r["n_samples"] for r in violations if r["cause"] == c)
              for c in ("law", "disturbance", "mixed")}  # fmt: skip
    dist["violation_samples_by_cause"] = causes
    return dist


def _verdict(res: SimResult, f: dict, violations: list[dict], band_exits: list[dict],
             Vdot: np.ndarray, t: np.ndarray) -> tuple[str, list[str]]:  # fmt: skip
    """The verdict and its reasons, in sentences, from the figures ``f``."""
    gains = res.gains
    m = f["n_audited"]
    reasons: list[str] = []
    if res.diverged:
        verdict = FAIL
        reasons.append(
            f"the trajectory diverged — {res.diagnosis}; the {m} sample(s) before the "
            "divergence are audited below"
        )
    if gains.controller not in SLIDING:
        if not res.diverged:
            verdict = NOT_APPLICABLE
        reasons.append(
            f"{gains.controller} has no sliding surface and no reaching law: the reaching "
            "condition does not apply; the figures audit s = K_p e + K_d ė for information only"
        )
        return verdict, reasons
    n_off, t_reach = f["n_off_surface"], f["t_reach"]
    if violations:
        first = violations[0]
        causes = f["disturbance"]["violation_samples_by_cause"]
        causes_txt = ", ".join(f"{k} {v}" for k, v in causes.items() if v)
        reasons.append(
            f"V̇ = sᵀṡ ≥ 0 at {f['n_violation_samples']} of {n_off} off-surface samples in "
            f"{len(violations)} interval(s), the first from t = {fmt(first['t_start'])} s "
            f"(samples by cause: {causes_txt})"
        )
    elif n_off:
        reasons.append(
            f"V̇ = sᵀṡ < 0 at every one of the {n_off} off-surface samples "
            f"(η = {fmt(f['eta'])}, η_c = {fmt(f['eta_componentwise'])})"
        )
    bad = ~np.isfinite(Vdot)
    if bad.any():
        reasons.append(
            f"ṡ is not finite at {int(bad.sum())} sample(s) of a finite state (first at "
            f"t = {fmt(float(t[np.argmax(bad)]))} s): the derivative of s is "
            "undefined there; those off the surface count as violations"
        )
    if band_exits:
        reasons.append(
            f"after reaching the band at t = {fmt(t_reach)} s the trajectory leaves it "
            f"at {f['n_band_exit_samples']} samples in {len(band_exits)} interval(s)"
        )
    elif f["reached"]:
        reasons.append(
            f"the surface (‖s‖∞ ≤ {fmt(f['band'])}) is reached at t = {fmt(t_reach)} s and "
            "the trajectory stays in the band afterwards"
        )
    elif not res.diverged:
        bound_inf = f["t_reach_bound_inf"]
        b = (
            f"reaching-time bound ‖s(0)‖∞/η_c = {fmt(bound_inf)} s"
            if bound_inf
            else "no reaching-time bound: η_c ≤ 0"
        )
        reasons.append(f"the surface is not reached within T = {fmt(f['horizon'])} s ({b})")
    if not res.diverged:
        verdict = FAIL if (violations or band_exits) else PASS
    return verdict, reasons


def audit(
    scn: Scenario,
    gains: Gains | None = None,
    *,
    band: float | None = None,
    name: str | None = None,
    backend: str = "auto",
    symbolic: bool = True,
) -> AuditReport:
    """Simulate ``gains`` (default the scenario's) under ``scn`` and audit the trajectory.

    Examples
    --------
    >>> from armsmc.params import PAPER, preset
    >>> audit(PAPER.replace(horizon=0.5, reaching="paper"), preset("nsmc-egwo")).verdict
    'fail'
    """
    t0 = time.perf_counter()
    gains = gains or scn.gains
    if gains.controller != scn.controller:
        scn = scn.replace(controller=gains.controller)
    res = simulate(scn, gains, backend=backend)
    rep = audit_trajectory(res, band=band, name=name, symbolic=symbolic)
    rep.elapsed = time.perf_counter() - t0
    return rep


# =========================================================================== Table 1 set


def table1_reports(*, backend: str = "auto") -> list[AuditReport]:
    """Audit every entry of :data:`TABLE1` under the paper scenario (``sign`` switching)."""
    from ..params import preset

    out = []
    for name, reaching in TABLE1:
        g = preset(name)
        scn = PAPER.replace(reaching=reaching, controller=g.controller)
        out.append(audit(scn, g, backend=backend))
    return out


def symbolic_table(*, n_points: int = 500, seed: int = 0) -> list[dict]:
    """:func:`symbolic_audit` of every sliding law (3 reaching × 3 switching) and of
    computed torque, for the index."""
    rows = []
    for reaching in ("decoupled", "torque", "paper"):
        for switching in ("sign", "sat", "tanh"):
            if reaching == "paper" and switching != "sign":
                continue  # eq. 22 always uses sign(s): one law
            spec = laws.LawSpec("sliding", reaching, switching)
            rows.append(symbolic_audit(spec, n_points=n_points, seed=seed))
    rows.append(symbolic_audit(laws.LawSpec("ct"), n_points=n_points, seed=seed))
    return [_jsonable(r) for r in rows]


def index_json(reports: list[AuditReport], symbolic_rows: list[dict]) -> dict:
    """The index as JSON (``index.json``)."""
    return _jsonable(
        {"schema": SCHEMA, "reports": [r.summary() for r in reports], "symbolic": symbolic_rows}
    )
