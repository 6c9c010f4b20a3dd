"""``armsmc reproduce``: the paper's whole experiment, end to end, into ``runs/paper/``
(``--out reports/paper`` regenerates the committed report).

Stages: derive (Appendix A check) → codegen (compile the libraries) → tune NSMC with GWO and
EGWO → simulate every controller with Table 1's gains and with ours, plus a computed-torque
/ LQR baseline → audit every run → figures answering the paper's Figs. 4–8 and a torque
figure → ``README.md`` with the assumptions, the tables, the findings and a verdict for
each claim of the paper, and ``results.json`` with every number.

Claim verdicts are computed from ``results.json`` by :func:`check_claims` — never written by
hand — so a result in which a claim fails flips its verdict.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..analysis.metrics import SETTLE_BAND, SETTLE_BAND_V, run_metrics
from ..analysis.metrics import overshoot as overshoot  # re-exported
from ..analysis.metrics import settling_time as settling_time  # re-exported
from ..errors import ParameterError
from ..io import atomic_write_json, atomic_write_text, jsonable, output_folder
from ..params import DEFAULT_BOUNDS, GAIN_NAMES, PAPER, Gains, Scenario, preset

#: A noisy run "suppresses" the noise when its J is within this factor of the clean J.
NOISE_TOLERANCE = 1.10
#: "Reaches its optimum" = first iteration whose best J is within this relative distance
#: of the run's final best J.
OPTIMUM_RTOL = 1e-3

TABLE1_RUNS = ("pd", "smc", "pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo")
LABELS = {
    "pd": "PD",
    "smc": "SMC",
    "pdsmc": "PDSMC",
    "nsmc": "NSMC",
    "nsmc-gwo": "NSMC-GWO (Table 1)",
    "nsmc-egwo": "NSMC-EGWO (Table 1)",
    "nsmc-gwo-ours": "NSMC-GWO (our tuning)",
    "nsmc-egwo-ours": "NSMC-EGWO (our tuning)",
    "nsmc-dt1e-4": "NSMC, dt = 0.1 ms",
    "ctlqr": "CT/LQR (baseline)",
}


@dataclass(frozen=True)
class Settings:
    """What one reproduction runs (recorded in ``results.json`` as its inputs)."""

    wolves: int = 20
    iterations: int = 100
    seed_gwo: int = 1
    seed_egwo: int = 1
    horizon: float = 10.0
    noise_std: float = 2.0
    noise_seed: int = 29
    quick: bool = False
    campaign: str | None = "reports/campaign/paper-30/summary.json"
    region: str | None = "reports/audit/region-nsmc-egwo-decoupled.json"

    @classmethod
    def quick_settings(cls) -> Settings:
        return cls(wolves=6, iterations=6, horizon=1.0, quick=True, campaign=None, region=None)

    def scenario(self) -> Scenario:
        return PAPER.replace(horizon=self.horizon)

    def inputs(self) -> dict:
        scn = self.scenario()
        return {
            "armsmc_version": __version__,
            "scenario": scn.to_dict(),
            "scenario_digest": scn.digest(),
            "optimizer": {
                "wolves": self.wolves,
                "iterations": self.iterations,
                "emphasis_egwo": [1.1, 1.0, 0.9],
                "bounds": {k: list(v) for k, v in scn.bounds_dict.items()},
            },
            "seeds": {"gwo": self.seed_gwo, "egwo": self.seed_egwo, "noise": self.noise_seed},
            "noise_std": self.noise_std,
            "quick": self.quick,
            "campaign": campaign_digest(self.campaign),
            **({"region": region_digest(self.region)} if self.region else {}),
        }


def load_campaign(path: str | None) -> dict | None:
    """EGWO-vs-GWO statistics of a campaign ``summary.json`` (``armsmc campaign``), or None
    when there is none at ``path``."""
    if not path or not Path(path).is_file():
        return None
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        test = next(t for t in data["results"]["tests"] if t["variant"] == "base")["J"]
        groups = {g["optimizer"]: g["J"] for g in data["results"]["groups"]
                  if g["variant"] == "base"}  # fmt: skip
    except (OSError, ValueError, KeyError, StopIteration) as exc:
        raise ParameterError(f"campaign summary {path} is not readable: {exc}") from None
    return {
        "source": str(path),
        "n_egwo": test["n_egwo"],
        "n_gwo": test["n_gwo"],
        "median_egwo": test["median_egwo"],
        "median_gwo": test["median_gwo"],
        "mean_egwo": groups["egwo"]["mean"],
        "mean_gwo": groups["gwo"]["mean"],
        "pvalue_egwo_less": test["pvalue_egwo_less"],
        "pvalue_two_sided": test["pvalue_two_sided"],
        "alpha": test["alpha"],
    }


def load_region(path: str | None) -> dict | None:
    """The verdict of a region check (``armsmc audit --region``'s JSON) that the Lyapunov
    claim quotes, or None when there is none at ``path``."""
    if not path or not Path(path).is_file():
        return None
    try:
        r = json.loads(Path(path).read_text(encoding="utf-8"))["region"]
        out = {k: r[k] for k in ("verdict", "certified_fraction", "refuted_fraction",
                                 "unknown_fraction", "eta", "D")}  # fmt: skip
        ks = r.get("min_Ks") or {}
        out["min_Ks"] = ks.get("Ks")
        out["min_Ks_why"] = ks.get("why")
        out["n_counterexamples"] = len(r.get("counterexamples") or [])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ParameterError(f"region report {path} is not readable: {exc}") from None
    return {"source": str(path), **out}


def region_digest(path: str | None) -> str | None:
    """Hash of the region verdict a reproduction quotes (None without one)."""
    import hashlib

    reg = load_region(path)
    if reg is None:
        return None
    return hashlib.sha256(json.dumps(reg, sort_keys=True).encode()).hexdigest()[:16]


def campaign_digest(path: str | None) -> str | None:
    """Hash of the campaign statistics a reproduction quotes (None without a campaign)."""
    import hashlib

    camp = load_campaign(path)
    if camp is None:
        return None
    return hashlib.sha256(json.dumps(camp, sort_keys=True).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- metrics
# settling_time, overshoot and run_metrics live in armsmc.analysis.metrics (shared with simulate).


def iterations_to_optimum(history: list[float], rtol: float = OPTIMUM_RTOL) -> int:
    """First iteration (1-based) whose best J is within ``rtol`` of the final best J."""
    h = np.asarray(history, float)
    final = h[-1]
    ok = np.flatnonzero(h <= final + rtol * abs(final))
    return int(ok[0]) + 1


# --------------------------------------------------------------------------- claims


def _sum(v: list[float] | None) -> float | None:
    return None if v is None else float(sum(v))


def _worst(v: list[float]) -> float:
    return max(v) if all(math.isfinite(x) for x in v) else math.inf


def _worst_defined(v: list[float]) -> float:
    """The largest entry, NaN if any entry is NaN (not defined), whatever their order."""
    return math.nan if any(math.isnan(x) for x in v) else max(v)


def check_claims(results: dict) -> list[dict]:
    """Each claim of the paper (``paper-data.json``) with a verdict and its evidence.

    Verdicts are ``holds``, ``fails`` or ``partly`` and are computed only from ``results``.
    """
    runs = results["runs"]
    tun = results["tuning"]
    claims: list[dict] = []

    def J(name):
        return runs[name]["J"]

    def fmt(x):
        if isinstance(x, float) and math.isnan(x):
            return "not defined"
        return "inf" if x == math.inf else f"{x:.4g}"

    rivals = ["smc", "pdsmc", "nsmc", "nsmc-gwo"]
    # 1. NSMC-EGWO best (Table 1 gains, and with our tuning)
    for variant, egwo, gwo in (("Table 1 gains", "nsmc-egwo", "nsmc-gwo"),
                               ("our tuning", "nsmc-egwo-ours", "nsmc-gwo-ours")):  # fmt: skip
        others = [r if r != "nsmc-gwo" else gwo for r in rivals]
        better_J = all(J(egwo) < J(o) for o in others)
        ts = _worst(runs[egwo]["settling_time"])
        faster = all(ts < _worst(runs[o]["settling_time"]) or not math.isfinite(
            _worst(runs[o]["settling_time"])) and math.isfinite(ts) for o in others)  # fmt: skip
        ok = better_J and faster and math.isfinite(ts)
        claims.append({
            "claim": "NSMC-EGWO tracks the reference faster and with less error than SMC, "
                     f"PDSMC, NSMC and NSMC-GWO (Figs. 4-5) — {variant}",
            "verdict": "holds" if ok else ("partly" if better_J else "fails"),
            "evidence": f"J: NSMC-EGWO {fmt(J(egwo))} vs "
            + ", ".join(f"{LABELS[o]} {fmt(J(o))}" for o in others)
            + f"; settling time (|e| <= {SETTLE_BAND} rad, worst joint): NSMC-EGWO {fmt(ts)} s"
            + f" of T = {results['inputs']['scenario']['horizon']:g} s",
        })  # fmt: skip
    # 2. NSMC-GWO second best among the paper's sliding controllers (Table 1 gains)
    pool = ["smc", "pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo"]
    order = sorted(pool, key=J)
    rank = order.index("nsmc-gwo") + 1
    claims.append({
        "claim": "NSMC-GWO is second best (Fig. 4) — Table 1 gains",
        "verdict": "holds" if rank == 2 else "fails",
        "evidence": "ranking by J: " + " < ".join(f"{LABELS[n]} {fmt(J(n))}" for n in order),
    })  # fmt: skip
    # 3. NSMC-EGWO reduces the overshoot and settles in finite time. A run's overshoot is
    # defined only when every joint's error enters the band; rivals without one are left
    # out of the comparison (and said to be), never counted as beaten.
    for variant, egwo in (("Table 1 gains", "nsmc-egwo"), ("our tuning", "nsmc-egwo-ours")):
        r = runs[egwo]
        ts = _worst(r["settling_time"])
        ov = r["overshoot"]
        mine = _worst_defined(ov)
        others = [o for o in rivals if o != "nsmc-gwo"]
        ov_others = [_worst_defined(runs[o]["overshoot"]) for o in others]
        defined = [x for x in ov_others if not math.isnan(x)]
        lower = bool(defined) and not math.isnan(mine) and all(mine < x for x in defined)
        if not defined:
            ov_note = (
                " (no rival's error enters the band on both joints, so no overshoot "
                "can be compared)"
            )
        elif len(defined) < len(ov_others):
            ov_note = " (rivals whose error misses the band on a joint are not compared)"
        else:
            ov_note = ""
        settled = math.isfinite(ts)
        claims.append({
            "claim": "NSMC-EGWO reduces the maximum overshoot and settles in finite time "
                     f"(Figs. 4-5) — {variant}",
            "verdict": "holds" if settled and lower else ("partly" if settled or lower
                                                          else "fails"),
            "evidence": f"settling time {fmt(ts)} s; overshoot after first entering the band "
            f"(per joint) {', '.join(fmt(x) for x in ov)} rad; rivals (worst joint): "
            + ", ".join(f"{LABELS[o]} {fmt(x)}" for o, x in zip(others, ov_others, strict=True))
            + ov_note,
        })  # fmt: skip
    # 4. fastest joint-velocity settling
    for variant, egwo, gwo in (("Table 1 gains", "nsmc-egwo", "nsmc-gwo"),
                               ("our tuning", "nsmc-egwo-ours", "nsmc-gwo-ours")):  # fmt: skip
        names = ["smc", "pdsmc", "nsmc", gwo, egwo]
        tv = {n: _worst(runs[n]["velocity_settling_time"]) for n in names}
        best = min(tv.values())
        ok = math.isfinite(tv[egwo]) and tv[egwo] == best and sum(
            v == best for v in tv.values()) == 1  # fmt: skip
        claims.append({
            "claim": f"NSMC-EGWO gives the fastest joint-velocity settling (Fig. 6) — {variant}",
            "verdict": "holds" if ok else "fails",
            "evidence": f"velocity settling time (|ė - q̇_d| <= {SETTLE_BAND_V} rad/s): "
            + ", ".join(f"{LABELS[n]} {fmt(v)} s" for n, v in tv.items()),
        })  # fmt: skip
    # 5. EGWO reaches its optimum in under 40 iterations; GWO does not reach it within 100
    he, hg = tun["egwo"]["history"], tun["gwo"]["history"]
    it_e = iterations_to_optimum(he)
    gwo_reaches = min(hg) <= he[-1] + OPTIMUM_RTOL * abs(he[-1])
    ok5 = it_e < 40 and not gwo_reaches
    claims.append({
        "claim": "EGWO reaches its optimal objective value in under 40 iterations; GWO does "
                 f"not reach it within {len(hg)} (Fig. 7)",
        "verdict": "holds" if ok5 else ("partly" if it_e < 40 or not gwo_reaches else "fails"),
        "evidence": f"EGWO within {OPTIMUM_RTOL:g} (relative) of its final J = {fmt(he[-1])} "
        f"after {it_e} iterations; GWO's best {fmt(min(hg))} "
        + ("reaches" if gwo_reaches else "does not reach") + " it"
        + f" (one seed each: {tun['egwo']['seed']}, {tun['gwo']['seed']})",
    })  # fmt: skip
    # 6. EGWO lower than GWO: one run each here, and the campaign's 30 runs if recorded
    one_run = he[-1] < hg[-1]
    evidence = f"final J of one run each: EGWO {fmt(he[-1])}, GWO {fmt(hg[-1])}"
    camp = results.get("campaign")
    if camp:
        # One seed each is an anecdote; the seeded runs decide. The claim is directional, so
        # it is tested one-sided (H1: EGWO's J tends to be lower); NaN p is not significant.
        sig = camp["pvalue_egwo_less"] < camp["alpha"]
        verdict6 = "holds" if sig else "fails"
        two = camp.get("pvalue_two_sided")
        evidence += (
            f"; over {camp['n_egwo']} + {camp['n_gwo']} seeded runs ({camp['source']}): median "
            f"J EGWO {fmt(camp['median_egwo'])} vs GWO {fmt(camp['median_gwo'])}, mean "
            f"{fmt(camp['mean_egwo'])} vs {fmt(camp['mean_gwo'])}, Wilcoxon rank-sum one-sided "
            f"p = {camp['pvalue_egwo_less']:.3g} (H1: EGWO lower"
            + (f"; two-sided p = {two:.3g}" if two is not None else "")
            + ") — "
            + ("significant" if sig else "not significant, so the difference is not shown")
            + f" at α = {camp['alpha']:g}"
        )
    else:
        verdict6 = "holds" if one_run else "fails"
        evidence += " (no campaign recorded: run `armsmc campaign` for 30 runs and a test)"
    claims.append({
        "claim": "EGWO reaches a lower objective value than GWO (Fig. 7)",
        "verdict": verdict6,
        "evidence": evidence,
    })  # fmt: skip
    # 7. noise suppression
    noise = results["noise_runs"]
    parts = []
    oks = []
    for name in ("nsmc-egwo", "nsmc-egwo-ours"):
        clean, noisy = runs[name]["J"], noise[name]["J"]
        ratio = noisy / clean if math.isfinite(noisy) and clean > 0 else math.inf
        oks.append(ratio <= NOISE_TOLERANCE)
        parts.append(f"{LABELS[name]}: J {fmt(clean)} clean, {fmt(noisy)} with d = "
                     f"{results['inputs']['noise_std']:g}·randn (ratio {fmt(ratio)}; audit "
                     f"of the reaching condition under noise: "
                     f"{noise[name]['audit']['verdict']})")  # fmt: skip
    claims.append({
        "claim": "The proposed controller suppresses the random noise d(t) = 2*randn (Fig. 8)",
        "verdict": "holds" if all(oks) else ("partly" if any(oks) else "fails"),
        "evidence": "; ".join(parts) + f" — 'suppresses' taken as J within "
                    f"{NOISE_TOLERANCE:g}× the noise-free J",
    })  # fmt: skip
    # 8. Lyapunov stability
    aud = results["lyapunov"]
    printed, fixed = aud["paper"], aud["decoupled"]
    reg = results.get("region")
    region_text = ""
    if reg:
        region_text = (
            f"; over a whole region ({reg['source']}: errors, the reference, both masses, "
            f"|d| <= {reg['D']:g}), the componentwise condition s_i ṡ_i <= -{reg['eta']:g}|s_i| "
            f"with the decoupled law is {reg['verdict']} (certified "
            f"{100 * reg['certified_fraction']:.3g} %, refuted "
            f"{100 * reg['refuted_fraction']:.3g} % of the volume"
            + (f"; no K_s certifies it: {reg['min_Ks_why']}" if reg.get("min_Ks_why") else "")
            + ")"
        )
    claims.append({
        "claim": "The NSMC is stable by Lyapunov's theory (eqs. 17-22)",
        "verdict": "fails" if printed != "pass" else "holds",
        "evidence": f"audit of NSMC-EGWO (Table 1) with eq. 22 as printed (u_s = +K_s sign s): "
        f"{printed}; with the reaching term sign-corrected and decoupled "
        f"(-B K_v⁻¹ K_s sign s): {fixed}; with -K_s sign s as a torque: {aud['torque']}"
        + region_text,
    })  # fmt: skip
    return claims


# --------------------------------------------------------------------------- the run


def _progress(enabled: bool) -> Callable[[str], None]:
    import sys

    start = time.perf_counter()

    def say(msg: str) -> None:
        if enabled:
            print(f"[{time.perf_counter() - start:6.1f} s] {msg}", file=sys.stderr, flush=True)

    return say


def tune_nsmc(scn: Scenario, method: str, seed: int, wolves: int, iterations: int) -> dict:
    """Tune the NSMC gains (the paper's X) with GWO/EGWO (:func:`armsmc.tuning.tune.tune`)."""
    from ..tuning.tune import TuneSettings, tune

    res = tune(scn, TuneSettings(method=method, wolves=wolves, iterations=iterations, seed=seed))
    return {
        "method": method,
        "seed": seed,
        "x": res.gains.as_vector(),
        "gains": res.gains.as_dict(),
        "J": float(res.J),
        "history": [float(v) for v in res.history],
        "nfev": int(res.nfev),
        "nit": int(res.nit),
        "wall_time": res.wall_time,  # moved to timings.json by reproduce()
    }


def _audit(sim) -> dict:
    """Audit verdict and headline figures of one run (armsmc.analysis.audit)."""
    from ..analysis import audit

    rep = audit.audit_trajectory(sim)
    return audit.summary(rep)


def reproduce(out: Path, settings: Settings | None = None, *, progress: bool = True) -> dict:
    """Run the whole reproduction and write ``out`` (README.md, results.json, figures).

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    from ..models.paper import compare_appendix_a
    from ..sim.simulate import simulate

    settings = settings or Settings()
    say = _progress(progress)
    timings: dict[str, float] = {}
    scn = settings.scenario()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    say("derive: Euler–Lagrange model and the Appendix A comparison")
    appendix = compare_appendix_a()
    timings["derive"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("codegen: generating and compiling the closed-loop libraries")
    for c in ("nsmc", "pd", "ctlqr"):
        simulate(scn.replace(horizon=scn.dt), preset("pd" if c == "pd" else c))
    timings["codegen"] = time.perf_counter() - t0

    tuning = {}
    for method, seed in (("gwo", settings.seed_gwo), ("egwo", settings.seed_egwo)):
        t0 = time.perf_counter()
        say(f"tune: {method.upper()} {settings.wolves} wolves x {settings.iterations} "
            f"iterations, seed {seed}")  # fmt: skip
        tuning[method] = tune_nsmc(scn, method, seed, settings.wolves, settings.iterations)
        say(f"      best J = {tuning[method]['J']:.6g}")
        timings[f"tune_{method}"] = time.perf_counter() - t0
        timings[f"tune_{method}_optimizer"] = tuning[method].pop("wall_time")

    t0 = time.perf_counter()
    say("simulate: Table 1 gains, our tuned gains, the CT/LQR baseline")
    plan: dict[str, tuple[Scenario, Gains]] = {n: (scn, preset(n)) for n in TABLE1_RUNS}
    plan["nsmc-dt1e-4"] = (scn.replace(dt=1e-4), preset("nsmc"))
    for m in ("gwo", "egwo"):
        plan[f"nsmc-{m}-ours"] = (scn, Gains.from_vector("nsmc", tuning[m]["x"]))
    plan["ctlqr"] = (scn, preset("ctlqr"))
    sims = {name: simulate(s, g) for name, (s, g) in plan.items()}
    noisy_scn = scn.replace(noise_std=settings.noise_std, seed=settings.noise_seed)
    noise_names = ("nsmc-egwo", "nsmc-egwo-ours", "pd", "ctlqr")
    noisy = {n: simulate(noisy_scn, plan[n][1]) for n in noise_names}
    timings["simulate"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("audit: Lyapunov reaching condition along every run")
    runs = {}
    for name, sim in sims.items():
        runs[name] = run_metrics(sim) | {"label": LABELS[name], "audit": _audit(sim)}
    noise_runs = {}
    for name, sim in noisy.items():
        noise_runs[name] = run_metrics(sim) | {"label": LABELS[name], "audit": _audit(sim)}
    lyap = {}
    for reaching in ("paper", "decoupled", "torque"):
        sim = simulate(scn.replace(reaching=reaching), preset("nsmc-egwo"))
        lyap[reaching] = _audit(sim)["verdict"]
    timings["audit"] = time.perf_counter() - t0

    results = {
        "inputs": settings.inputs(),
        "appendix_a": appendix,
        "tuning": tuning,
        "runs": runs,
        "noise_runs": noise_runs,
        "lyapunov": lyap,
        "table1": {n: preset(n).as_dict() for n in ("pdsmc", "nsmc", "nsmc-gwo", "nsmc-egwo")},
        "campaign": load_campaign(settings.campaign),
        "region": load_region(settings.region),
    }
    results["claims"] = check_claims(results)

    t0 = time.perf_counter()
    say("report: figures and README.md")
    figures = write_figures(out, sims, noisy, tuning)
    results["figures"] = figures
    timings["report"] = time.perf_counter() - t0
    # The wall-clock times differ on every run: they go to timings.json (not committed), so
    # that results.json changes only when the results do.
    atomic_write_json(out / "results.json", _clean(results))
    atomic_write_text(out / "README.md", render_readme(_clean(results)))
    atomic_write_json(out / "timings.json", _clean(timings))
    say(f"wrote {out}/README.md, results.json, timings.json and {len(figures)} figures")
    return results


def _clean(obj):
    """JSON-safe copy: non-finite floats as the strings 'inf', '-inf', 'nan'."""
    return jsonable(obj, nan="nan")


def _unclean(obj):
    """Inverse of :func:`_clean`: the strings 'inf', '-inf', 'nan' back to floats."""
    if isinstance(obj, dict):
        return {k: _unclean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unclean(v) for v in obj]
    if obj in ("inf", "-inf", "nan"):
        return float(obj)
    return obj


def load_results(path: Path) -> dict:
    """Read ``results.json`` back (non-finite numbers as floats)."""
    return _unclean(json.loads(Path(path).read_text(encoding="utf-8")))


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
    from ..reports.figures import save_figure

    save_figure(_signal_axes(sims, names, signal, ylabel, title, reference=reference),
                path, dpi=FIG_DPI)  # fmt: skip


def _signal_axes(sims, names, signal, ylabel, title, *, reference=False):
    """Small multiples: one column per group of :data:`FIGURE_PANELS` (runs not in
    ``names`` left out), one row per joint, the legend of each column under it, outside
    the data. A run that diverges is drawn but does not set the y range (its values
    before the divergence would squash the others). Returns the figure."""
    from ..reports.figures import _plt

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
    from ..reports.figures import _plt, plain_log_axis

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
    from ..reports.figures import _plt, save_figure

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
    save_figure(fig, out / "fig7_convergence.png", dpi=FIG_DPI)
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
    save_figure(fig, out / "fig8_noise.png", dpi=FIG_DPI)
    files.append("fig8_noise.png")
    return files


# --------------------------------------------------------------------------- README


def _f(x, digits: int = 4) -> str:
    if isinstance(x, str):
        return x
    if x is None:
        return "—"
    if isinstance(x, float) and math.isnan(x):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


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
    scn = inp["scenario"]
    runs = res["runs"]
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
    return "\n".join(lines)


# --------------------------------------------------------------------------- CLI


def check_inputs(out: Path, settings: Settings) -> list[str]:
    """Which recorded inputs of ``out/results.json`` differ from ``settings`` (empty: fresh)."""
    path = Path(out) / "results.json"
    if not path.is_file():
        return ["results.json is missing"]
    try:
        recorded = json.loads(path.read_text(encoding="utf-8"))["inputs"]
    except (json.JSONDecodeError, KeyError):
        return ["results.json is unreadable"]
    now = _clean(settings.inputs())
    return [k for k in now if recorded.get(k) != now[k]]


#: Where ``armsmc reproduce`` writes by default (``runs/`` is not committed), and the
#: committed report that ``--check`` checks and ``--out reports/paper`` regenerates.
RUNS_OUT = Path("runs/paper")
RUNS_QUICK_OUT = Path("runs/paper-quick")
COMMITTED_OUT = Path("reports/paper")


def register_cli(sub) -> None:
    from ..cli.main import EXIT_CHECK_FAILED, EXIT_OK, emit_json

    p = sub.add_parser(
        "reproduce",
        help="re-run the paper's whole experiment and write runs/paper/",
        description="Derive, generate code, tune NSMC with GWO and EGWO, simulate and audit "
        "every controller, and write README.md, results.json, timings.json and the figures "
        f"into {RUNS_OUT}/ (--quick: {RUNS_QUICK_OUT}/). The committed report is "
        f"{COMMITTED_OUT}/: regenerate it with --out {COMMITTED_OUT}.",
    )
    p.add_argument(
        "--out",
        type=output_folder,
        help=f"output folder (default {RUNS_OUT}, with --quick {RUNS_QUICK_OUT}; with --check "
        f"{COMMITTED_OUT}, the committed report)",
    )
    p.add_argument("--quick", action="store_true", help="short horizon, few iterations")
    p.add_argument("--seed", type=int, help="seed of both tuning runs (default 1)")
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if the inputs recorded in --out differ from this version's",
    )
    p.add_argument(
        "--campaign",
        help="summary.json of an 'armsmc campaign' whose EGWO-vs-GWO test the report quotes "
        "(default reports/campaign/paper-30/summary.json if present; 'none' for no campaign)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print the claims as JSON")

    def run(args) -> int:
        if args.out is None:
            args.out = COMMITTED_OUT if args.check else (RUNS_QUICK_OUT if args.quick else RUNS_OUT)
        settings = Settings.quick_settings() if args.quick else Settings()
        if args.seed is not None:
            if args.seed < 0:
                raise ParameterError(f"--seed must be >= 0; got {args.seed}")
            import dataclasses

            settings = dataclasses.replace(settings, seed_gwo=args.seed, seed_egwo=args.seed)
        if args.campaign is not None:
            import dataclasses

            camp = None if args.campaign.lower() == "none" else args.campaign
            if camp is not None and not Path(camp).is_file():
                raise ParameterError(f"--campaign: no file {camp}")
            settings = dataclasses.replace(settings, campaign=camp)
        if args.check:
            stale = check_inputs(args.out, settings)
            if args.json:
                emit_json({"check": "stale" if stale else "fresh", "stale": stale})
            elif stale:
                import sys

                print(
                    f"stale: {', '.join(stale)} in {args.out}/results.json differ; run "
                    f"'armsmc reproduce --out {args.out}' and commit {args.out}/",
                    file=sys.stderr,
                )
            else:
                print(f"fresh: {args.out}/results.json records this version's inputs")
            return EXIT_CHECK_FAILED if stale else EXIT_OK
        results = reproduce(args.out, settings, progress=not args.quiet and not args.json)
        if args.json:
            emit_json({"claims": results["claims"], "out": str(args.out)})
        else:
            for c in results["claims"]:
                print(f"{c['verdict']:>7}  {c['claim']}")
            print(f"report: {args.out / 'README.md'}")
        return EXIT_OK

    p.set_defaults(func=run)


__all__ = ["reproduce", "check_claims", "Settings", "DEFAULT_BOUNDS"]
