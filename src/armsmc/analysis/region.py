"""Verification over a region: counterexamples and certificates for the reaching condition.

``armsmc audit --region FILE`` checks Slotine's componentwise sliding condition

    s_i ṡ_i ≤ −η |s_i|     for every joint i, wherever |s_i| ≥ ε,

over a whole *region*, not along one trajectory: a box of tracking errors ``e`` and rates
``ė`` per joint, of the reference (a time window ``t``, or boxes for ``q_d, q̇_d, q̈_d``), of
the plant parameters that may differ from the nominal model, and of the disturbance
``|d_i| ≤ D``. ``ṡ`` is the exact closed-loop derivative (the same expression as
:func:`armsmc.analysis.audit.sdot_function`, rebuilt here in the region's coordinates
``q = q_d + e``, ``q̇ = q̇_d + ė``; the tests check that the two agree).

The discontinuous term is taken on each side of ``s_i = 0``: the switching value ``w`` is an
input of the function, and for joint ``i`` the *branch* ``σ = ±1`` sets ``w_i = σ`` on the
part of the region where ``σ s_i ≥ ε``; there the condition reads ``g = σ ṡ_i + η ≤ 0``.
Where ``s_j`` (j ≠ i) may have either sign, ``w_j`` ranges over ``[−1, 1]``.

Three tools, each usable alone:

- :func:`falsify` — multistart IPOPT (``casadi.nlpsol``) from the worst points of a scrambled
  Sobol sample, maximising the margin ``s_i ṡ_i + η |s_i|`` with ``σ s_i ≥ ε``; every
  counterexample carries ``q, q̇, t`` (or the reference values), the plant parameters, ``d``,
  the joint (1-based) and the margin, and :func:`replay` re-evaluates one with
  :func:`armsmc.analysis.audit.sdot_function`.
- :func:`certify` — branch and bound with the interval evaluator of :mod:`armsmc.analysis.interval`
  (natural extension intersected with the mean-value form when the graph is smooth in the
  region's variables), splitting the dimension with the largest smear (|∂g/∂z|·width; the
  widest scaled one where that is not finite); a box is *certified* when
  ``sup g ≤ 0`` for every joint and relevant branch, *refuted* when it holds a point with a
  rigorously positive margin, *unknown* when the budget is spent. Volume fractions are
  taken in coordinates scaled by the region's widths.
- :func:`min_ks` and :func:`max_disturbance` — bisection, each step a falsification and then
  a certification; :func:`analytic_ks` — the Lyapunov bound for ``decoupled`` reaching:
  with ``ṡ = −K_s (I + E) w + δ``, ``K_s (1 + E_ii − Σ_{j≠i} |E_ij|) ≥ |δ_i| + η``,
  maximised over the region (sample + IPOPT: a lower estimate of its supremum).

Two forms of the same ``ṡ`` keep the intervals tight: the *error form*
(:func:`error_form_sdot`) writes the plant mismatch as SymPy-simplified differences
``ΔB, ΔCq̇, ΔG`` and the switching gain ``B_p⁻¹ B`` as one fraction per entry, so that on the
nominal plant ``ṡ = −K_s w + K_v d`` exactly; the *lifted* problem
(``build_problem(..., lift=True)``) makes the joint angles variables of their own (a
superset of the region, certified but never used for counterexamples). The region ignores
the torque limit (none is applied).

Commands that write the committed reports::

    armsmc audit --region examples/region-paper.toml --preset nsmc-egwo --sampled \
        --out-dir reports/audit
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from .. import __version__
from ..control import laws
from ..control.scenario import GAIN_NAMES, Gains, Scenario
from ..errors import ParameterError, shorten
from ..params import ArmParams
from ..sim.integrators import integrator
from .region_problem import (
    Problem,
    Region,
    Settings,
    build_problem,
)

VERDICTS = ("certified", "refuted", "unknown")
#: The search settings a call takes when it is given none (they are immutable).
DEFAULT_SETTINGS = Settings()
# =========================================================================== falsification


def margins(problem: Problem, Z, p, eta: float, eps: float):
    """``(margin (n × N), s, ṡ)``: ``s_i ṡ_i + η |s_i|`` where ``|s_i| ≥ ε``, else −inf."""
    s, sdot = problem.eval(Z, p)
    m = s * sdot + eta * np.abs(s)
    m = np.where(np.abs(s) >= eps, m, -np.inf)
    return np.where(np.isnan(m), np.inf, m), s, sdot


def sobol(problem: Problem, n: int, seed: int) -> np.ndarray:
    """A scrambled Sobol sample of the region (nz × n)."""
    from scipy.stats import qmc

    m = max(1, int(math.ceil(math.log2(max(n, 2)))))
    u = qmc.Sobol(problem.nz, scramble=True, seed=seed).random_base2(m).T
    return problem.lo[:, None] + u * (problem.hi - problem.lo)[:, None]


def _nlp(problem: Problem, i: int):
    key = ("nlp", i)
    if key in problem.meta:
        return problem.meta[key]
    z, w, p = problem._z, problem._w, problem._p
    eta = ca.SX.sym("eta")
    s, sdot = problem._s, problem._sdot
    if problem.switching != "sign":
        wexpr = (
            ca.fmin(ca.fmax(s / problem.phi, -1), 1)
            if problem.switching == "sat"
            else ca.tanh(s / problem.phi)
        )
        s0 = ca.substitute(s, w, ca.DM.zeros(problem.n))
        sdot = ca.substitute(sdot, w, ca.substitute(wexpr, w, ca.DM.zeros(problem.n)))
        s = s0
    # maximise w_i s_i (w_i ṡ_i + η) on the branch w_i = σ, w_j s_j >= 0 fixed signs
    obj = -(w[i] * s[i]) * (w[i] * sdot[i] + eta)
    g = w * s
    solver = ca.nlpsol(
        f"region_falsify_{i}",
        "ipopt",
        {"x": z, "p": ca.vertcat(w, p, eta), "f": obj, "g": g},
        {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.sb": "yes",
            "show_eval_warnings": False,
            "calc_lam_p": False,
            "calc_lam_x": False,
            "calc_multipliers": False,
            "ipopt.max_iter": 300,
            "ipopt.tol": 1e-9,
            "error_on_fail": False,
        },
    )
    problem.meta[key] = solver
    return solver


@dataclass
class Counterexample:
    z: np.ndarray
    joint: int  # 0-based
    margin: float
    record: dict

    def to_dict(self) -> dict:
        return {**self.record, "joint": self.joint + 1, "margin": self.margin}


def _counterexample(problem, z, i, margin, gains, region, p):
    rec = problem.decode(z) if problem.decode else {}
    s, sdot = problem.eval(z[:, None], p)
    rec = {
        **rec,
        "s": s[:, 0].tolist(),
        "sdot": sdot[:, 0].tolist(),
        "z": dict(zip(problem.names, z.tolist(), strict=True)),
    }
    return Counterexample(z, i, float(margin), rec)


def falsify(problem: Problem, p, region: Region, settings: Settings = DEFAULT_SETTINGS) -> list:
    """Counterexamples (margin > 0), best first: Sobol sample, then IPOPT from the worst.

    Parameters
    ----------
    problem : Problem
    p : array (7)
        Gains.
    region, settings : Region, Settings
    """
    p = np.asarray(p, float)
    eta, eps = region.eta, region.eps
    Z = sobol(problem, settings.samples, settings.seed)
    m, s, _ = margins(problem, Z, p, eta, eps)
    found: list[Counterexample] = []
    for i in range(problem.n):
        order = np.argsort(-m[i])
        starts = [k for k in order[: settings.starts] if np.isfinite(m[i, k]) or m[i, k] > 0]
        solver = _nlp(problem, i)
        best_z, best_m = None, -np.inf
        for k in starts:
            z0 = Z[:, k]
            w0 = problem.w_of(s[:, k])
            w0 = np.where(w0 == 0, 1.0, np.sign(w0))
            lbg = np.zeros(problem.n)
            lbg[i] = eps
            try:
                sol = solver(
                    x0=z0,
                    lbx=problem.lo,
                    ubx=problem.hi,
                    lbg=lbg,
                    ubg=np.inf,
                    p=np.concatenate([w0, p, [eta]]),
                )
                zs = np.clip(np.array(sol["x"], float).ravel(), problem.lo, problem.hi)
            except RuntimeError:
                zs = z0
            for cand in (zs, z0):
                mm, _, _ = margins(problem, cand[:, None], p, eta, eps)
                if mm[i, 0] > best_m and np.isfinite(mm[i, 0]):
                    best_z, best_m = cand, float(mm[i, 0])
        if best_z is not None and best_m > 0:
            found.append(_counterexample(problem, best_z, i, best_m, None, region, p))
        # further distinct sample points with a positive margin
        for k in order[: settings.max_counterexamples]:
            if m[i, k] > 0 and np.isfinite(m[i, k]) and len(found) < settings.max_counterexamples:
                found.append(_counterexample(problem, Z[:, k], i, m[i, k], None, region, p))
    found.sort(key=lambda c: -c.margin)
    return found[: settings.max_counterexamples]


# =========================================================================== certification


@dataclass
class CertResult:
    verdict: str
    fractions: dict
    leaves: list  # (lo, hi, status)
    n_boxes: int
    seconds: float
    counterexample: Counterexample | None = None
    lifted: bool = False

    @property
    def certified_fraction(self) -> float:
        return self.fractions["certified"]


def _interval_g(problem: Problem, lo, hi, p, eta):
    """Upper bounds of ``g = σ ṡ_i + η`` per (joint, branch) over boxes, ``-inf`` where the
    branch cannot occur (``σ s_i < ε`` on the whole box); also the smear of each dim."""
    N = lo.shape[1]
    P = (p[:, None], p[:, None])
    ((slo, shi),) = problem.Is([(lo, hi), P])
    mid = 0.5 * (lo + hi)
    if problem.switching == "sign":
        wlo, whi = np.sign(slo), np.sign(shi)
    else:
        wlo, whi = problem.w_box(slo, shi)
    ub = np.full((problem.n, 2, N), -np.inf)
    smear = np.zeros((problem.nz, N))
    for i in range(problem.n):
        for b, sg in enumerate((1.0, -1.0)):
            rel = (shi >= problem.meta["eps"]) if sg > 0 else (slo <= -problem.meta["eps"])
            rel = rel[i]
            if not np.any(rel):
                continue
            Wl, Wh = wlo.copy(), whi.copy()
            if problem.switching == "sign":
                Wl[i], Wh[i] = sg, sg
            _, (dlo, dhi) = problem.I([(lo, hi), (Wl, Wh), P])
            g_hi = (dhi[i] * sg if sg > 0 else -dlo[i]) + eta
            if problem.smooth:
                _, (clo, chi) = problem.I([(mid, mid), (Wl, Wh), P])
                ((Jl, Jh),) = problem.IJ([(lo, hi), (Wl, Wh), P])
                Jl = Jl.reshape(problem.n, problem.nz, N, order="F")[i]
                Jh = Jh.reshape(problem.n, problem.nz, N, order="F")[i]
                rad = np.nextafter(np.maximum(hi - mid, mid - lo), np.inf)
                amax = np.maximum(np.abs(Jl), np.abs(Jh))
                with np.errstate(invalid="ignore"):
                    spread = np.nextafter(
                        np.sum(np.where(rad > 0, amax * rad, 0.0), axis=0), np.inf
                    )
                spread = np.nextafter(spread * (1 + 1e-12), np.inf)
                c_hi = chi[i] if sg > 0 else -clo[i]
                mv = np.nextafter(c_hi + spread + eta, np.inf)
                mv = np.where(np.isnan(mv), np.inf, mv)
                g_hi = np.minimum(g_hi, mv)
                sm = np.where(rad > 0, amax * rad, 0.0)
                sm = np.where(np.isfinite(sm), sm, np.nan)
                smear = np.where(rel & (g_hi > 0), np.fmax(smear, sm), smear)
            g_hi = np.nextafter(g_hi, np.inf)
            ub[i, b] = np.where(rel, np.where(np.isnan(g_hi), np.inf, g_hi), -np.inf)
    return ub, smear


def _point_refutes(problem, z, p, eta, eps):
    """A joint ``i`` whose margin at point ``z`` is rigorously positive, else None."""
    m, s, sdot = margins(problem, z[:, None], p, eta, eps)
    i = int(np.argmax(m[:, 0]))
    if not (m[i, 0] > 0 and np.isfinite(m[i, 0])):
        return None
    P = (p[:, None], p[:, None])
    w = problem.w_of(s[:, :1])
    (slo, shi), (dlo, dhi) = problem.I([(z[:, None], z[:, None]), (w, w), P])
    sg = np.sign(s[i, 0])
    s_ok = (slo[i, 0] >= eps) if sg > 0 else (shi[i, 0] <= -eps)
    if problem.switching == "sign":
        w_ok = np.all((slo[:, 0] > 0) | (shi[:, 0] < 0) | (w[:, 0] == 0))
    else:
        w_ok = True
    g_lo = (dlo[i, 0] if sg > 0 else -dhi[i, 0]) + eta
    if s_ok and w_ok and np.nextafter(g_lo, -np.inf) > 0:
        return i, float(m[i, 0])
    return None


def certify(
    problem: Problem,
    p,
    region: Region,
    settings: Settings = DEFAULT_SETTINGS,
    *,
    budget: int | None = None,
) -> CertResult:
    """Branch and bound: certified / refuted / unknown volume of the region."""
    t0 = time.perf_counter()
    p = np.asarray(p, float)
    budget = settings.budget if budget is None else budget
    eta = region.eta
    problem.meta["eps"] = region.eps
    W = problem.hi - problem.lo
    scale = np.where(W > 0, W, 1.0)
    queue_lo, queue_hi = problem.lo[:, None].copy(), problem.hi[:, None].copy()
    leaves: list = []
    vol = {"certified": 0.0, "refuted": 0.0, "unknown": 0.0}
    n_boxes = 0
    cex = None

    def volume(lo, hi):
        return np.prod(np.where(W[:, None] > 0, (hi - lo) / scale[:, None], 1.0), axis=0)

    while queue_lo.shape[1] and n_boxes < budget:
        k = min(settings.batch, queue_lo.shape[1], budget - n_boxes)
        lo, hi = queue_lo[:, :k], queue_hi[:, :k]
        queue_lo, queue_hi = queue_lo[:, k:], queue_hi[:, k:]
        n_boxes += k
        ub, smear = _interval_g(problem, lo, hi, p, eta)
        worst = ub.reshape(-1, k).max(axis=0)
        ok = worst <= 0
        v = volume(lo, hi)
        vol["certified"] += float(v[ok].sum())
        for j in np.flatnonzero(ok):
            leaves.append((lo[:, j], hi[:, j], "certified"))
        rest = np.flatnonzero(~ok)
        mids = 0.5 * (lo + hi)
        if len(rest) and problem.meta.get("lifted"):
            rest_refute = np.zeros(0, int)
        else:
            rest_refute = rest
        if len(rest):
            if len(rest_refute):
                m, _, _ = margins(problem, mids[:, rest_refute], p, eta, region.eps)
            refuted = []
            for jj, j in enumerate(rest_refute):
                if np.max(m[:, jj]) > 0:
                    r = _point_refutes(problem, mids[:, j], p, eta, region.eps)
                    if r is not None:
                        refuted.append(j)
                        if cex is None or r[1] > cex.margin:
                            cex = _counterexample(problem, mids[:, j], r[0], r[1], None, region, p)
            refuted = np.array(refuted, int)
            vol["refuted"] += float(v[refuted].sum()) if len(refuted) else 0.0
            for j in refuted:
                leaves.append((lo[:, j], hi[:, j], "refuted"))
            split = np.setdiff1d(rest, refuted)
            if len(split):
                sl, sh = lo[:, split], hi[:, split]
                sw = (sh - sl) / scale[:, None]
                sm = smear[:, split]
                use_smear = problem.smooth & np.all(np.isfinite(sm), axis=0) & (sm.max(axis=0) > 0)
                dim = np.where(
                    use_smear, np.argmax(np.nan_to_num(sm), axis=0), np.argmax(sw, axis=0)
                )
                cols = np.arange(len(split))
                cut = 0.5 * (sl[dim, cols] + sh[dim, cols])
                l2, h1 = sl.copy(), sh.copy()
                h1[dim, cols] = cut
                l2[dim, cols] = cut
                queue_lo = np.hstack([queue_lo, sl, l2])
                queue_hi = np.hstack([queue_hi, h1, sh])
    if queue_lo.shape[1]:
        v = volume(queue_lo, queue_hi)
        vol["unknown"] += float(v.sum())
        for j in range(queue_lo.shape[1]):
            leaves.append((queue_lo[:, j], queue_hi[:, j], "unknown"))
    total = sum(vol.values()) or 1.0
    fr = {k: v / total for k, v in vol.items()}
    if fr["refuted"] > 0 or cex is not None:
        verdict = "refuted"
    elif fr["unknown"] == 0:
        verdict = "certified"
    else:
        verdict = "unknown"
    return CertResult(verdict, fr, leaves, n_boxes, time.perf_counter() - t0, cex)


# =========================================================================== answers


def _with_ks(p, ks):
    p = np.array(p, float)
    p[GAIN_NAMES.index("Ks")] = ks
    return p


def check(
    problem: Problem,
    p,
    region: Region,
    settings: Settings = DEFAULT_SETTINGS,
    *,
    lifted: Problem | None = None,
) -> tuple:
    """``(verdict, counterexamples, CertResult or None)``: falsify, then certify (the
    ``lifted`` problem when given: a certificate of it certifies the region)."""
    cex = falsify(problem, p, region, settings)
    if cex:
        return "refuted", cex, None
    res = certify(lifted or problem, p, region, settings)
    if lifted is not None and res.verdict != "certified":
        res = replace(res, verdict="unknown")
    return res.verdict, ([res.counterexample] if res.counterexample else []), res


def min_ks(
    problem: Problem,
    p,
    region: Region,
    settings: Settings = DEFAULT_SETTINGS,
    *,
    hi: float | None = None,
    max_doublings: int = 5,
    lifted: Problem | None = None,
) -> dict:
    """The smallest ``K_s`` certified over the region (bisection to ``settings.ks_rtol``).

    Returns ``{"Ks": certified value or None, "bracket": [lo, hi], "steps": [...]}``;
    ``lo`` is the largest value not certified (refuted or unknown).
    """
    t0 = time.perf_counter()
    steps = []
    p = np.asarray(p, float)
    lo = 0.0
    hi = float(hi if hi is not None else max(p[GAIN_NAMES.index("Ks")], 1.0))

    def ok(ks):
        verdict, _, res = check(problem, _with_ks(p, ks), region, settings, lifted=lifted)
        steps.append(
            {
                "Ks": ks,
                "verdict": verdict,
                "certified_fraction": None if res is None else res.certified_fraction,
            }
        )
        return verdict == "certified"

    for _ in range(max_doublings):
        if ok(hi):
            break
        lo, hi = hi, 2 * hi
    else:
        return {
            "Ks": None,
            "bracket": [lo, None],
            "steps": steps,
            "seconds": time.perf_counter() - t0,
        }
    while hi - lo > settings.ks_rtol * hi:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return {"Ks": hi, "bracket": [lo, hi], "steps": steps, "seconds": time.perf_counter() - t0}


def max_disturbance(
    problem_of_D, p, region: Region, settings: Settings = DEFAULT_SETTINGS, *, d_hi: float = 100.0
) -> dict:
    """The largest ``D`` certified for gains ``p`` (bisection; ``problem_of_D(region)``
    builds the problem for a region with another ``D``)."""
    t0 = time.perf_counter()
    steps = []

    def ok(D):
        r = replace(region, D=D)
        verdict, _, res = check(problem_of_D(r), p, r, settings)
        steps.append({"D": D, "verdict": verdict})
        return verdict == "certified"

    if not ok(0.0):
        return {
            "D": None,
            "bracket": [None, 0.0],
            "steps": steps,
            "seconds": time.perf_counter() - t0,
        }
    lo, hi = 0.0, d_hi
    if ok(hi):
        return {"D": hi, "bracket": [hi, None], "steps": steps, "seconds": time.perf_counter() - t0}
    while hi - lo > settings.ks_rtol * max(hi, 1e-9):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return {"D": lo, "bracket": [lo, hi], "steps": steps, "seconds": time.perf_counter() - t0}


def analytic_ks(problem: Problem, p, region: Region, settings: Settings = DEFAULT_SETTINGS) -> dict:
    """The Lyapunov bound for ``decoupled`` reaching with ``sign``.

    With ``ṡ = −K_s (I + E) w + δ`` (``δ = ṡ`` at ``K_s = 0``; column ``j`` of ``I + E`` from
    ``w = e_j``), joint ``i`` reaches with margin η when
    ``K_s (1 + E_ii − Σ_{j≠i} |E_ij|) ≥ |δ_i| + η``. Returns the maximum over the region of
    the required ``K_s`` (a Sobol sample, then IPOPT from its worst points: a lower
    estimate of the supremum), or ``None`` if the denominator is not positive somewhere.
    """
    if problem.meta.get("reaching") != "decoupled" or problem.switching != "sign":
        return {"Ks": None, "why": "defined for decoupled reaching with sign switching"}
    z, pp = problem._z, problem._p
    n = problem.n
    ks = GAIN_NAMES.index("Ks")
    p0 = ca.vertcat(pp[:ks], 0, pp[ks + 1 :])
    p1 = ca.vertcat(pp[:ks], 1, pp[ks + 1 :])
    _, delta = problem.F(z, ca.DM.zeros(n), p0)
    # ṡ is affine in w: ∂ṡ/∂w = −K_s (I + E); its graph holds no φ'(e) (no pow at e = 0)
    _, sd1 = problem.F(z, problem._w, p1)
    IE = -ca.jacobian(sd1, problem._w)
    eta = region.eta
    req, den = [], []
    for i in range(n):
        off = sum(ca.fabs(IE[i, j]) for j in range(n) if j != i)
        den.append(IE[i, i] - off)
        req.append((ca.fabs(delta[i]) + eta) / (IE[i, i] - off))
    f = ca.Function("req", [z, pp], [ca.vertcat(*req), ca.vertcat(*den)])
    opts = {
        "ipopt.print_level": 0,
        "print_time": 0,
        "ipopt.sb": "yes",
        "show_eval_warnings": False,
        "calc_lam_p": False,
        "calc_lam_x": False,
        "calc_multipliers": False,
        "ipopt.max_iter": 200,
        "error_on_fail": False,
    }
    Z = sobol(problem, settings.samples, settings.seed + 1)
    R, Dn = (np.array(v, float) for v in f.map(Z.shape[1])(Z, p))
    # the denominator first: where it is <= 0 no K_s makes joint i reach
    for i in range(n):
        sol = ca.nlpsol(f"den_{i}", "ipopt", {"x": z, "p": pp, "f": den[i]}, opts)
        for k in np.argsort(Dn[i])[: settings.starts]:
            r = sol(x0=Z[:, k], lbx=problem.lo, ubx=problem.hi, p=p)
            zs = np.clip(np.array(r["x"], float).ravel(), problem.lo, problem.hi)
            v = float(np.array(f(zs, p)[1], float).ravel()[i])
            if v <= 0:
                return {
                    "Ks": None,
                    "joint": i + 1,
                    "denominator": v,
                    "why": f"no K_s: 1 + E_ii − Σ|E_ij| = {v:.4g} <= 0 for joint {i + 1} "
                    "(the other joints' switching terms outweigh its own)",
                    "at": dict(zip(problem.names, zs.tolist(), strict=True)),
                }
    best = float(R.max())
    where = Z[:, int(np.argmax(R.max(axis=0)))]
    for i in range(n):
        sol = ca.nlpsol(f"ks_{i}", "ipopt", {"x": z, "p": pp, "f": -req[i]}, opts)
        for k in np.argsort(-R[i])[: settings.starts]:
            r = sol(x0=Z[:, k], lbx=problem.lo, ubx=problem.hi, p=p)
            zs = np.clip(np.array(r["x"], float).ravel(), problem.lo, problem.hi)
            v = float(np.array(f(zs, p)[0], float).ravel()[i])
            if v > best:
                best, where = v, zs
    return {"Ks": best, "at": dict(zip(problem.names, where.tolist(), strict=True))}


# =========================================================================== sampled data


def band_along(s: np.ndarray, band_ref) -> dict:
    """The quasi-sliding band and the step condition along sampled ``s`` (m × n).

    Per joint: the measured band ``Δ_i`` is the smallest value such that every step that
    does not decrease ``|s_i|`` starts inside ``|s_i| ≤ Δ_i`` and, once inside, ``|s_i|``
    stays inside (0 when ``|s_i|`` decreases at every step: the band is not reached). A
    *step violation* is a step with ``|s_i,k| > band_ref_i`` where ``|s_i,k+1| ≥ |s_i,k|``.
    """
    s = np.asarray(s, float)
    ref = np.broadcast_to(np.asarray(band_ref, float), (s.shape[1],))
    out = {"band": [], "band_ref": ref.tolist(), "off_band_steps": [], "step_violations": [],
           "first_violation_step": []}  # fmt: skip
    for i in range(s.shape[1]):
        x = s[:, i]
        ok = np.isfinite(x)
        a = np.abs(x[: int(np.argmin(ok))] if not ok.all() else x)
        nondec = a[1:] >= a[:-1]
        band = float(a[:-1][nondec].max()) if nondec.any() else 0.0
        while nondec.any():
            k0 = int(np.argmax(a <= band))
            new = max(band, float(a[k0:].max()))
            if new == band:
                break
            band = new
        off = a[:-1] > ref[i]
        bad = off & nondec
        out["band"].append(band)
        out["off_band_steps"].append(int(off.sum()))
        out["step_violations"].append(int(bad.sum()))
        out["first_violation_step"].append(int(np.argmax(bad)) if bad.any() else None)
    return out


def sampled_data(
    scn: Scenario, gains: Gains, region: Region, settings: Settings = DEFAULT_SETTINGS
):
    """The sampled-data view at the scenario's ``dt``: along the scenario's trajectory, and
    as a falsification target over the region (``t`` window only).

    The reference band is the audit's: ``φ`` for ``sat``/``tanh``, ``2 K_s dt`` for ``sign``.
    Along the run, :func:`band_along` of the simulated ``s``. Over the region, one RK4 step
    of the closed loop (plant and ``d`` held over the step) from each Sobol point: the
    worst ``|s_{k+1,i}| − |s_{k,i}|`` among points outside the reference band, and how many
    points have it ``≥ 0``.
    """
    from ..sim.simulate import simulate

    res = simulate(scn, gains)
    # the audit's band for sign switching on the nominal decoupled loop: 2 K_s dt
    ref = scn.phi if scn.switching in ("sat", "tanh") else 2.0 * gains.Ks * scn.dt
    traj = band_along(res.s, ref)
    out = {"dt": scn.dt, "trajectory": traj, "region": None}
    if region.t is None:
        return out
    spec = laws.LawSpec.for_scenario(scn, gains.controller)
    pr = build_problem(region, scn, spec)
    cl = laws.closed_loop(spec)
    f = ca.Function("xdot", [cl.x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d], [cl.xdot, cl.s])
    h = scn.dt
    x, t = cl.x, cl.t
    args = [cl.p, cl.arm, cl.plant, cl.cfg, cl.d]
    method = integrator(scn.numerics.integrator)  # the compiled rollouts' integrator
    x1, _ = method.step(lambda y, tt: [f(y, tt, *args)[0]], x, t, h)
    s0 = f(x, t, *args)[1]
    s1 = f(x1, t + h, *args)[1]
    step = ca.Function("step_s", [x, t, *args], [s0, s1])
    Z = sobol(pr, settings.samples, settings.seed + 2)
    X, T, PL, D = [], [], [], []
    for k in range(Z.shape[1]):
        rec = pr.decode(Z[:, k])
        X.append(rec["q"] + rec["dq"])
        T.append(rec["t"])
        PL.append(list(rec["plant"].values()))
        D.append(rec["d"])
    N = Z.shape[1]
    ins = scn.inputs(gains, steps=0)  # the one packing (the arm's own limits included)
    S0, S1 = (
        np.array(v, float)
        for v in step.map(N)(
            np.array(X).T, np.array(T)[None, :], ins.p, ins.arm, np.array(PL).T, ins.cfg,
            np.array(D).T,
        )
    )  # fmt: skip
    band = np.array(traj["band_ref"])[:, None]
    off = np.abs(S0) > np.maximum(band, region.eps)
    inc = np.where(off, np.abs(S1) - np.abs(S0), -np.inf)
    worst = inc.max(axis=1)
    kk = inc.argmax(axis=1)
    out["region"] = {
        "points": N,
        "band_used": band.ravel().tolist(),
        "off_band_points": off.sum(axis=1).tolist(),
        "points_not_decreasing": (inc >= 0).sum(axis=1).tolist(),
        "worst_increase": [float(w) if np.isfinite(w) else None for w in worst],
        "worst_at": [pr.decode(Z[:, k]) for k in kk],
    }
    return out


# =========================================================================== replay


#: Keys a replayed counterexample must have (a record of a region report's ``--json``).
REPLAY_KEYS = ("q", "dq", "t", "plant", "d", "joint", "gains", "arm", "reaching",
               "reference_expr", "eta")  # fmt: skip


def _replay_number(key: str, v, *, lo: float | None = None, strict: bool = False) -> float:
    """A finite real number of a counterexample (``>= lo``, or ``> lo`` with ``strict``)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(f"replay: {key} must be a finite number; got {shorten(v)}")
    v = float(v)
    if lo is not None and (v <= lo if strict else v < lo):
        raise ParameterError(f"replay: {key} must be {'>' if strict else '>='} {lo:g}; got {v:g}")
    return v


