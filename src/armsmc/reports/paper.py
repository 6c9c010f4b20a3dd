"""The report of ``armsmc reproduce``: ``README.md`` and the figures of ``reports/paper``
(answering the paper's Figs. 4–8, and a torque figure), rendered from the results of
:func:`armsmc.experiments.reproduce.run` (a
:class:`~armsmc.experiments.reproduce.Reproduction`) and its simulations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..control.scenario import GAIN_NAMES
from ..experiments.reproduce import LABELS, NOISE_TOLERANCE, _sum, _unclean, _worst
from ..sim.metrics import SETTLE_BAND, SETTLE_BAND_V
from ..text import num

__all__ = ["render_readme", "write_figures"]

# --------------------------------------------------------------------------- figures

FIG_SIZE = (10, 7)
FIG_DPI = 100
# Within a panel every run has its own colour and dash pattern. GWO and EGWO with the same
# gains family nearly coincide, so GWO is a wide pale band and EGWO a dashed line on top:
# where they overlap one sees both.
_STYLE = {
    "smc": dict(color="tab:orange", ls="-"),
    "pdsmc": dict(color="tab:green", ls=(0, (6, 2, 1, 2))),
    "nsmc": dict(color="tab:red", ls="-", lw=1.4),
    "nsmc-gwo": dict(color="tab:purple", ls="-", lw=4.0, alpha=0.45),
    "nsmc-egwo": dict(color="tab:blue", ls=(0, (4, 2)), lw=1.4),
    "nsmc-gwo-ours": dict(color="tab:purple", ls="-", lw=4.0, alpha=0.45),
    "nsmc-egwo-ours": dict(color="tab:blue", ls=(0, (4, 2)), lw=1.4),
    "pd": dict(color="tab:gray", ls=":"),
    "ctlqr": dict(color="black", ls="-.", lw=1.2),
    "nsmc-dt1e-4": dict(color="tab:brown", ls=":"),
}
FIGURE_RUNS = ("smc", "pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo", "nsmc-gwo-ours",
               "nsmc-egwo-ours", "ctlqr")  # fmt: skip
#: The panels (columns) of Figs. 4-6 and the torque figure: at most five runs each.
FIGURE_PANELS = (
    ("Table 1 gains (the paper's)", ("smc", "pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo")),
    ("our tuning and the CT/LQR baseline", ("nsmc-gwo-ours", "nsmc-egwo-ours", "ctlqr")),
)


def _figure_label(sim, name: str) -> str:
    label = LABELS[name]
    if sim.diverged:
        label += f" — diverges at t = {sim.t_diverged:.3g} s"
    return label


def _signal_figure(sims, names, signal, ylabel, title, path, *, reference=False):
    """Write :func:`_signal_axes`' figure to ``path``."""
    from .figures import save_figure

    save_figure(_signal_axes(sims, names, signal, ylabel, title, reference=reference),
                path, dpi=FIG_DPI, follow_links=False)  # fmt: skip


