"""The pages of a campaign: ``README.md``, ``convergence.png`` and ``robustness.png``.

Rendered from what :mod:`armsmc.experiments.campaign` computes: the README from
``summary.json`` alone (so ``armsmc campaign --check`` can render it again and compare
bytes), the figures from ``summary.json`` and the sweep's J in ``robustness.jsonl``.
:func:`write_pages` writes them into a campaign folder; :func:`check_folder` is the
``--check`` of a folder (its data and its README).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.optimizer_stats import ALPHA
from ..control.scenario import GAIN_NAMES, default_scenario
from ..experiments.campaign import (
    NEAR_BEST,
    _duration,
    _ordered,
    check_campaign,
    pooled_J,
    read_summary,
)
from ..experiments.campaign_spec import CampaignSpec
from ..experiments.records import CampaignError, _inf
from ..io import atomic_write_text
from ..text import num

__all__ = ["check_folder", "command_line", "page_differs", "render_readme", "scenario_flags",
           "write_figures", "write_pages"]  # fmt: skip


def write_pages(
    folder: str | Path, summary: Mapping[str, Any] | None = None, *, plots: bool = True
) -> list[Path]:
    """Write the figures (``plots``) and ``README.md`` of the campaign in ``folder`` from its
    ``summary`` (default: its ``summary.json``); returns the files, the README last."""
    folder = Path(folder)
    if summary is None:
        summary, spec = read_summary(folder)
    else:
        spec = CampaignSpec.from_dict(summary["inputs"]["spec"])
    files = write_figures(folder, summary, pooled_J(folder, spec)) if plots else []
    files.append(
        atomic_write_text(folder / "README.md", render_readme(summary), follow_links=False)
    )
    return files


def check_folder(folder: str | Path) -> list[str]:
    """What is stale in a campaign folder (empty: fresh): its data
    (:func:`armsmc.experiments.campaign.check_campaign`), then ``README.md`` rendered again
    from ``summary.json``."""
    folder = Path(folder)
    stale = check_campaign(folder)
    try:
        summary, _ = read_summary(folder)
    except CampaignError:
        return stale  # check_campaign said why
    if page_differs(folder / "README.md", render_readme(summary)):
        stale.append("README.md")
    return stale


def page_differs(path: Path, text: str) -> bool:
    """Whether the page at ``path`` is not ``text`` (missing, or not UTF-8: not what a
    renderer writes)."""
    try:
        return (path.read_text(encoding="utf-8") if path.is_file() else None) != text
    except UnicodeDecodeError:
        return True


# --------------------------------------------------------------------------- figures


def _log_axis(ax: Any) -> bool:
    """A log-scale y axis with plain numbers (minor ticks labelled 2 and 5 over wide ranges).

    Only when the axis holds finite positive data: otherwise (every run diverged, nothing
    plotted) the axis stays linear and ``False`` is returned.
    """
    from matplotlib.ticker import FuncFormatter

    lo, hi = ax.dataLim.intervaly
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > 0):
        return False
    ax.set_yscale("log")
    lo, hi = ax.get_ylim()
    wide = hi > 10 * lo

    def minor(y: float, _pos: int) -> str:
        lead = f"{y:.0e}"[0]
        return f"{y:g}" if not wide or lead in "25" else ""

    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))
    return True


def _nothing_finite(ax: Any, what: str) -> None:
    """Say on an empty axis that there is nothing to plot (every value diverged)."""
    ax.text(0.5, 0.5, f"{what}:\nnothing finite to plot", ha="center", va="center",
            transform=ax.transAxes, fontsize=9, color="0.3")  # fmt: skip


def write_figures(
    folder: Path, summary: Mapping[str, Any], pooled: Mapping[tuple[str, str], np.ndarray]
) -> list[Path]:
    """``convergence.png`` and (with a sweep) ``robustness.png``.

    ``pooled`` maps (variant, optimizer) to the J of every Monte Carlo case of every run
    (:func:`armsmc.experiments.campaign.pooled_J`).
    """
    from .figures import save_figure

    groups = summary["results"]["groups"]
    files = [
        save_figure(_convergence_figure(summary), folder / "convergence.png", follow_links=False)
    ]
    if not pooled or not all(g["robustness"] for g in groups):
        return files
    files.append(
        save_figure(
            _robustness_figure(summary, pooled), folder / "robustness.png", follow_links=False
        )
    )
    return files


def _figure(summary: Mapping[str, Any]) -> tuple[Any, list[str]]:
    """An empty figure with a row of two panels per variant, and the variants."""
    from matplotlib.figure import Figure

    groups = summary["results"]["groups"]
    variants = list(dict.fromkeys(g["variant"] for g in groups))
    return Figure(figsize=(11, 3.8 * len(variants))), variants


def _convergence_figure(summary: Mapping[str, Any]) -> Any:
    """The whole run on a log scale, and the end of it zoomed in."""
    groups = summary["results"]["groups"]
    fig, variants = _figure(summary)
    rows = len(variants)
    colors = {"gwo": "tab:blue", "egwo": "tab:red"}
    for i, v in enumerate(variants):
        axes = (fig.add_subplot(rows, 2, 2 * i + 1), fig.add_subplot(rows, 2, 2 * i + 2))
        tail_lo, tail_hi = math.inf, -math.inf
        for g in (g for g in groups if g["variant"] == v):
            c = g["convergence"]
            med, q1, q3 = (np.array([_inf(x) for x in c[k]]) for k in ("median", "q1", "q3"))
            it = np.arange(med.size)
            ok = np.isfinite(med) & np.isfinite(q1) & np.isfinite(q3)
            start = min(10, med.size - 1)
            tail = ok & (it >= start)
            if tail.any():
                tail_lo, tail_hi = min(tail_lo, q1[tail].min()), max(tail_hi, q3[tail].max())
            name, col = g["optimizer"].upper(), colors.get(g["optimizer"])
            for ax, sel in zip(axes, (ok, tail), strict=True):
                ax.plot(it[sel], med[sel], color=col, lw=1.6,
                        label=f"{name} median ({g['J']['n']} runs)")  # fmt: skip
                ax.fill_between(it[sel], q1[sel], q3[sel], color=col, alpha=0.2,
                                label=f"{name} quartiles")  # fmt: skip
        if not _log_axis(axes[0]):
            for ax in axes:
                _nothing_finite(ax, "every run diverged (J = ∞)")
        axes[0].set_title(f"{summary['name']}, variant {v}: best J so far, median and "
                          "quartiles over the runs", fontsize=9)  # fmt: skip
        axes[1].set_title(f"the same from iteration {start} on", fontsize=9)
        if math.isfinite(tail_lo) and tail_hi > tail_lo:
            pad = 0.05 * (tail_hi - tail_lo)
            axes[1].set_ylim(tail_lo - pad, tail_hi + pad)
        for ax in axes:
            ax.set_xlabel("iteration (0: initial population)")
            ax.set_ylabel("best J so far")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _robustness_figure(
    summary: Mapping[str, Any], pooled: Mapping[tuple[str, str], np.ndarray]
) -> Any:
    """The tuned J per run, and J over every Monte Carlo case of every run."""
    groups = summary["results"]["groups"]
    fig, variants = _figure(summary)
    rows = len(variants)
    for i, v in enumerate(variants):
        gs = [g for g in groups if g["variant"] == v]
        ax1, ax2 = fig.add_subplot(rows, 2, 2 * i + 1), fig.add_subplot(rows, 2, 2 * i + 2)
        nominal = [np.array([_inf(x) for x in g["J_per_run"]]) for g in gs]
        fin = [a[np.isfinite(a)] for a in nominal]
        ax1.boxplot(fin, showmeans=True)
        for k, vals in enumerate(fin):
            jitter = np.linspace(-0.15, 0.15, vals.size) if vals.size > 1 else np.zeros(vals.size)
            ax1.plot(k + 1 + jitter, vals, ".", color="0.35", ms=4)
        ax1.set_xticks(range(1, len(gs) + 1), [
            f"{g['optimizer'].upper()}\n{int(np.sum(~np.isfinite(a)))}/{a.size} diverged"
            for g, a in zip(gs, nominal, strict=True)])  # fmt: skip
        if not any(f.size for f in fin):
            _nothing_finite(ax1, "every run diverged (J = ∞)")
        ax1.set_ylabel("J of the tuned gains (tuning scenario)")
        ax1.set_title(f"variant {v}: tuned J, one point per run (triangle: mean)", fontsize=9)
        mc = [np.asarray(pooled.get((v, g["optimizer"]), []), dtype=float) for g in gs]
        fin = [m[np.isfinite(m)] for m in mc]
        ax2.boxplot(fin, whis=(5, 95), showmeans=True, flierprops={"markersize": 2})
        ax2.set_xticks(range(1, len(gs) + 1), [
            f"{g['optimizer'].upper()}\n{int(np.sum(~np.isfinite(m)))}/{m.size} diverged"
            for g, m in zip(gs, mc, strict=True)])  # fmt: skip
        if not any(f.size for f in fin):
            _nothing_finite(ax2, "every case diverged (J = ∞)")
        elif all(f.size for f in fin) and max(f.max() for f in fin) > 5 * min(f.min() for f in fin):
            _log_axis(ax2)
        cases = gs[0]["robustness"]["cases"]
        ax2.set_ylabel("J in the Monte Carlo cases")
        ax2.set_title(f"variant {v}: {cases} cases × {gs[0]['J']['n']} runs (whiskers 5-95 %)",
                      fontsize=9)  # fmt: skip
        for ax in (ax1, ax2):
            ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- README


def _fi(x: Any, digits: int = 5) -> str:
    """A ``J`` statistic read back from ``summary.json``, where ``null`` is ``J = inf``."""
    return num(_inf(x), digits)


def _z(x: Any) -> str:
    """A test statistic, or "not computed" (``None``/nan: nothing to rank)."""
    return "not computed" if x is None or math.isnan(float(x)) else f"{float(x):.3f}"


def _seeds_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s == list(range(s[0], s[0] + len(s))) and len(s) > 2:
        return f"{s[0]}–{s[-1]}"
    return ", ".join(map(str, s))


def scenario_flags(scn: Mapping[str, Any]) -> list[str]:
    """The command-line options that turn the default scenario of ``scn``'s arm (the paper
    scenario for the paper's arm, ``--arm planar-N`` and its defaults otherwise) into ``scn``
    (a :meth:`Scenario.to_dict`); ``--config SCENARIO.toml`` when options cannot say it."""
    model = scn.get("arm", {}).get("model", "paper")
    paper = default_scenario(model).to_dict()
    parts: list[str] = [] if model == "paper" else [f"--arm {model}"]
    opts = {
        "horizon": "--horizon",
        "dt": "--dt",
        "reaching": "--reaching",
        "switching": "--switching",
        "phi": "--phi",
        "noise_std": "--noise-std",
        "seed": "--noise-seed",
    }
    for k, opt in opts.items():
        if scn.get(k) != paper.get(k):
            parts.append(f"{opt} {scn[k]:g}" if isinstance(scn[k], float) else f"{opt} {scn[k]}")
    if scn.get("torque_limit"):
        tl = scn["torque_limit"]
        parts.append(f"--torque-limit {','.join(f'{x:g}' for x in dict.fromkeys(tl))}")
    flags = ("torque_limit", "arm", "plant", "reference", "initial")
    if scn.get("arm") != paper["arm"]:
        arm = {k: v for k, v in scn["arm"].items() if k != "model" and v != paper["arm"][k]}
        parts.append("--arm-param " + ",".join(f"{k}={v!r}" for k, v in arm.items()))
    if scn.get("plant") is not None:
        plant = {k: v for k, v in scn["plant"].items() if k != "model" and v != scn["arm"][k]}
        parts.append("--plant-param " + ",".join(f"{k}={v!r}" for k, v in plant.items()))
    if scn.get("reference") != paper["reference"]:
        ref = scn["reference"]
        parts.append(f"--reference '{'; '.join(ref[f'qd{i + 1}'] for i in range(len(ref)))}'")
    for key, opt in (("q", "--q0"), ("dq", "--dq0")):
        if scn["initial"][key] != paper["initial"][key]:
            parts.append(f"{opt} " + ",".join(repr(float(x)) for x in scn["initial"][key]))
    # The name of a scenario changed by these options, "paper (modified: ...)", comes back
    # with them; any other difference needs the scenario file.
    rest = {k: v for k, v in scn.items() if k not in (*opts, *flags)}
    if rest.get("name", "").startswith(f"{paper['name']} (modified: "):
        rest["name"] = paper["name"]
    if rest != {k: v for k, v in paper.items() if k not in (*opts, *flags)}:
        parts.append("--config SCENARIO.toml  # the scenario recorded in summary.json")
    return parts


def command_line(spec_d: Mapping[str, Any]) -> str:
    """The ``armsmc campaign`` command that reruns a recorded campaign (from its spec)."""
    seeds = list(spec_d["seeds"])
    parts = ["armsmc campaign"]
    if seeds == list(range(len(seeds))):
        parts.append(f"--runs {len(seeds)}")
    else:
        parts.append(f"--seeds {','.join(map(str, seeds))}")
    parts.append(f"--optimizers {','.join(spec_d['optimizers'])}")
    parts.append(f"--wolves {spec_d['wolves']} --iterations {spec_d['iterations']}")
    if spec_d.get("bounds"):
        parts.append(
            "--bounds " + ",".join(f"{k}={v[0]:g}:{v[1]:g}" for k, v in spec_d["bounds"].items())
        )
    parts += scenario_flags(spec_d["scenario"])
    for v in spec_d["variants"]:
        if v["label"] != "base" or v["overrides"]:
            ov = ",".join(f"{k}={x}" for k, x in v["overrides"].items())
            parts.append(f"--variant {v['label']}" + (f":{ov}" if ov else ""))
    mc = spec_d["mc"]
    parts.append(
        f"--mc {mc['cases']} --mc-sigma {mc['sigma']:g} --mc-perturb "
        + (
            ",".join(f"{k}={v:g}%" for k, v in mc["each"])
            if mc.get("each")
            else f"{mc['perturb']:g}"
        )
        + f" --mc-seed {mc['seed']}"
    )
    parts.append(f"--name {spec_d['name']}")
    return " ".join(parts)


def render_readme(summary: Mapping[str, Any]) -> str:
    """The Markdown report of a campaign from its ``summary.json`` (deterministic)."""
    L: list[str] = []
    for section in (_header, _setup, _tuned_J, _tests, _convergence, _robustness, _best_gains,
                    _execution, _files):  # fmt: skip
        L += section(summary)
    return "\n".join(L)


def _header(summary: Mapping[str, Any]) -> list[str]:
    """The title, how the page was made, how to rerun and check it."""
    inp = summary["inputs"]
    env = summary["environment"]
    spec = summary["inputs"]["spec"]
    n_runs = len(summary["inputs"]["spec"]["seeds"])
    L: list[str] = []
    add = L.append
    add(
        f"# Campaign `{summary['name']}`: {' vs '.join(o.upper() for o in spec['optimizers'])}"
        f", {n_runs} seeds each"
    )
    add("")
    add(
        f"Generated by `armsmc campaign` (armsmc {inp['armsmc_version']}, CasADi "
        f"{inp['casadi_version']}, NumPy {env['numpy_version']}, SciPy "
        f"{env['scipy_version']}) from `runs.jsonl` and `robustness.jsonl` beside this "
        "file; do not edit. Rerun (finished runs are kept and skipped when `--out-dir` names "
        "the folder that holds this one: `reports/campaign` for a committed campaign, "
        "`runs/campaign` by default):"
    )
    add("")
    add("```sh")
    add(command_line(spec))
    add("```")
    add("")
    add(
        f"Check that it is fresh: `armsmc campaign --check --name {summary['name']}` "
        "(exit 1 if the recorded inputs, the generated code or the statistics differ from "
        "what this version computes)."
    )
    add("")
    return L


def _limit_text(lim) -> str:
    """``, torque limit 20 N m`` (one number when every joint shares it, else per joint)."""
    if not lim:
        return ""
    vals = [f"{v:g}" for v in lim]
    return f", torque limit {vals[0] if len(set(vals)) == 1 else ', '.join(vals)} N m"


def _setup(summary: Mapping[str, Any]) -> list[str]:
    """Scenario, arm, search box, run settings, variants and the sweep."""
    spec = summary["inputs"]["spec"]
    scn = summary["inputs"]["spec"]["scenario"]
    mc = summary["inputs"]["spec"]["mc"]
    L: list[str] = []
    add = L.append
    add("## Setup")
    add("")
    ref = scn["reference"]
    qd = ", ".join(ref[f"qd{i}"] for i in range(1, len(ref) + 1))
    q0 = ", ".join(num(v, 5) for v in scn["initial"]["q"])
    add(
        f"- Scenario `{scn['name']}`: q_d = ({qd}), q(0) = ({q0}), T = "
        f"{scn['horizon']:g} s, RK4 dt = {scn['dt']:g} s, reaching `{scn['reaching']}`, switching "
        f"`{scn['switching']}`, disturbance σ = {scn['noise_std']:g} during tuning"
        + _limit_text(scn.get("torque_limit"))
        + "."
    )
    arm = scn["arm"]
    if "model" not in arm:  # the paper's arm
        add(
            f"- Arm (an assumption: the paper gives no values): M1 = {arm['M1']:g} kg, M2 = "
            f"{arm['M2']:g} kg, L1 = {arm['L1']:g} m, L2 = {arm['L2']:g} m, g = {arm['g']:g} "
            "m/s²."
        )
    else:
        values = ", ".join(f"{k} = {v:g}" for k, v in arm.items() if k != "model")
        add(f"- Arm `{arm['model']}`: {values}.")
    bounds = spec.get("bounds") or {}
    box = {k: bounds.get(k, v) for k, v in scn["bounds"].items()}
    n = len(ref)
    names = ", ".join(f"kp{i}, kd{i}" for i in range(1, n + 1))
    cost = " + ".join(f"sqrt(∫e{i}²)" for i in range(1, n + 1))
    add(
        f"- Tuned: the NSMC gains X = [{names}, Ks, γ, μ] minimising J = "
        f"{cost} (eq. 27), in the box "
        + ", ".join(f"{k} ∈ [{v[0]:g}, {v[1]:g}]" for k, v in box.items())
        + "."
    )
    add(
        f"- Each run: {spec['wolves']} wolves × {spec['iterations']} iterations "
        f"({spec['wolves'] * (spec['iterations'] + 1)} rollouts), seeds "
        f"{_seeds_text(spec['seeds'])}. GWO: emphasis (1, 1, 1); EGWO: (1.1, 1.0, 0.9). "
        "GWO and EGWO with the same seed start from the same initial population."
    )
    variants = spec["variants"]
    if len(variants) > 1 or variants[0]["overrides"]:
        add(
            "- Variants: "
            + "; ".join(
                f"`{v['label']}`"
                + (
                    " (" + ", ".join(f"{k} = {x}" for k, x in v["overrides"].items()) + ")"
                    if v["overrides"]
                    else " (the scenario as is)"
                )
                for v in variants
            )
            + "."
        )
    if mc["cases"]:
        add(
            f"- Robustness: each run's best gains over {mc['cases']} Monte Carlo cases (the "
            f"same cases for every run, seed {mc['seed']}): a disturbance of σ = "
            f"{mc['sigma']:g} (eq. 29) with its own seed, and a plant whose "
            + (
                ", ".join(f"{k} is × (1 + u), u ~ U(±{v:g} %)" for k, v in mc["each"])
                + " (the other parameters nominal)"
                if mc.get("each")
                else f"{', '.join(k for k in arm if k not in ('model', 'g'))} are "
                f"each the nominal value × (1 + u), u ~ U(−{mc['perturb']:g} %, "
                f"+{mc['perturb']:g} %), g nominal"
            )
            + "; the controller keeps the nominal model."
        )
    add("")
    return L


def _tuned_J(summary: Mapping[str, Any]) -> list[str]:
    """The table of the tuned J per optimizer, and what diverged."""
    groups = summary["results"]["groups"]
    variants = summary["inputs"]["spec"]["variants"]
    L: list[str] = []
    add = L.append
    add("## Tuned J per optimizer")
    add("")
    add(
        "J of each run's best gains on the tuning scenario (lower is better); std is the "
        "sample standard deviation (n − 1). A diverged run would count as J = ∞. The last "
        f"column counts the runs within {100 * NEAR_BEST:g} % of the best J that any run of "
        "the variant found (a success rate)."
    )
    add("")
    add("| variant | optimizer | runs | best | worst | mean | median | std | diverged "
        f"| within {100 * NEAR_BEST:g} % of the best |")  # fmt: skip
    add("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for g in groups:
        j = g["J"]
        std = "undefined" if "std" in (j.get("undefined") or {}) else num(j["std"], 3)
        add(
            f"| {g['variant']} | {g['optimizer'].upper()} | {j['n']} | {_fi(j['best'])} | "
            f"{_fi(j['worst'])} | {_fi(j['mean'])} | {_fi(j['median'])} | {std} | "
            f"{j['n_diverged']} | {g['near_best']['n']} of {j['n']} |"
        )
    add("")
    all_div = [g for g in groups if g["J"]["n"] and g["J"]["n_diverged"] == g["J"]["n"]]
    if all_div and len(all_div) == len(groups):
        add(
            "**Every run of this campaign diverged** (J = ∞ for each of the "
            f"{sum(g['J']['n'] for g in groups)} runs): no gains the optimizers tried in the "
            "search box kept the closed loop bounded over the horizon. So best, worst, mean "
            "and median are ∞, the standard deviation is undefined, no run counts as finding "
            "the best, the rank-sum test is not computed, and the figures have nothing finite "
            "to plot. The gains below are those of a diverged run; widen or move the box."
        )
        add("")
    else:
        for g in all_div:
            pre = f"variant `{g['variant']}`, " if len(variants) > 1 else ""
            add(
                f"- {pre}{g['optimizer'].upper()}: every run diverged (J = ∞ for all "
                f"{g['J']['n']}); its statistics are ∞ and its std undefined."
            )
        if all_div:
            add("")
    return L


def _tests(summary: Mapping[str, Any]) -> list[str]:
    """The rank-sum tests EGWO vs GWO and their verdicts (none: no lines)."""
    res = summary["results"]
    variants = summary["inputs"]["spec"]["variants"]
    L: list[str] = []
    add = L.append
    if res["tests"]:
        add("## Is EGWO better than GWO? Wilcoxon rank-sum test")
        add("")
        add(
            "`scipy.stats.ranksums(J_EGWO, J_GWO)`: the verdict uses the two-sided "
            "alternative (H0: both optimizers' J come from the same distribution); the "
            "one-sided p tests the paper's claim (H1: EGWO's J tends to be lower). "
            f"α = {ALPHA:g}."
        )
        add("")
        add(
            "| variant | compared | z | p (two-sided) | p (H1: EGWO lower) | paired signed-rank p |"
        )
        add("|---|---|---:|---:|---:|---:|")
        for t in res["tests"]:
            for k in ("J", "robustness"):
                if k in t:
                    c = t[k]
                    add(
                        f"| {t['variant']} | {c['what']} | {_z(c['statistic'])} | "
                        f"{num(c['pvalue_two_sided'], 3)} | {num(c['pvalue_egwo_less'], 3)} | "
                        f"{num(c['paired'].get('pvalue'), 3)} |"
                    )
        add("")
        for t in res["tests"]:
            pre = f"`{t['variant']}`: " if len(variants) > 1 else ""
            add(f"- **Verdict ({pre}tuned J):** {t['J']['verdict']}.")
            if "robustness" in t:
                add(
                    f"- **Verdict ({pre}robustness, per-run median over the cases):** "
                    f"{t['robustness']['verdict']}."
                )
        add("")
        add(
            "The paired column is the Wilcoxon signed-rank test on the pairs of runs with the "
            "same seed (same initial population), two-sided; it is a second opinion, not "
            "the reported test."
        )
        add("")
    return L


def _convergence(summary: Mapping[str, Any]) -> list[str]:
    """The convergence figure and the median J at a few iterations."""
    groups = summary["results"]["groups"]
    L: list[str] = []
    add = L.append
    add("## Convergence")
    add("")
    add("![convergence: median and quartiles of the best J per iteration](convergence.png)")
    add("")
    add(
        "Median and interquartile band over the runs of the best J found after each "
        "iteration (iteration 0: the initial population)."
    )
    add("")
    add("| variant | optimizer | median J at iteration 0 | 10 | 25 | 50 | last |")
    add("|---|---|---:|---:|---:|---:|---:|")
    for g in groups:
        med = g["convergence"]["median"]
        pick = [_fi(med[i]) if i < len(med) else "" for i in (0, 10, 25, 50)]
        last = _fi(med[-1])
        add(f"| {g['variant']} | {g['optimizer'].upper()} | {' | '.join(pick)} | {last} |")
    add("")
    return L


def _robustness(summary: Mapping[str, Any]) -> list[str]:
    """The robustness figure and table (no sweep: no lines)."""
    mc = summary["inputs"]["spec"]["mc"]
    groups = summary["results"]["groups"]
    L: list[str] = []
    add = L.append
    if mc["cases"]:
        add("## Robustness")
        add("")
        add("![robustness: J per run and over the Monte Carlo cases](robustness.png)")
        add("")
        add(
            f"Each run's best gains over the {mc['cases']} cases. Pooled: all runs × cases "
            "together; per-run median: the median J of one run's gains over the cases, "
            "summarised over the runs. A diverged case counts as J = ∞."
        )
        add("")
        add(
            "| variant | optimizer | cases | diverged | pooled median [q1, q3] | pooled worst "
            "| per-run median: best | mean | median | worst |"
        )
        add("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for g in groups:
            r = g["robustness"]
            p, m = r["pooled"], r["per_run_median"]
            frac = p["n_diverged"] / p["n"] if p["n"] else 0.0
            add(
                f"| {g['variant']} | {g['optimizer'].upper()} | {p['n']} | {p['n_diverged']} "
                f"({100 * frac:.1f} %) | {_fi(p['median'])} [{_fi(p['q1'])}, {_fi(p['q3'])}] | "
                f"{_fi(p['worst'])} | {_fi(m['best'])} | {_fi(m['mean'])} | {_fi(m['median'])} | "
                f"{_fi(m['worst'])} |"
            )
        add("")
    return L


def _best_gains(summary: Mapping[str, Any]) -> list[str]:
    """The best gains per group, those at a bound, and the replay commands."""
    spec = summary["inputs"]["spec"]
    groups = summary["results"]["groups"]
    variants = summary["inputs"]["spec"]["variants"]
    L: list[str] = []
    add = L.append
    add("## Best gains found")
    add("")
    names = _ordered(groups[0]["best_run"]["gains"]) if groups else GAIN_NAMES
    add("| variant | optimizer | seed | J | " + " | ".join(names) + " |")
    add("|---|---|---:|---:|" + "---:|" * len(names))
    for g in groups:
        b = g["best_run"]
        add(
            f"| {g['variant']} | {g['optimizer'].upper()} | {b['seed']} | {_fi(b['J'])} | "
            + " | ".join(num(b["gains"][n], 6) for n in names)
            + " |"
        )
    add("")
    for g in groups:
        ab = g["best_run"]["at_bounds"]
        if ab:
            pre = f"{g['variant']}, " if len(variants) > 1 else ""
            add(f"- {pre}{g['optimizer'].upper()}: at a bound of the search box (within 0.1 % of "
                "its width): " + ", ".join(f"{n} ({w})" for n, w in ab.items()) + ".")  # fmt: skip
    if any(g["best_run"]["at_bounds"] for g in groups):
        add("")
        add("A gain at a bound means the box, not the optimizer, stopped the search there; "
            "a larger box may give a lower J.")  # fmt: skip
        add("")
    add(
        "Replay a best run with its gains in full (`--gains-file summary.json` replays the best "
        "of all runs and `summary.json#GROUP` a group's best, e.g. `#egwo`, on the scenario "
        "recorded here):"
    )
    add("")
    add("```sh")
    spec_obj = CampaignSpec.from_dict(spec)
    for g in groups:
        b = g["best_run"]
        flags = scenario_flags(spec_obj.variant_scenario(g["variant"]).to_dict())
        flags = [f.split("  #")[0] for f in flags]
        gains = ",".join(f"{n}={float(b['gains'][n])!r}" for n in _ordered(b["gains"]))
        pre = f"{g['variant']}, " if len(variants) > 1 else ""
        add(" ".join(["armsmc simulate --controller nsmc --gains", gains, *flags])
            + f"  # {pre}{g['optimizer'].upper()}, seed {b['seed']}, "
            f"J = {num(b['J'], 5)}")  # fmt: skip
    add("```")
    add("")
    return L


def _execution(summary: Mapping[str, Any]) -> list[str]:
    """Sessions, executor, machine and wall times."""
    groups = summary["results"]["groups"]
    variants = summary["inputs"]["spec"]["variants"]
    L: list[str] = []
    add = L.append
    add("## Execution")
    add("")
    sessions = summary["sessions"]
    if not sessions:
        add("- No session information: `summary.json` was rebuilt without one that ran tasks.")
    for k, ses in enumerate(sessions, start=1):
        ex = ses["executor"]
        where = ex.get("executor", "?")
        if where == "dask":
            prof = ex.get("worker_profiler")
            where += f" (scheduler {ex.get('scheduler')}" + (
                f", Dask's worker profiler {prof})" if prof else ")"
            )
        load = ses.get("load_average_at_start")
        add(
            (f"- Session {k}: " if len(sessions) > 1 else "- ")
            + f"{ses['runs_computed']} runs and {ses['robustness_computed']} robustness sweeps "
            f"computed ({ses['runs_reused']} runs reused from `runs.jsonl`) by executor {where} "
            f"with {ex.get('workers', '—')} workers, each run serially inside its worker, on a "
            f"machine with {ses['cpu_count']} cores"
            + (f" (1-minute load average {load:.2f} at the start)" if load is not None else "")
            + f": wall time {_duration(ses['wall_time'])} ({ses['wall_time']:.1f} s)."
        )
    if len(sessions) > 1:
        total = sum(s["wall_time"] for s in sessions)
        add(f"- All sessions: {_duration(total)} ({total:.1f} s); a session that was killed "
            "records nothing, its finished runs count as reused in the next one.")  # fmt: skip
    per_run = [g["run_wall_time"]["mean"] for g in groups]
    add(
        "- One run took "
        + ", ".join(
            f"{num(t, 3)} s ({g['optimizer'].upper()}"
            + (f", {g['variant']})" if len(variants) > 1 else ")")
            for t, g in zip(per_run, groups, strict=True)
        )
        + " on average (its own wall time, compiling included)."
    )
    add("")
    return L


def _files(summary: Mapping[str, Any]) -> list[str]:
    """The files beside the page."""
    L: list[str] = []
    add = L.append
    add("## Files")
    add("")
    add("- `runs.jsonl`: one line per run (key, J, gains, convergence history).")
    add("- `robustness.jsonl`: one line per run's sweep (J per case).")
    add("- `summary.json`: the inputs, the statistics of this page, the Monte Carlo cases.")
    add("- `campaign.json`: the settings the campaign was started with.")
    add("")
    return L
