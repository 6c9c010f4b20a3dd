"""``armsmc reproduce``: the paper's whole experiment, end to end, into ``runs/paper/``
(``--out reports/paper`` regenerates the committed report).

Stages: derive (Appendix A check) → codegen (compile the libraries) → tune NSMC with GWO and
EGWO → simulate every controller with Table 1's gains and with ours, plus a computed-torque
/ LQR baseline → audit every run → figures answering the paper's Figs. 4–8 and a torque
figure → ``README.md`` with the assumptions, the tables, the findings and a verdict for
each claim of the paper, and ``results.json`` with every number.

Claim verdicts are computed from ``results.json`` by :func:`check_claims` — never written by
hand — so a result in which a claim fails flips its verdict. The README and the figures are
rendered by :mod:`armsmc.reports.paper`; the command line is :mod:`armsmc.cli.reproduce`.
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
from ..io import atomic_write_json, atomic_write_text, jsonable
from ..params import DEFAULT_BOUNDS, PAPER, Gains, Scenario, preset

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


#: The paper's sliding-mode rivals of NSMC-EGWO (claims 1 and 3).
_RIVALS = ("smc", "pdsmc", "nsmc", "nsmc-gwo")


def _fmt_claim(x) -> str:
    """A number in a claim's evidence: ``.4g``, ``inf``, ``not defined`` for NaN."""
    if isinstance(x, float) and math.isnan(x):
        return "not defined"
    return "inf" if x == math.inf else f"{x:.4g}"


def check_claims(results: dict) -> list[dict]:
    """Each claim of the paper (``paper-data.json``) with a verdict and its evidence.

    Verdicts are ``holds``, ``fails`` or ``partly`` and are computed only from ``results``.
    """
    claims: list[dict] = []
    for section in (_claims_tracking, _claims_overshoot_velocity, _claims_optimizers,
                    _claims_noise_lyapunov):  # fmt: skip
        section(results, claims)
    return claims


def _claims_tracking(results: dict, claims: list[dict]) -> None:
    """Claims 1-2: NSMC-EGWO tracks best; NSMC-GWO is second."""
    runs = results["runs"]
    fmt = _fmt_claim
    rivals = list(_RIVALS)

    def J(name):
        return runs[name]["J"]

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


def _claims_overshoot_velocity(results: dict, claims: list[dict]) -> None:
    """Claims 3-4: overshoot and finite-time settling; velocity settling."""
    runs = results["runs"]
    fmt = _fmt_claim
    rivals = list(_RIVALS)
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


def _claims_optimizers(results: dict, claims: list[dict]) -> None:
    """Claims 5-6: EGWO's convergence and its J against GWO's (with the campaign)."""
    tun = results["tuning"]
    fmt = _fmt_claim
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


def _claims_noise_lyapunov(results: dict, claims: list[dict]) -> None:
    """Claims 7-8: noise suppression; Lyapunov stability (with the region check)."""
    runs = results["runs"]
    fmt = _fmt_claim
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
    from ..reports.paper import render_readme, write_figures

    figures = write_figures(out, sims, noisy, tuning)
    results["figures"] = figures
    timings["report"] = time.perf_counter() - t0
    # The wall-clock times differ on every run: they go to timings.json (not committed), so
    # that results.json changes only when the results do.
    atomic_write_json(out / "results.json", _clean(results), follow_links=False)
    atomic_write_text(out / "README.md", render_readme(_clean(results)), follow_links=False)
    atomic_write_json(out / "timings.json", _clean(timings), follow_links=False)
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


# --------------------------------------------------------------------------- freshness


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


__all__ = ["reproduce", "check_claims", "Settings", "DEFAULT_BOUNDS"]