def _signal_axes(sims, names, signal, ylabel, title, *, reference=False):
    """Small multiples: one column per group of :data:`FIGURE_PANELS` (runs not in
    ``names`` left out), one row per joint, the legend of each column under it, outside
    the data. A run that diverges is drawn but does not set the y range (its values
    before the divergence would squash the others). Returns the figure."""
    from .figures import _plt

    plt = _plt()
    panels = [(head, [n for n in group if n in names]) for head, group in FIGURE_PANELS]
    panels = [(h, g) for h, g in panels if g]
    fig, ax = plt.subplots(2, len(panels), figsize=FIG_SIZE, sharex=True,
                           squeeze=False)  # fmt: skip
    for c, (head, group) in enumerate(panels):
        for j in range(2):
            a = ax[j, c]
            lo, hi = np.inf, -np.inf
            if reference:
                any_sim = sims[group[0]]
                a.plot(any_sim.t, any_sim.qd[:, j], color="k", lw=2.6, alpha=0.25,
                       label="reference")  # fmt: skip
                lo, hi = np.nanmin(any_sim.qd[:, j]), np.nanmax(any_sim.qd[:, j])
            for n in group:
                sim = sims[n]
                st = _STYLE[n]
                y = signal(sim)[:, j]
                a.plot(sim.t, y, lw=st.get("lw", 1.1), color=st["color"], ls=st["ls"],
                       alpha=st.get("alpha", 1.0), label=_figure_label(sim, n))  # fmt: skip
                if not sim.diverged and np.isfinite(y).any():
                    lo, hi = min(lo, np.nanmin(y)), max(hi, np.nanmax(y))
            if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
                pad = 0.06 * (hi - lo)
                a.set_ylim(lo - pad, hi + pad)
            a.set_ylabel(ylabel.format(j=j + 1))
            a.grid(True, alpha=0.3)
        ax[0, c].set_title(head, fontsize=10)
        ax[1, c].set_xlabel("t [s]")
        ax[1, c].legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8,
                        frameon=False)  # fmt: skip
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _convergence_axes(tuning: dict):
    """Fig. 7: best J per iteration (log) and, below, J − J_final of each run (log), which
    shows the small late improvements that the first panel draws as a flat line."""
    from .figures import _plt, plain_log_axis

    plt = _plt()
    fig, (ax, gap_ax) = plt.subplots(2, 1, figsize=FIG_SIZE, sharex=True)
    for m, ls, color in (("gwo", "--", "tab:purple"), ("egwo", "-", "tab:blue")):
        h = np.asarray(tuning[m]["history"], float)
        it = np.arange(1, len(h) + 1)
        label = f"{m.upper()} (seed {tuning[m]['seed']}), final J = {h[-1]:.5g}"
        ax.plot(it, h, ls=ls, lw=1.6, color=color, label=label)
        gap = h - h[-1]
        if (gap > 0).any():
            last = int(np.flatnonzero(gap > 0)[-1]) + 1
            g = np.where(gap > 0, gap, np.nan)[: last + 1]
            gap_ax.step(it[: last + 1], g, where="post", ls=ls, lw=1.6, color=color,
                        label=f"{m.upper()}: final J reached at iteration {last + 1}")  # fmt: skip
    ax.set_ylabel("best objective J (eq. 27)")
    plain_log_axis(ax)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("Fig. 7: convergence of GWO and EGWO")
    if gap_ax.lines:
        gap_ax.set_yscale("log")
        gap_ax.legend()
    gap_ax.set_xlabel("iteration")
    gap_ax.set_ylabel("J − final J of the run")
    gap_ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def write_figures(out: Path, sims: dict, noisy: dict, tuning: dict) -> list[str]:
    """The PNGs of the report; returns their file names."""
    from .figures import _plt, save_figure

    names = [n for n in FIGURE_RUNS if n in sims]
    files = []
    _signal_figure(
        sims,
        names,
        lambda s: s.q,
        "q{j} [rad]",
        "Fig. 4: joint tracking",
        out / "fig4_tracking.png",
        reference=True,
    )
    files.append("fig4_tracking.png")
    _signal_figure(
        sims,
        names,
        lambda s: s.e,
        "e{j} = q{j} - qd{j} [rad]",
        "Fig. 5: tracking error",
        out / "fig5_error.png",
    )
    files.append("fig5_error.png")
    _signal_figure(
        sims,
        names,
        lambda s: s.dq,
        "dq{j}/dt [rad/s]",
        "Fig. 6: joint velocities",
        out / "fig6_velocity.png",
    )
    files.append("fig6_velocity.png")
    _signal_figure(sims, names, lambda s: s.tau, "tau{j} [N m]",
                   "Joint torques (not in the paper)", out / "fig_torque.png")  # fmt: skip
    files.append("fig_torque.png")

    fig = _convergence_axes(tuning)
    save_figure(fig, out / "fig7_convergence.png", dpi=FIG_DPI, follow_links=False)
    files.append("fig7_convergence.png")

    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=FIG_SIZE, sharex=True)
    for j in range(2):
        for n, color in (("nsmc-egwo", "tab:blue"), ("nsmc-egwo-ours", "tab:green")):
            ax[j].plot(sims[n].t, sims[n].e[:, j], color=color, lw=1.0, alpha=0.5,
                       label=f"{LABELS[n]}, no noise")  # fmt: skip
            ax[j].plot(noisy[n].t, noisy[n].e[:, j], color=color, lw=1.0, ls="--",
                       label=f"{LABELS[n]}, d = {noisy[n].scenario.noise_std:g} randn")  # fmt: skip
        ax[j].set_ylabel(f"e{j + 1} [rad]")
        ax[j].grid(True, alpha=0.3)
    ax[1].set_xlabel("t [s]")
    ax[0].legend(fontsize=7)
    fig.suptitle("Fig. 8: tracking error under the random disturbance of eq. 29")
    fig.tight_layout()
    save_figure(fig, out / "fig8_noise.png", dpi=FIG_DPI, follow_links=False)
    files.append("fig8_noise.png")
    return files


# --------------------------------------------------------------------------- README