def _replay_vector(key: str, v, n: int) -> np.ndarray:
    if not isinstance(v, list) or len(v) != n:
        raise ParameterError(
            f"replay: {key} must be a list of {n} numbers (one per joint); got {shorten(v)}"
        )
    return np.array([_replay_number(f"{key}[{i}]", x) for i, x in enumerate(v)], float)


def replay_record(cex: object) -> dict:
    """The fields of a counterexample record, validated one by one (the types, the joint
    count of the paper's arm, ``joint`` in ``1 … n``, the gains and parameters through
    :class:`~armsmc.params.Gains` and :class:`~armsmc.params.ArmParams`, the reference
    through the expression whitelist), as ``{q, dq, d, t, joint (0-based), gains, arm,
    plant, reaching, switching, phi, reference, eta, eps}``.

    Raises
    ------
    ParameterError
        One line naming the field, what is allowed and what was given.
    """
    from ..control.sliding import REACHING, SWITCHING

    if not isinstance(cex, dict):
        raise ParameterError(
            f"replay: a counterexample must be a JSON object; got {type(cex).__name__}"
        )
    missing = [k for k in REPLAY_KEYS if k not in cex]
    if missing:
        raise ParameterError(
            f"replay: the counterexample lacks {', '.join(missing)} (a record of a region "
            "report's region.counterexamples)"
        )
    names = ArmParams().names()
    n = ArmParams().n  # region checks run on the paper's arm
    out: dict = {}
    for key in ("arm", "plant"):
        v = cex[key]
        if not isinstance(v, dict) or set(v) != set(names):
            raise ParameterError(
                f"replay: {key} must map each of {', '.join(names)} to a number; got {shorten(v)}"
            )
        try:
            out[key] = ArmParams(**{k: _replay_number(f"{key}.{k}", v[k]) for k in names})
        except ParameterError as exc:
            raise ParameterError(f"replay: {key}: {exc}") from None
    g = cex["gains"]
    if not isinstance(g, dict) or set(g) != set(GAIN_NAMES):
        raise ParameterError(
            f"replay: gains must map each of {', '.join(GAIN_NAMES)} to a number; got {shorten(g)}"
        )
    try:
        out["gains"] = Gains("nsmc", *(_replay_number(f"gains.{k}", g[k]) for k in GAIN_NAMES), n=n)
    except ParameterError as exc:
        raise ParameterError(f"replay: {exc}") from None
    for key in ("q", "dq", "d"):
        out[key] = _replay_vector(key, cex[key], n)
    if cex["t"] is None:
        raise ParameterError(
            "replay: this counterexample has reference boxes, not a time t; "
            "replay needs the scenario's reference at a time"
        )
    out["t"] = _replay_number("t", cex["t"])
    j = cex["joint"]
    if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= n:
        raise ParameterError(
            f"replay: joint must be an integer in 1 … {n} (1-based, the arm has {n} joints); "
            f"got {shorten(j)}"
        )
    out["joint"] = j - 1
    for key, allowed, default in (("reaching", REACHING, None), ("switching", SWITCHING, "sign")):
        v = cex.get(key, default)
        if not isinstance(v, str) or v not in allowed:
            raise ParameterError(
                f"replay: {key} must be one of {', '.join(allowed)}; got {shorten(v)}"
            )
        out[key] = v
    out["phi"] = _replay_number("phi", cex.get("phi", 0.05), lo=0.0, strict=True)
    out["eta"] = _replay_number("eta", cex["eta"], lo=0.0)
    out["eps"] = _replay_number("eps", cex.get("eps", 0.0), lo=0.0)
    ref = cex["reference_expr"]
    if not isinstance(ref, list) or len(ref) != n or not all(isinstance(r, str) for r in ref):
        raise ParameterError(
            f"replay: reference_expr must be a list of {n} expressions in t; got {shorten(ref)}"
        )
    out["reference"] = tuple(ref)
    return out


