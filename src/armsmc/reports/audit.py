"""The Lyapunov audit's Markdown pages and figures, rendered from its result objects.

:func:`report_markdown` and :func:`write_report` render one
:class:`~armsmc.analysis.audit.AuditReport` (``<name>.md``, ``<name>.json`` and the PNGs of
:func:`lyapunov_figure` and :func:`phase_figure`); :func:`render_table1` and
:func:`write_table1` the committed ``reports/audit/`` (the reports and the index
``README.md``/``index.json``); :func:`check_files` compares fresh texts with committed
ones (:func:`json_differences`, :func:`text_differences`). The computation is in
:mod:`armsmc.analysis.audit`.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from ..analysis.audit import (
    AuditReport,
    fmt,
    index_json,
    preset_name,
    symbolic_table,
    table1_reports,
    verdict_note,
)
from ..analysis.symbolic import SYMBOLIC_TOL
from ..io import atomic_write_text, derived_output

#: At most this many intervals are listed in the Markdown (all are in the JSON).
MD_MAX_INTERVALS = 20


# =========================================================================== one report


def write_report(rep: AuditReport, out_dir: str | Path = "runs/audit", *,
                 plots: bool = True) -> list[Path]:  # fmt: skip
    """Write ``<name>.md``, ``<name>.json`` and the PNGs into ``out_dir`` (atomically;
    every path is checked first, :func:`armsmc.io.derived_output`: inside ``out_dir``, never
    a symbolic link, so nothing is written when one of them cannot be)."""
    out_dir = Path(out_dir)
    md, js = (
        derived_output(out_dir, f"{rep.name}{x}", what="the report") for x in (".md", ".json")
    )
    if plots:
        _figure_paths(rep, out_dir)
    paths = []
    if plots:
        paths += plot_report(rep, out_dir)
    paths.append(atomic_write_text(md, report_markdown(rep), follow_links=False))
    text = json.dumps(rep.to_dict(), indent=2, ensure_ascii=False, allow_nan=False)
    paths.append(atomic_write_text(js, text + "\n", follow_links=False))
    return paths


def _figure_paths(rep: AuditReport, out_dir: str | Path) -> tuple[Path, Path]:
    """``<name>-lyapunov.png`` and ``<name>-phase.png`` in ``out_dir``, checked."""
    return tuple(
        derived_output(out_dir, f"{rep.name}-{k}.png", what="the report's figure")
        for k in ("lyapunov", "phase")
    )


def plot_report(rep: AuditReport, out_dir: str | Path) -> list[Path]:
    """``<name>-lyapunov.png`` (s, V, V̇ with violations shaded) and ``<name>-phase.png``
    (paths armsmc names: never a symbolic link)."""
    lyap, phase = _figure_paths(rep, out_dir)
    return [plot_lyapunov(rep, lyap, follow_links=False),
            plot_phase(rep, phase, follow_links=False)]  # fmt: skip


# =========================================================================== figures


def _plt():
    from .figures import _plt as plt

    return plt()


def _shade(ax, t, mask, color, label, alpha=0.25):
    if mask.any():
        ax.fill_between(t, 0, 1, where=mask, color=color, alpha=alpha, lw=0, step="mid",
                        transform=ax.get_xaxis_transform(), label=label)  # fmt: skip


def plot_lyapunov(rep: AuditReport, path: Path, *, follow_links: bool = True) -> Path:
    """Write :func:`lyapunov_figure` of ``rep`` as PNG; returns the path."""
    from .figures import save_figure

    return save_figure(lyapunov_figure(rep), path, follow_links=follow_links)


def lyapunov_figure(rep: AuditReport):
    """``s₁(t)``, ``s₂(t)`` (symlog, ± band), ``V(t)`` (log) and ``V̇(t)`` (symlog), with
    violations shaded red and band exits orange; units on every axis (``k_d`` taken as
    dimensionless, see :data:`armsmc.reports.figures.UNIT_NOTE`). Returns the figure."""
    from .figures import S_UNIT, UNIT_NOTE, V_UNIT, VDOT_UNIT, symlog_axis, titled_layout

    plt = _plt()
    sg = rep.signals
    band = rep.figures["band"]
    band = float(band) if band is not None and math.isfinite(band) else 0.0  # extreme gains
    nj = sg.s.shape[1]
    fig, ax = plt.subplots(nj + 2, 1, figsize=(9, 2.5 * (nj + 2)), sharex=True)
    t = sg.t
    for j in range(nj):
        a = ax[j]
        a.plot(t, sg.s[:, j], lw=0.9)
        if band > 0:
            a.axhline(band, color="k", ls=":", lw=0.8, label=f"± band {band:.3g} {S_UNIT}")
            a.axhline(-band, color="k", ls=":", lw=0.8)
        smax = float(np.nanmax(np.abs(sg.s[:, j]), initial=1.0))
        lin = band if band > 0 else max(1e-9, 1e-6 * smax)
        top = 2.0 * max(smax if np.isfinite(smax) else 1.0, band, lin)
        symlog_axis(a, lin, top)  # symmetric: 0 and the band in the middle
        a.set_ylabel(f"s{j + 1} [{S_UNIT}]")
    av_, avd = ax[nj], ax[nj + 1]
    av_.plot(t, np.maximum(sg.V, 1e-300), lw=0.9)
    av_.set_yscale("log")
    av_.set_ylabel(f"V = ½ sᵀs [{V_UNIT}]")
    avd.plot(t, sg.Vdot, lw=0.9, label="V̇ = sᵀṡ")
    if rep.sim.scenario.noise_std > 0:
        avd.plot(t, sg.Vdot_nominal, lw=0.7, alpha=0.7, label="V̇ with d = 0")
    av = np.abs(sg.Vdot)
    vmax = float(np.max(av[np.isfinite(av)], initial=1.0))  # V̇ may overflow to inf
    symlog_axis(avd, max(1e-9, 1e-4 * vmax), 2.0 * vmax)
    avd.axhline(0, color="k", lw=0.6)
    avd.set_ylabel(f"V̇ [{VDOT_UNIT}]")
    avd.set_xlabel("t [s]")
    for a in ax:
        _shade(a, t, sg.violation, "red", "violation (V̇ ≥ 0 off the surface)")
        _shade(a, t, sg.band_exit, "orange", "band exit")
        _shade(a, t, sg.on, "green", "on the surface (‖s‖∞ ≤ band)", alpha=0.08)
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    fig.text(0.99, 0.003, UNIT_NOTE, ha="right", va="bottom", fontsize=7, color="0.35")
    titled_layout(fig, f"{rep.name}: {rep.verdict.upper()}", bottom=0.015)
    return fig


def plot_phase(rep: AuditReport, path: Path, *, follow_links: bool = True) -> Path:
    """Write :func:`phase_figure` of ``rep`` as PNG; returns the path."""
    from .figures import save_figure

    return save_figure(phase_figure(rep), path, follow_links=follow_links)


def phase_figure(rep: AuditReport):
    """Phase portrait ``(e, ė)`` per joint with the sliding line (curve, for NSMC)."""
    plt = _plt()
    sg = rep.signals
    g = rep.sim.gains
    nj = sg.e.shape[1]
    fig, ax = plt.subplots(1, nj, figsize=(5 * nj, 4.5), squeeze=False)
    ax = ax[0]
    for j in range(nj):
        a = ax[j]
        e, de = sg.e[:, j], sg.de[:, j]
        a.plot(e, de, lw=0.9, label="trajectory")
        if len(e):
            a.plot(e[0], de[0], "o", color="C2", label="start")
            a.plot(e[-1], de[-1], "s", color="C3", label="end")
        if g.family.has_surface and len(e):
            Ke, Kv, gamma, mu = g.family.surface_gains(g)
            kp, kd = Ke[j], Kv[j]
            lo, hi = min(float(np.min(e)), 0.0), max(float(np.max(e)), 0.0)
            span = max(hi - lo, 1e-6)
            ee = np.linspace(lo - 0.05 * span, hi + 0.05 * span, 400)
            line = -(kp * ee + gamma * np.sign(ee) * np.abs(ee) ** mu) / kd
            ylo, yhi = float(np.min(de)), float(np.max(de))
            pad = 0.1 * max(yhi - ylo, 1e-6)
            a.plot(ee, line, "k--", lw=1, label="s = 0")
            a.set_ylim(ylo - pad, yhi + pad)
        a.set_xlabel(f"e{j + 1} [rad]")
        a.set_ylabel(f"ė{j + 1} [rad/s]")
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=7)
    from .figures import titled_layout

    titled_layout(fig, f"{rep.name}: phase portrait")
    return fig


# =========================================================================== Markdown


def report_markdown(rep: AuditReport) -> str:
    """The report of ``rep``: verdict first, figures, disturbance margin, intervals,
    symbolic audit, sliding phase, plots and assumptions."""
    sliding = rep.figures.get("condition", "reaching") == "reaching"
    L = _header_lines(rep)
    L += _figure_lines(rep.figures, sliding)
    L += _disturbance_lines(rep, sliding)
    L += ["## Violations" if sliding else "## Intervals with V̇ ≥ 0 (informational)", ""]
    L += _interval_table(rep.violations, sliding, vdot=True)
    L += ["## Band exits after reaching", ""]
    L += _interval_table(rep.band_exits, sliding, vdot=False)
    L += ["## Symbolic audit", ""]
    L += _symbolic_lines(rep.symbolic)
    L += _sliding_lines(rep.sliding)
    L += ["## Plots", "",
          f"![s, V and V̇ with violations shaded]({rep.name}-lyapunov.png)", "",
          f"![phase portrait]({rep.name}-phase.png)", ""]  # fmt: skip
    L += _assumption_lines(rep, sliding)
    return "\n".join(L)


def _header_lines(rep: AuditReport) -> list[str]:
    scn, g = rep.sim.scenario, rep.sim.gains
    title = f"{preset_name(g) or g.controller}"
    if g.family.law.options:
        title += f", {scn.reaching} reaching, {scn.switching} switching"
    L = [f"# Lyapunov audit: {title}", ""]
    note = verdict_note(rep)
    L.append(f"**Verdict: {rep.verdict.upper()}**" + (f" — {note}" if note else ""))
    L.append("")
    for r in rep.reasons:
        L.append(f"- {r}")
    L += ["", "Regenerate with `armsmc audit` (see *Assumptions* for the scenario).", ""]
    return L


def _figure_lines(f: dict, sliding: bool) -> list[str]:
    frac = f["fraction_vdot_negative"]
    rows = [
        ("audited samples", f"{f['n_audited']} of {f['n_samples']} "
         f"(t ∈ [0, {fmt(f['t_audited_end'])}] s)"),
        ("band (on the surface: ‖s‖∞ ≤ band)", f"{fmt(f['band'])} — {f['band_rule']}"),
        ("off-surface samples", str(f["n_off_surface"])),
        ("off-surface samples with V̇ < 0",
         "—" if frac is None else f"{fmt(100 * frac)} % ({f['n_off_vdot_negative']})"),
        ("worst (largest) off-surface V̇", f"{fmt(f['worst_vdot'])} at t = "
         f"{fmt(f['t_worst_vdot'])} s"),
        ("η = min −V̇/‖s‖₂ (Euclidean)", fmt(f["eta"])),
        ("η_c = min −sign(s_i) ṡ_i (componentwise)", fmt(f["eta_componentwise"])),
        ("s(0); ‖s(0)‖∞", f"({', '.join(fmt(v) for v in f['s0'])}); {fmt(f['s0_inf'])}"),
        ("reaching-time bound ‖s(0)‖∞/η_c", _seconds(f["t_reach_bound_inf"], "η_c ≤ 0")),
        ("reaching-time bound ‖s(0)‖₂/η", _seconds(f["t_reach_bound_l2"], "η ≤ 0")),
        ("surface reached at", "not within the audited samples" if not f["reached"] else
         f"t = {fmt(f['t_reach'])} s (" + ", ".join(
             f"joint {j + 1}: {fmt(v)} s" for j, v in enumerate(f["t_reach_joint"])) + ")"),
        ("stays in the band afterwards", {None: "—", True: "yes", False:
         f"no ({f['n_band_exit_samples']} samples outside)"}[f["stays_in_band"]]),
        ("violation intervals (samples)", f"{f['n_violations']} ({f['n_violation_samples']})"),
        ("diverged", "no" if not f["diverged"] else f"yes, at t = {fmt(f['t_diverged'])} s"),
        ("J (eq. 27)", fmt(f["J"], 6)),
    ]  # fmt: skip
    L = ["## Figures", "", "| figure | value |", "|---|---|"]
    L += [f"| {a} | {b} |" for a, b in rows]
    L.append("")
    if not sliding:
        L += ["These figures are informational: the controller has no sliding surface.", ""]
    return L


def _disturbance_lines(rep: AuditReport, sliding: bool) -> list[str]:
    scn, g = rep.sim.scenario, rep.sim.gains
    dist = rep.figures["disturbance"]
    L = ["## Disturbance margin", ""]
    if scn.noise_std == 0:
        L.append("No disturbance (σ = 0): every violation is the law's (or the model's).")
    else:
        L.append(f"σ = {fmt(scn.noise_std)} (seed {scn.seed}); max ‖K_v d‖∞ = "
                 f"{fmt(dist.get('max_Kvd_inf'))}.")  # fmt: skip
        if sliding:
            L.append(
                f"K_s = {fmt(g.Ks)} > ‖K_v d‖∞ at {fmt(100 * dist['fraction_Ks_gt_Kvd'])} % "
                f"of the samples; at violations it held at {dist['violation_samples_Ks_gt_Kvd']}"
                f" and failed at {dist['violation_samples_Ks_le_Kvd']} samples."
            )
    by = dist["violation_samples_by_cause"]
    sat = "saturation" in by  # under a torque limit only
    L += [
        "",
        "Violation samples by cause (V̇ with d = 0 negative → disturbance; ≥ 0 → "
        + ("saturation when a torque sits on its limit, else law): " if sat else "law): ")
        + f"law {by['law']}, disturbance {by['disturbance']}, mixed {by['mixed']}"
        + (f", saturation {by['saturation']}." if sat else "."),
        "",
    ]
    return L


def _assumption_lines(rep: AuditReport, sliding: bool) -> list[str]:
    scn = rep.sim.scenario
    a = rep.assumptions()
    arm = ", ".join(f"{k} = {fmt(v)}" for k, v in a["arm"].items())
    plant = ", ".join(f"{k} = {fmt(v)}" for k, v in a["plant"].items())
    gains = ", ".join(f"{k} = {fmt(v, 8)}" for k, v in a["gains"].items())
    law_txt = ""
    if sliding:
        law_txt = f", reaching {scn.reaching}, switching {scn.switching}"
        if scn.switching != "sign":
            law_txt += f", φ = {fmt(scn.phi)}"
    lim = "none" if a["torque_limit"] is None else ", ".join(fmt(x) for x in a["torque_limit"])
    return [
        "## Assumptions",
        "",
        f"- arm (controller's nominal model): {arm} — {a['arm_note']}",
        f"- plant: {plant}" + (" (model mismatch)" if a["model_mismatch"] else " (= nominal)"),
        f"- law: {rep.spec.law}{law_txt}",
        f"- gains: {gains}",
        f"- reference q_d = ({_reference_text(scn)}); q(0) = "
        f"({', '.join(fmt(v, 6) for v in a['q0'])}), q̇(0) = "
        f"({', '.join(fmt(v) for v in a['dq0'])})",
        f"- T = {fmt(a['horizon'])} s, dt = {fmt(a['dt'])} s, {a['integrator']}",
        f"- disturbance σ = {fmt(a['noise_std'])}, seed {a['seed']}; torque limit: {lim}",
        f"- ṡ: {a['sdot']}",
        f"- band: {a['band_rule']}",
        f"- norms: {a['norms']}",
        "- verdict: fail on divergence, on any off-surface sample with V̇ ≥ 0, or on leaving "
        "the band after first reaching it; a surface not reached within T is not a failure "
        "of the reaching condition (the bound says when it would be reached)",
        f"- scenario '{a['scenario']}', digest {a['scenario_digest']}",
        "",
    ]


def _reference_text(scn) -> str:
    """The references as the report shows them: the expressions, or a table's spline by
    its file and digest."""
    table = getattr(scn.reference[0], "table", None)
    if table is None:
        return ", ".join(scn.reference)
    return f"the {table.interpolation} spline of {table.path} (sha256 {table.digest[:16]})"


def _seconds(x, why: str) -> str:
    return f"— ({why})" if x is None else f"{fmt(x)} s"


def _interval_table(rows: list[dict], sliding: bool, *, vdot: bool) -> list[str]:
    if not rows:
        return ["None.", ""]
    head = "| # | t start [s] | t end [s] | samples |"
    sep = "|---|---|---|---|"
    if vdot:
        head += " worst V̇ |"
        sep += "---|"
    head += " max ‖s‖∞ | max ‖K_v d‖∞ |"
    sep += "---|---|"
    if sliding:
        head += " K_s > ‖K_v d‖∞ at |"
        sep += "---|"
    head += " cause |"
    sep += "---|"
    out = [head, sep]
    for i, r in enumerate(rows[:MD_MAX_INTERVALS]):
        line = f"| {i + 1} | {fmt(r['t_start'])} | {fmt(r['t_end'])} | {r['n_samples']} |"
        if vdot:
            line += f" {fmt(r['worst_vdot'])} |"
        line += f" {fmt(r['max_s_inf'])} | {fmt(r['max_Kvd_inf'])} |"
        if sliding:
            line += f" {r['n_Ks_gt_Kvd']} of {r['n_samples']} |"
        on = r.get("saturated_joints")
        line += f" {r['cause']}" + (f" (on the limit: joint {', '.join(map(str, on))})"
                                    if on else "") + " |"  # fmt: skip
        out.append(line)
    if len(rows) > MD_MAX_INTERVALS:
        out.append("")
        out.append(f"… and {len(rows) - MD_MAX_INTERVALS} more intervals (all are in the JSON).")
    out.append("")
    return out


def _symbolic_lines(sym: dict) -> list[str]:
    if not sym:
        return ["Not run.", ""]
    if not sym["applicable"]:
        return [f"Not applicable: {sym['note']}", ""]
    verdict = "passes" if sym["passed"] else "FAILS"
    out = [
        f"The law {verdict}: CasADi evaluation of the closed loop at {sym['n_points']} random "
        f"points (seed {sym['seed']}; {sym['points']}) against an independent NumPy/SymPy "
        f"evaluation of the intended form; error relative to the cancellation scale "
        f"1 + Σ|∂s/∂x·ẋ| + |∂s/∂t|, tolerance {sym['tolerance']:g}.",
        "",
        "| check | intended form | max relative error | result |",
        "|---|---|---|---|",
    ]
    for c in sym["checks"]:
        res = "pass" if c["passed"] else "FAIL"
        out.append(f"| {c['name']} | {c['form']} | {c['max_rel_error']:.2e} | {res} |")
    out.append("")
    if sym.get("vdot_form"):
        out.append(f"- {sym['vdot_form']}.")
    if sym.get("fraction_vdot_negative") is not None:
        out.append(
            f"- sᵀṡ (d = 0) is negative at {fmt(100 * sym['fraction_vdot_negative'])} % of "
            "the random points" + ("" if sym["sign_definite"] else " — not sign-definite") + "."
        )
    if sym.get("note"):
        out.append(f"- {sym['note']}")
    out.append("")
    return out


def _sliding_lines(sld: dict) -> list[str]:
    if not sld["applicable"]:
        return ["## Sliding-phase dynamics", "", f"Not applicable: {sld['note']}", ""]
    if sld["kind"] != "sliding phase":
        return _error_dynamics_lines(sld)
    out = [
        "## Sliding-phase dynamics",
        "",
        "On s = 0 each joint obeys k_d ė + k_p e + γ sig(e)^μ = 0 (python-control: "
        "`control.tf`, `control.poles`, `control.step_info`, 2 % settling). For μ > 1 the "
        "γ term vanishes to first order at e = 0: the linearisation holds only for small "
        "|e|, so the local rate at |e(0)| and the time of the nonlinear scalar ODE "
        "(integrated) from |e(0)| to 2 % of it are given too.",
        "",
        "| joint | equation | model | pole [1/s] | time constant [s] | settling time [s] "
        "| \\|e(0)\\| | rate at \\|e(0)\\| [1/s] | nonlinear time to 2 % [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for j in sld["joints"]:
        out.append(
            f"| {j['joint']} | {j['equation']} | {j['kind']} | {fmt(j['pole'])} | "
            f"{fmt(j['time_constant'])} | {fmt(j['settling_time'])} | {fmt(j['e0'])} | "
            f"{fmt(j['rate_at_e0'])} | {fmt(j['time_to_2pct_from_e0'])} |"
        )
    out.append("")
    return out


def _error_dynamics_lines(sld: dict) -> list[str]:
    out = [
        "## Error dynamics (no sliding phase)",
        "",
        "Computed torque has no sliding surface; on the nominal model its error obeys the "
        "linear system below exactly (python-control `control.ss`, `control.poles`, "
        "`control.step_info`, 2 % settling).",
        "",
        "| joint | equation | poles [1/s] | ω_n [rad/s] | damping | settling time [s] "
        "| overshoot [%] |",
        "|---|---|---|---|---|---|---|",
    ]
    for j in sld["joints"]:
        poles = ", ".join(f"{fmt(r)}{'+' if i >= 0 else '-'}{fmt(abs(i))}j"
                          for r, i in j["poles"])  # fmt: skip
        out.append(
            f"| {j['joint']} | {j['equation']} | {poles} | {fmt(j['natural_frequency'])} | "
            f"{fmt(j['damping'])} | {fmt(j['settling_time'])} | "
            f"{fmt(j['overshoot_percent'])} |"
        )
    out.append("")
    return out


# =========================================================================== Table 1 set


def index_markdown(reports: list[AuditReport], symbolic_rows: list[dict]) -> str:
    """``reports/audit/README.md``: one row per report and the symbolic audit of every law."""
    L = [
        "# Lyapunov reaching-condition audits",
        "",
        "Table 1's presets (and the PD, SMC and computed-torque/LQR baselines) under the "
        "paper scenario ([docs/assumptions.md](../../docs/assumptions.md): T = 10 s, "
        "dt = 1 ms, sign switching, no disturbance, assumed arm parameters), plus NSMC-EGWO "
        "under the `torque` and `paper` (eq. 22 as printed) reaching laws. Generated by "
        "`armsmc audit --table1 --out-dir reports/audit`; `armsmc audit --table1 --check` "
        "exits 1 when these files differ from a fresh run.",
        "",
        "Definitions (band, norms, causes, verdict): see any report's *Assumptions* and the "
        "docstring of `armsmc.analysis.audit`.",
        "",
        "| report | controller | reaching | verdict | off-surface V̇ < 0 | worst V̇ | η | "
        "surface reached [s] | bound ‖s(0)‖∞/η_c [s] | violations | J |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    L += _index_rows(reports)
    L += _symbolic_index_lines(symbolic_rows)
    return "\n".join(L)


def _index_rows(reports: list[AuditReport]) -> list[str]:
    L = []
    for r in reports:
        s = r.summary()
        frac = s["fraction_vdot_negative"]
        frac = "—" if frac is None else f"{fmt(100 * frac)} %"
        reach = fmt(s["t_reach"]) if s["t_reach"] is not None else "not within T"
        verdict = s["verdict"] + (" (diverged)" if s["diverged"] else "")
        L.append(
            f"| [{s['name']}]({s['name']}.md) | {s['controller']} | {s['reaching'] or '—'} | "
            f"{verdict} | {frac} | {fmt(s['worst_vdot'])} | {fmt(s['eta'])} | {reach} | "
            f"{fmt(s['t_reach_bound_inf'])} | {s['n_violations']} | {fmt(s['J'], 6)} |"
        )
    return L


def _symbolic_index_lines(symbolic_rows: list[dict]) -> list[str]:
    L = [
        "",
        "## Symbolic audit of every law",
        "",
        f"CasADi evaluation at random points ({symbolic_rows[0]['points']}) against an "
        "independent NumPy/SymPy evaluation of the intended closed loop; tolerance "
        f"{SYMBOLIC_TOL:g} relative to the cancellation scale.",
        "",
        "| law | reaching | switching | intended form | max relative error | result | "
        "sᵀṡ < 0 at (d = 0) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in symbolic_rows:
        err = max(c["max_rel_error"] for c in r["checks"])
        res = "pass" if r["passed"] else "FAIL"
        fr = r["fraction_vdot_negative"]
        fr = "—" if fr is None else f"{fmt(100 * fr)} % of points"
        L.append(
            f"| {r['law']} | {r['reaching'] or '—'} | {r['switching'] or '—'} | "
            f"{r['sdot_form']} | {err:.2e} | {res} | {fr} |"
        )
    L.append("")
    return L


def render_table1(*, backend: str = "auto") -> tuple[list[AuditReport], dict[str, str]]:
    """Run the Table 1 set; return the reports and the text files ``{name: text}`` (the
    reports' ``.md``/``.json`` and the index ``README.md``/``index.json``)."""
    reports = table1_reports(backend=backend)
    sym = symbolic_table()
    files: dict[str, str] = {}
    for r in reports:
        files[f"{r.name}.md"] = report_markdown(r)
        files[f"{r.name}.json"] = dump_json(r.to_dict())
    files["README.md"] = index_markdown(reports, sym)
    files["index.json"] = dump_json(index_json(reports, sym))
    return reports, files


def dump_json(obj: dict) -> str:
    """``obj`` as the committed JSON text (indented, UTF-8, a final newline)."""
    return json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def write_table1(out_dir: str | Path = "reports/audit", *, backend: str = "auto"):
    """Regenerate the committed reports (text files and PNGs) into ``out_dir``."""
    out_dir = Path(out_dir)
    reports, files = render_table1(backend=backend)
    targets = {f: derived_output(out_dir, f, what="the report") for f in files}
    for r in reports:
        _figure_paths(r, out_dir)
    paths = []
    for r in reports:
        paths += plot_report(r, out_dir)
    for fname, text in files.items():
        paths.append(atomic_write_text(targets[fname], text, follow_links=False))
    return reports, paths


# =========================================================================== --check

#: JSON keys whose values are machine-dependent and never compared.
IGNORED_KEYS = frozenset({"run"})
CHECK_RTOL, CHECK_ATOL = 1e-6, 1e-9
_NUM_RE = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _close(a: float, b: float, rtol: float, atol: float) -> bool:
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def json_differences(old: object, new: object, *, where: str = "", rtol: float = CHECK_RTOL,
                     atol: float = CHECK_ATOL) -> list[str]:  # fmt: skip
    """Where two JSON documents differ: numbers within ``rtol``/``atol`` count as equal and
    the keys in :data:`IGNORED_KEYS` are skipped."""
    num = (int, float)
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            if k in IGNORED_KEYS:
                continue
            if k not in old or k not in new:
                out.append(f"{where}.{k}: only in {'new' if k in new else 'committed'}")
                continue
            out += json_differences(old[k], new[k], where=f"{where}.{k}", rtol=rtol, atol=atol)
        return out
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return [f"{where}: length {len(old)} != {len(new)}"]
        out = []
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            out += json_differences(a, b, where=f"{where}[{i}]", rtol=rtol, atol=atol)
        return out
    if isinstance(old, bool) or isinstance(new, bool):
        return [] if old == new else [f"{where}: {old!r} != {new!r}"]
    if isinstance(old, num) and isinstance(new, num):
        return [] if _close(float(old), float(new), rtol, atol) else [f"{where}: {old} != {new}"]
    return [] if old == new else [f"{where}: {old!r} != {new!r}"]


def text_differences(old: str, new: str, *, rtol: float = 2e-3) -> list[str]:
    """Where two Markdown texts differ: the words must match exactly, the numbers within
    ``rtol`` (the reports print 4 significant digits, so rounding may move the last one)."""
    out = []
    a, b = old.splitlines(), new.splitlines()
    if len(a) != len(b):
        return [f"{len(a)} lines != {len(b)} lines"]
    for i, (la, lb) in enumerate(zip(a, b, strict=True)):
        if la == lb:
            continue
        if _NUM_RE.sub("#", la) != _NUM_RE.sub("#", lb):
            out.append(f"line {i + 1}: text differs")
            continue
        na = [float(x) for x in _NUM_RE.findall(la)]
        nb = [float(x) for x in _NUM_RE.findall(lb)]
        if not all(_close(x, y, rtol, 1e-12) for x, y in zip(na, nb, strict=True)):
            out.append(f"line {i + 1}: numbers differ")
    return out


def check_files(files: dict[str, str], out_dir: str | Path) -> dict[str, list[str]]:
    """Compare fresh texts ``{file name: text}`` with the files in ``out_dir``; return
    ``{file name: differences}`` for every stale or missing file."""
    out_dir = Path(out_dir)
    stale: dict[str, list[str]] = {}
    for fname, text in files.items():
        path = out_dir / fname
        try:
            old = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            stale[fname] = ["missing"]
            continue
        if fname.endswith(".json"):
            try:
                diffs = json_differences(json.loads(old), json.loads(text))
            except json.JSONDecodeError:
                diffs = ["committed file is not JSON"]
        else:
            diffs = text_differences(old, text)
        if diffs:
            stale[fname] = diffs
    return stale