def _f(x, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits; None and NaN as ``—``, ±∞ both as ``∞``."""
    return num(x, digits, neg_inf="∞")


def _at_bounds(gains: dict, bounds: dict, rtol: float = 1e-6) -> str:
    """A sentence naming the tuned gains that sit on an edge of the search box, or ""."""
    edges = []
    for k, (lo, hi) in bounds.items():
        v = gains.get(k)
        if v is None:
            continue
        tol = rtol * max(abs(lo), abs(hi), 1.0)
        if abs(v - hi) <= tol:
            edges.append(f"{k} = {_f(v)} at its upper bound")
        elif abs(v - lo) <= tol:
            edges.append(f"{k} = {_f(v)} at its lower bound")
    if not edges:
        return " Every tuned gain lies inside the search box."
    text = " The tuned gains sit on the edge of the search box (" + ", ".join(edges) + ")"
    if any(e.startswith("Ks ") and "upper" in e for e in edges):
        text += ": the decoupled reaching phase, about |s(0)|/K_s long, is what limits the "
        text += "sliding controllers on this objective"
    return text + "."


def render_readme(results: dict) -> str:
    """The Markdown report (from the JSON-clean results)."""
    res = _unclean(results)
    inp = res["inputs"]
    lines = [
        "# Reproduction of the paper's experiment",
        "",
        '"New Sliding Mode Control of 2-DOF Robot Manipulator Based on Extended Grey Wolf '
        'Optimizer" — re-run end to end by `armsmc reproduce`'
        + (
            " (**quick mode: short horizon, few iterations — not the paper's settings**)"
            if inp["quick"]
            else ""
        )
        + ". Generated; do not edit.",  # fmt: skip
        "",
        "## Verdicts on the paper's claims",
        "",
        "| # | claim | verdict | evidence |",
        "|---|---|---|---|",
    ]
    for i, c in enumerate(res["claims"], 1):
        lines.append(f"| {i} | {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
    lines += [
        "",
        "## Findings",
        "",
    ]
    for section in (_findings, _results_tables, _figures_and_assumptions):
        section(res, lines)
    return "\n".join(lines)


def _findings(res: dict, lines: list[str]) -> None:
    """``## Findings``: what the paper gets wrong or leaves out, from the numbers."""
    inp = res["inputs"]
    scn = inp["scenario"]
    runs = res["runs"]
    bad = [r for r in res["appendix_a"] if not r["matches"]]
    for r in bad:
        lines.append(
            f"- **Appendix A, term {r['term']}, is wrong.** Printed `{r['printed']}`; the "
            f"Euler–Lagrange equations give `{r['derived']}` (difference `{r['difference']}`)."
            " armsmc uses the derived model (see `symbolic/arm2dof.md`)."
        )
    ly = res["lyapunov"]
    if ly["paper"] == "fail" and ly["decoupled"] == "pass":
        head, what = "Eq. 22's sign.", "drives `s` away from zero"
    else:
        head, what = "Eq. 22's sign (not confirmed by this run).", "was audited"
    lines.append(
        f"- **{head}** With `e = q − q_d`, the printed reaching law `u_s = +K_s sign(s)` "
        f"{what}: the audit of NSMC-EGWO (Table 1) says **{ly['paper']}**. "
        f"With the sign corrected and the term decoupled (`−B K_v⁻¹ K_s sign s`, what the "
        f"Lyapunov argument of eqs. 17–22 needs) it says **{ly['decoupled']}**; as a plain "
        f"torque (`−K_s sign s`) **{ly['torque']}**."
    )
    e1 = runs["nsmc-egwo"]
    lines.append(
        f"- **Table 1's gains under the equations as printed.** With decoupled reaching the "
        f"surface is reached only after about `|s(0)|/K_s`; NSMC-EGWO (Table 1) has J = "
        f"{_f(e1['J'])}, its error in the last second is still up to "
        f"{_f(max(e1['max_abs_error_last_second']))} rad, while plain PD reaches J = "
        f"{_f(runs['pd']['J'])} and the CT/LQR baseline J = {_f(runs['ctlqr']['J'])}."
    )
    ours = runs["nsmc-egwo-ours"]
    beaten = [k for k in ("pd", "ctlqr") if runs[k]["J"] < ours["J"]]
    if beaten:
        lines.append(
            f"- **Beyond the paper's comparison set.** Even tuned, NSMC-EGWO (J = "
            f"{_f(ours['J'])}) is beaten by "
            + " and ".join(f"{LABELS[k]} (J = {_f(runs[k]['J'])})" for k in beaten)
            + "."
            + _at_bounds(ours["gains"], inp["optimizer"]["bounds"])
        )
    pdn = res["noise_runs"]["pd"]
    pd_ratio = pdn["J"] / runs["pd"]["J"] if runs["pd"]["J"] > 0 else math.inf
    robust = pd_ratio <= NOISE_TOLERANCE
    lines.append(
        f"- **PD under the eq. 29 noise.** The abstract says PD is not robust against "
        f"disturbances; here PD's J goes from {_f(runs['pd']['J'])} to {_f(pdn['J'])} with "
        f"d = {inp['noise_std']:g}·randn (ratio {_f(pd_ratio)}): "
        + (f"within {NOISE_TOLERANCE:g}× — a white disturbance held over each step largely "
           "averages out in the error." if robust else
           f"more than {NOISE_TOLERANCE:g}×, so here too PD is hurt by the noise.")
    )  # fmt: skip
    n, n_small = runs["nsmc"], runs["nsmc-dt1e-4"]
    if n["diverged"]:
        lines.append(
            f"- **The NSMC row of Table 1 is stiff.** {n['diagnosis'].rstrip('.')}. At "
            f"dt = 0.1 ms it "
            + ("runs" if not n_small["diverged"] else "diverges too")
            + f": J = {_f(n_small['J'])}."
        )
    else:
        lines.append(
            f"- **The NSMC row of Table 1** runs at dt = {scn['dt']:g} s here (J = "
            f"{_f(n['J'])}); at dt = 0.1 ms J = {_f(n_small['J'])}."
        )
    tg, te = res["tuning"]["gwo"], res["tuning"]["egwo"]
    lines.append(
        f"- **Our tuning** (same objective, bounds below, {inp['optimizer']['wolves']} wolves × "
        f"{inp['optimizer']['iterations']} iterations): GWO J = {_f(tg['J'])}, EGWO J = "
        f"{_f(te['J'])}, against {_f(e1['J'])} for Table 1's NSMC-EGWO gains."
    )
    camp = res.get("campaign")
    if camp:
        sig = camp["pvalue_egwo_less"] < camp["alpha"]
        lines.append(
            f"- **EGWO against GWO over {camp['n_egwo']} + {camp['n_gwo']} seeded runs** "
            f"(`{camp['source']}`): median J {_f(camp['median_egwo'])} (EGWO) vs "
            f"{_f(camp['median_gwo'])} (GWO); Wilcoxon rank-sum p = "
            f"{camp['pvalue_egwo_less']:.3g} one-sided (H1: EGWO lower, the paper's claim), "
            f"p = {camp['pvalue_two_sided']:.3g} two-sided (the campaign report's verdict) — "
            + ("significant" if sig else "not significant")
            + f" at α = {camp['alpha']:g}."
        )


def _results_tables(res: dict, lines: list[str]) -> None:
    """``## Results`` (every run) and Table 1 beside our tuned gains."""
    inp = res["inputs"]
    scn = inp["scenario"]
    runs = res["runs"]
    lines += [
        "",
        "## Results",
        "",
        f"T = {scn['horizon']:g} s, dt = {scn['dt']:g} s, reaching `{scn['reaching']}`, "
        f"switching `{scn['switching']}`, no disturbance unless stated. Settling: "
        f"|e| ≤ {SETTLE_BAND} rad (|ė| ≤ {SETTLE_BAND_V} rad/s) from then on, worst joint.",
        "",
        "| controller | J | ISE₁ | ISE₂ | settling [s] | velocity settling [s] | "
        "peak τ₁ [N m] | peak τ₂ [N m] | effort Σ∫τ² dt [N² m² s] | "
        "chattering Σ TV(τ)/T [N m/s] | audit |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in list(runs.items()) + [(f"{k} (noise)", v) for k, v in
                                         res["noise_runs"].items()]:  # fmt: skip
        label = r["label"] + (f", d = {inp['noise_std']:g}·randn" if "(noise)" in name else "")
        lines.append(
            f"| {label} | {_f(r['J'])} | {_f(r['ise'][0])} | {_f(r['ise'][1])} | "
            f"{_f(_worst(r['settling_time']))} | {_f(_worst(r['velocity_settling_time']))} | "
            f"{_f(r['peak_torque'][0])} | {_f(r['peak_torque'][1])} | "
            f"{_f(r.get('effort_total'))} | {_f(_sum(r.get('chattering')))} | "
            f"{r['audit']['verdict']} |"
        )
    lines += [
        "",
        "## Table 1 as printed, beside our tuned gains",
        "",
        "| | " + " | ".join(GAIN_NAMES) + " | J (ours, eq. 27) |",
        "|---|" + "---|" * (len(GAIN_NAMES) + 1),
    ]
    for key, label in (("nsmc-gwo", "NSMC-GWO, Table 1"), ("nsmc-egwo", "NSMC-EGWO, Table 1")):
        g = res["table1"][key]
        lines.append(f"| {label} | " + " | ".join(_f(g[k], 7) for k in GAIN_NAMES)
                     + f" | {_f(runs[key]['J'])} |")  # fmt: skip
    for m, label in (("gwo", "NSMC-GWO, ours"), ("egwo", "NSMC-EGWO, ours")):
        g = res["tuning"][m]["gains"]
        lines.append(f"| {label} (seed {res['tuning'][m]['seed']}) | "
                     + " | ".join(_f(g[k], 7) for k in GAIN_NAMES)
                     + f" | {_f(res['tuning'][m]['J'])} |")  # fmt: skip


def _figures_and_assumptions(res: dict, lines: list[str]) -> None:
    """``## Figures`` and ``## Assumptions`` (what the paper is silent on), the inputs."""
    inp = res["inputs"]
    scn = inp["scenario"]
    lines += [
        "",
        "## Figures",
        "",
    ]
    for fname in res.get("figures", []):
        lines.append(f"![{fname}]({fname})")
        lines.append("")
    noise_claim = next(
        (i for i, c in enumerate(res["claims"], 1) if "noise" in c["claim"]), "on noise"
    )
    lines += [
        "## Assumptions (the paper is silent)",
        "",
        "| quantity | value | why |",
        "|---|---|---|",
        f"| arm parameters | M1 = {scn['arm']['M1']:g} kg, M2 = {scn['arm']['M2']:g} kg, "
        f"L1 = {scn['arm']['L1']:g} m, L2 = {scn['arm']['L2']:g} m, g = {scn['arm']['g']:g} "
        "m/s² | not given in the paper |",
        f"| horizon T | {scn['horizon']:g} s | eq. 27 integrates to ∞ |",
        f"| step dt | {scn['dt']:g} s, fixed-step RK4 | not given |",
        f"| switching w(s) | {scn['switching']} | eq. 22 |",
        f"| reaching term | {scn['reaching']}: −B K_v⁻¹ K_s w(s) | eq. 22's sign is wrong "
        "(finding above) |",
        "| `e^μ` of eq. 14 | sig(e)^μ = sign(e)·\\|e\\|^μ, μ ≥ 1 | e^μ is undefined for e < 0 |",
        "| K_s, γ, μ | one value for both joints | Table 1 gives one |",
        f"| disturbance | d_k ~ {inp['noise_std']:g}·N(0,1) per joint, held over each step, "
        f"seed {inp['seeds']['noise']} | eq. 29 |",
        "| tuning bounds | "
        + ", ".join(f"{k} ∈ [{v[0]:g}, {v[1]:g}]" for k, v in inp["optimizer"]["bounds"].items())
        + " | they contain Table 1 |",  # fmt: skip
        f"| settling band | {SETTLE_BAND} rad, {SETTLE_BAND_V} rad/s | for the tables |",
        f"| noise suppressed | J with noise ≤ {NOISE_TOLERANCE:g} × J without | for claim "
        f"{noise_claim} |",
        "",
        f"Inputs: armsmc {inp['armsmc_version']}, scenario digest `{inp['scenario_digest']}`, "
        f"seeds GWO {inp['seeds']['gwo']}, EGWO {inp['seeds']['egwo']}, noise "
        f"{inp['seeds']['noise']}. Every number here is in `results.json`.",
        "",
    ]


def write_reproduction(out: Path, rep, *, progress: bool = True) -> dict:
    """Write a :class:`armsmc.experiments.reproduce.Reproduction` into ``out``: the figures,
    ``results.json`` (with the figures named), ``README.md`` and ``timings.json`` (the wall
    times, not committed: they differ on every run, so ``results.json`` changes only when a
    result does). Returns the ``results.json`` content."""
    import sys
    import time

    from ..experiments.reproduce import clean
    from ..io import atomic_write_json, atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if progress:
        print("report: figures and README.md", file=sys.stderr, flush=True)
    results = dict(rep.results)
    figures = write_figures(out, rep.sims, rep.noisy, rep.tuning)
    results["figures"] = figures
    timings = {**rep.timings, "report": time.perf_counter() - t0}
    atomic_write_json(out / "results.json", clean(results), follow_links=False)
    atomic_write_text(out / "README.md", render_readme(clean(results)), follow_links=False)
    atomic_write_json(out / "timings.json", clean(timings), follow_links=False)
    if progress:
        print(f"wrote {out}/README.md, results.json, timings.json and {len(figures)} figures",
              file=sys.stderr, flush=True)  # fmt: skip
    return results