def replay(cex: dict, *, eta: float | None = None) -> dict:
    """Re-evaluate one counterexample with :func:`armsmc.analysis.audit.sdot_function`.

    ``cex`` is a counterexample record of a region report (it carries ``q, dq, t, plant,
    d, joint`` and the scenario keys ``gains, arm, reaching, switching, phi, reference,
    eta``), validated field by field (:func:`replay_record`). Returns ``s, sdot, margin``
    (the margin of the record's joint) and whether it is still positive.
    """
    from .audit import sdot_function

    r = replay_record(cex)
    i = r["joint"]
    eta = r["eta"] if eta is None else _replay_number("eta", eta, lo=0.0)
    spec = laws.LawSpec("sliding", r["reaching"], r["switching"], r["reference"])
    f = sdot_function(spec)
    cfg = [r["phi"], math.inf, math.inf]
    x = np.concatenate([r["q"], r["dq"]])
    args = (r["gains"].law_vector(), r["arm"].as_vector(), r["plant"].as_vector(), cfg, r["d"])
    s, sdot, _ = (np.array(v, float).ravel() for v in f(x, r["t"], *args))
    margin = float(s[i] * sdot[i] + eta * abs(s[i]))
    return {
        "joint": i + 1,
        "s": s.tolist(),
        "sdot": sdot.tolist(),
        "margin": margin,
        "violates": bool(margin > 0 and abs(s[i]) >= r["eps"]),
    }


