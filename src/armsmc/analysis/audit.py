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
- :func:`~armsmc.analysis.symbolic.symbolic_audit` (the law against its intended closed loop)
  and :func:`~armsmc.analysis.symbolic.sliding_dynamics` (the dynamics on ``s = 0``), in
  :mod:`armsmc.analysis.symbolic`.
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
  every sample of the interval, ``saturation`` when it is ``≥ 0`` and some joint's applied
  torque sits on its limit at every sample, ``law`` when it is ``≥ 0`` with no torque on its
  limit (the law itself, or model mismatch), ``mixed`` otherwise
  (:func:`armsmc.analysis.conditions.cause`). Each interval also says at how many samples
  ``K_s > ‖K_v d‖∞`` held (the condition that makes ``decoupled`` + ``sign`` reach despite
  ``d``) and, under a torque limit, which joints sat on it.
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

import casadi as ca
import numpy as np

from .. import __version__
from ..control import laws
from ..control.scenario import PAPER, PRESETS, Gains, Scenario, lqr_gains
from ..errors import ParameterError
from ..io import jsonable as _jsonable
from ..params import arm_source_note
from ..sim.simulate import SimResult, simulate
from . import conditions
from .symbolic import sliding_dynamics, symbolic_audit

#: Version of the JSON schema written by :meth:`AuditReport.to_dict`.
SCHEMA = 1
#: The sign band is this many times the switching term's largest one-step change of ``s``.
BAND_FACTOR = conditions.BAND_FACTOR
#: What a violation put on saturation means (in the verdict's reasons).
SATURATED = "; saturation: a torque sat on its limit, so the plant did not get the law's torque"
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
    :func:`armsmc.text.num` with an ASCII minus before ∞, and the JSON string
    ``"inf"`` read as ∞."""
    from ..text import num

    return num("∞" if isinstance(x, str) and x == "inf" else x, digits, neg_inf="-∞")


_intervals = conditions.intervals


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
    if gains.family.law.options:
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
    g = spec.law_object.unpack(cl.p)
    sdot = g["kp"] * de_dt + g["kd"] * dde
    if "gamma" in g:  # the NSMC surface: its term's analytic derivative
        sdot = sdot + g["gamma"] * g["mu"] * ca.fabs(cl.e) ** (g["mu"] - 1) * de_dt
    out = laws.control(spec, cl.x, cl.ref, cl.p, cl.arm, cl.cfg, cl.xc, parts=True)
    sw = g["kd"] * laws.solve_spd(laws.arm_sx(cl.x, cl.plant, spec.arm).B, out.tau_s)
    x = ca.vertcat(cl.x, cl.xc)  # (q, q̇) and the law's own states
    return ca.Function(
        "armsmc_sdot",
        [x, cl.t, cl.p, cl.arm, cl.plant, cl.cfg, cl.d],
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
    ins = scn.inputs(gains, steps=0)  # the one packing of the compiled inputs
    args = (ins.p, ins.arm, ins.plant, ins.cfg)
    out = {"t": res.t[:n], "d": d[:n], "e": res.e[:n], "de": res.de[:n]}
    if n == 0:
        z = np.zeros((0, scn.n))
        out.update(s=z, sdot=z, sdot_switch=z, sdot_nominal=z)
        return out
    F = f.map(n)
    xs = res.x if res.xc is None else np.hstack([res.x, res.xc])
    X, T = xs[:n].T, res.t[None, :n]
    s, sdot, sw = (np.array(v, float).T for v in F(X, T, *args, d[:n].T))
    _, sdot0, _ = (np.array(v, float).T for v in F(X, T, *args, np.zeros((scn.n, n))))
    out.update(s=s, sdot=sdot, sdot_switch=sw, sdot_nominal=sdot0)
    return out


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
                    "reaching": scn.reaching if g.family.law.options else None,
                    "switching": scn.switching if g.family.law.options else None,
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
            "arm_note": arm_source_note(scn.arm),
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
            "torque_limit": list(scn.effective_torque_limit)
            if scn.effective_torque_limit
            else None,
            "phi": scn.phi,
            "gains": g.as_dict(),
            "sdot": "exact: ∂s/∂x·ẋ + ∂s/∂t by CasADi, ẋ the closed loop's with the plant, "
            "the torque limit and the step's held disturbance",
            "band_rule": self.figures["band_rule"],
            "norms": "on the surface: ‖s‖∞ ≤ band; η = min −V̇/‖s‖₂ (Euclidean); "
            "η_c = min −sign(s_i)ṡ_i over off-band components",
        }

    # Rendered by armsmc.reports.audit (report_markdown, plot_report, write_report): a
    # report is data; the renderer sits above it and takes it.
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
    sat = sig.get("sat")
    for i0, i1 in idx:
        sl = slice(i0, i1 + 1)
        n = i1 - i0 + 1
        row = {
            "t_start": float(t[i0]),
            "t_end": float(t[i1]),
            "n_samples": n,
            "worst_vdot": float(np.max(Vdot[sl])),
            "max_s_inf": float(np.max(np.abs(s[sl]))),
            "max_Kvd_inf": float(np.max(Kvd[sl])),
            "cause": conditions.cause(V0[sl], None if sat is None else sat[sl]),
        }
        if sat is not None:  # only with a torque limit (committed reports have none)
            row["saturated_joints"] = [int(j) + 1 for j in np.flatnonzero(sat[sl].any(axis=0))]
        if Ks is not None:
            row["n_Ks_gt_Kvd"] = int(np.sum(Ks > Kvd[sl]))
        if kind == "band_exit":
            row.pop("worst_vdot")
        rows.append(row)
    return rows


def _condition(res: SimResult, band: float | None) -> tuple[dict, conditions.Condition]:
    """The trajectory's exact signals at the audited samples (the control instants of a
    sampled-data controller, else every sample) and the condition its family is held to."""
    raw = trajectory_signals(res)
    kind = conditions.kind_of(res.scenario, res.gains)
    if kind == "stsmc":
        cond = conditions.stsmc(raw, res, band)
    elif kind == "sampled":
        cond = conditions.sampled(raw, res, band)
    else:
        cond = conditions.reaching(raw, res.scenario, res.gains, band)
    at = np.searchsorted(raw["t"], cond.t)  # the audited samples among the recorded ones
    raw = {k: (v[at] if k in ("t", "d", "e", "de", "sdot_switch", "sdot_nominal") else v)
           for k, v in raw.items()}  # fmt: skip
    raw["sat"] = conditions.on_limit(res, at)
    return raw, cond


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
    from ..text import finite_or_none

    t0 = time.perf_counter()
    scn, gains = res.scenario, res.gains
    if band is not None:
        band = float(band)
        if not math.isfinite(band) or band <= 0:
            raise ParameterError(f"--band must be a positive number; got {band!r}")
    name = check_name(name) if name is not None else default_name(scn, gains)
    raw, cond = _condition(res, band)
    kind = cond.kind
    m = len(cond.t)
    s, sdot, sw = cond.s, cond.sdot, raw["sdot_switch"]
    V, Vdot = cond.V, cond.Vdot
    Vdot0 = cond.Vdot_nominal if cond.Vdot_nominal is not None else np.full(m, np.nan)
    Kv = gains.family.surface_gains(gains)[1]
    Kvd = np.max(np.abs(raw["d"] * Kv), axis=1) if m else np.zeros(0)
    band, rule = cond.band, cond.rule
    reaching, on, viol, exits = _reaching(cond.t, s, sdot, Vdot, band)

    sig = dict(t=raw["t"], Vdot=Vdot, Vdot_nominal=Vdot0, Kvd_inf=Kvd, s=s, sat=raw["sat"])
    Ks = float(gains.Ks) if kind == "reaching" else None
    violations = _interval_rows(_intervals(viol), sig, Ks, "violation")
    band_exits = _interval_rows(_intervals(exits), sig, Ks, "band_exit")
    figures = {
        "n_samples": len(res.t),
        "n_audited": m,
        "t_audited_end": float(raw["t"][-1]) if m else None,
        "condition": kind,
        "condition_text": cond.text,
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
    by cause (``saturation`` only under a torque limit)."""
    m, limited = len(Kvd), scn.effective_torque_limit is not None
    dist = {"noise_std": scn.noise_std, "seed": scn.seed}
    if m:
        dist["max_Kvd_inf"] = float(np.max(Kvd))
    if Ks is not None and m:
        ok = Ks > Kvd
        dist["fraction_Ks_gt_Kvd"] = float(np.mean(ok))
        dist["violation_samples_Ks_gt_Kvd"] = int(np.sum(viol & ok))
        dist["violation_samples_Ks_le_Kvd"] = int(np.sum(viol & ~ok))
    kinds = ("law", "disturbance", "mixed", "unknown") + ("saturation",) * limited
    causes = {c: sum(r["n_samples"] for r in violations if r["cause"] == c)
              for c in kinds}  # fmt: skip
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
    if f["condition"] == "none":
        if not res.diverged:
            verdict = NOT_APPLICABLE
        reasons.append(
            f"{gains.controller} has no sliding surface and no reaching law: the reaching "
            "condition does not apply; the figures audit s = K_p e + K_d ė for information only"
        )
        return verdict, reasons
    n_off, t_reach = f["n_off_surface"], f["t_reach"]
    quantity = conditions.QUANTITY[f["condition"]]
    where = "control instants" if f["condition"] == "sampled" else "samples"
    if f["condition"] != "reaching":
        reasons.append(f"the condition checked: {conditions.TEXT[f['condition']]}")
    if violations:
        first = violations[0]
        causes = f["disturbance"]["violation_samples_by_cause"]
        causes_txt = ", ".join(f"{k} {v}" for k, v in causes.items() if v)
        reasons.append(
            f"{quantity} ≥ 0 at {f['n_violation_samples']} of {n_off} off-surface {where} in "
            f"{len(violations)} interval(s), the first from t = {fmt(first['t_start'])} s "
            f"(samples by cause: {causes_txt})" + (SATURATED if causes.get("saturation") else "")
        )
    elif n_off and f["condition"] == "reaching":
        reasons.append(
            f"V̇ = sᵀṡ < 0 at every one of the {n_off} off-surface samples "
            f"(η = {fmt(f['eta'])}, η_c = {fmt(f['eta_componentwise'])})"
        )
    elif n_off:
        reasons.append(f"{quantity} < 0 at every one of the {n_off} off-surface {where}")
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
            + (
                " (informational: V_i still decreases wherever it is defined off the band, "
                "so the exits are the integrator's, not the law's)"
                if f["condition"] == "stsmc" and not violations
                else ""
            )
        )
        if f["condition"] == "stsmc" and not violations:
            band_exits = []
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
    from ..control.scenario import preset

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