# =========================================================================== report


@dataclass
class RegionReport:
    name: str
    scenario: Scenario
    gains: Gains
    region: Region
    settings: Settings
    verdict: str
    cert: CertResult | None
    counterexamples: list
    problem: Problem
    min_ks: dict | None = None
    analytic: dict | None = None
    max_d: dict | None = None
    seconds: dict = field(default_factory=dict)
    sampled: dict | None = None

    def cex_dicts(self) -> list[dict]:
        base = {
            "gains": self.gains.as_dict(),
            "arm": self.scenario.arm.as_dict(),
            "reaching": self.problem.meta["reaching"],
            "switching": self.problem.meta["switching"],
            "phi": self.scenario.phi,
            "reference_expr": list(self.scenario.reference),
            "eta": self.region.eta,
            "eps": self.region.eps,
        }
        return [{**c.to_dict(), **base} for c in self.counterexamples]

    def to_dict(self) -> dict:
        fr = (
            self.cert.fractions
            if self.cert
            else {"certified": 0.0, "refuted": None, "unknown": None}
        )
        boxes = {
            k: [float(a), float(b)]
            for k, a, b in zip(self.problem.names, self.problem.lo, self.problem.hi, strict=True)
        }
        return {
            "armsmc_version": __version__,
            "name": self.name,
            "region": {
                "verdict": self.verdict,
                "certified_fraction": fr["certified"],
                "refuted_fraction": fr["refuted"],
                "unknown_fraction": fr["unknown"],
                "eta": self.region.eta,
                "eps": self.region.eps,
                "D": self.region.D,
                "boxes": boxes,
                "definition": self.region.to_dict(),
                "counterexamples": self.cex_dicts(),
                "n_boxes": self.cert.n_boxes if self.cert else 0,
                "certified_on_lifted_superset": bool(self.cert and self.cert.lifted),
                "budget": self.settings.budget,
                "min_Ks": self.min_ks,
                "analytic_Ks": self.analytic,
                "max_D": self.max_d,
                "sampled_data": self.sampled,
            },
            "gains": self.gains.as_dict(),
            "reaching": self.problem.meta["reaching"],
            "switching": self.problem.meta["switching"],
            "seconds": self.seconds,
        }

    # Rendered by armsmc.reports.region (region_markdown, write_region): a report is data.


def check_memory(problem: Problem, settings: Settings, *, sampled: bool = False) -> float:
    """Refuse (one line, :class:`armsmc.limits.LimitError`) a check whose samples, boxes
    and batches would need more memory than is available
    (:func:`armsmc.limits.region_bytes`), before any of them is allocated; returns the
    estimate in bytes."""
    from .. import limits

    work = max(problem.F.sz_w(), problem.Fs.sz_w(), problem.IJ.f.sz_w() if problem.smooth else 0)
    need = limits.region_bytes(
        problem.nz,
        problem.n,
        samples=settings.samples,
        budget=settings.budget,
        batch=settings.batch,
        work=work,
        sampled=sampled,
    )
    what = (
        f"the region check (samples = {settings.samples}, budget = {settings.budget}, "
        f"batch = {settings.batch}, {problem.nz} variables)"
    )
    return limits.check_memory(
        what, need, reduce="smaller [region.search] samples, budget or batch"
    )


def run(
    scn: Scenario,
    gains: Gains,
    region: Region,
    settings: Settings = DEFAULT_SETTINGS,
    *,
    name: str | None = None,
    answers: bool = True,
    max_d: bool = False,
    sampled: bool = False,
) -> RegionReport:
    """Falsify, certify, and (``answers``) the smallest K_s and the analytic bound;
    (``max_d``) the largest certified disturbance bound D for the given gains."""
    spec = laws.LawSpec.for_scenario(scn, gains.controller)
    problem = build_problem(region, scn, spec)
    check_memory(problem, settings, sampled=sampled)
    p = np.array(gains.law_vector(), float)
    sec = {}
    t0 = time.perf_counter()
    cex = falsify(problem, p, region, settings)
    sec["falsify"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cert = certify(problem, p, region, settings)
    sec["certify"] = time.perf_counter() - t0
    if cert.counterexample is not None and not cex:
        cex = [cert.counterexample]
    lifted = build_problem(region, scn, spec, lift=True)
    if not cex and cert.verdict == "unknown":
        # the lifted superset (q its own variable) is often easier to certify whole
        t0 = time.perf_counter()
        cl = certify(lifted, p, region, settings)
        sec["certify_lifted"] = time.perf_counter() - t0
        if cl.verdict == "certified":
            cert = replace(cl, leaves=cert.leaves)
            cert.fractions = {"certified": 1.0, "refuted": 0.0, "unknown": 0.0}
            cert.lifted = True
    verdict = "refuted" if cex else cert.verdict
    mk = an = None
    if answers and problem.meta["reaching"] != "paper":
        t0 = time.perf_counter()
        an = analytic_ks(problem, p, region, settings)
        sec["analytic_Ks"] = time.perf_counter() - t0
        if an.get("denominator") is not None:
            # no K_s can work; confirm with a counterexample at a very large K_s
            t0 = time.perf_counter()
            big = 1e6 * max(float(p[GAIN_NAMES.index("Ks")]), 1.0)
            cx = falsify(problem, _with_ks(p, big), region, settings)
            mk = {
                "Ks": None,
                "bracket": [big if cx else None, None],
                "steps": [{"Ks": big, "verdict": "refuted" if cx else "not refuted"}],
                "why": an["why"],
                "seconds": time.perf_counter() - t0,
            }
            if cx:
                mk["counterexample"] = {**cx[0].to_dict(), "Ks": big}
        else:
            hi = an.get("Ks") or float(p[GAIN_NAMES.index("Ks")])
            mk = min_ks(problem, p, region, settings, hi=max(hi, 1e-3), lifted=lifted)
        sec["min_Ks"] = mk["seconds"]
    md = None
    if max_d:
        if an is not None and an.get("denominator") is not None:
            md = {"D": None, "bracket": [None, 0.0], "steps": [], "why": an["why"], "seconds": 0}
        else:
            md = max_disturbance(lambda r: build_problem(r, scn, spec), p, region, settings)
        sec["max_D"] = md["seconds"]
    name = name or f"region-{scn.name}-{problem.meta['reaching']}"
    rep = RegionReport(
        name, scn, gains, region, settings, verdict, cert, cex, problem, mk, an, md, sec
    )
    if sampled:
        t0 = time.perf_counter()
        rep.sampled = sampled_data(scn, gains, region, settings)
        sec["sampled_data"] = time.perf_counter() - t0
    return rep
