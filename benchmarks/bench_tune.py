"""Benchmark of codegen-backed tuning on the paper scenario (issue "GWO and EGWO ...").

Measures, on the paper scenario (T = 10 s, dt = 1 ms, decoupled reaching, sign):

1. ``armsmc tune --optimizer egwo`` with 20 wolves x 100 iterations, end to end as a
   subprocess (the wall time includes Python start-up, the SymPy derivation and, in the
   cold run, compiling the library into an empty cache), and the ``wall_time`` it records;
2. ``J`` of Table 1's NSMC-GWO and NSMC-EGWO gains under the same scenario;
3. ``J`` reached by GWO and EGWO (20 x 100, 2,020 rollouts) for several seeds;
4. ``scipy.optimize.differential_evolution`` given the same budget: a population of 20
   (a Latin-hypercube ``init``) and ``maxiter=100``, vectorized, no polishing, ``tol=0``,
   so that it uses 20 * 101 = 2,020 rollouts; its ``nfev`` is reported as returned;
5. uniform random search with the same budget (a floor any optimizer should beat);
6. rollouts per second of the serial, threads and processes executors.

Run ``python benchmarks/bench_tune.py > findings.json``: the findings go to stdout as one
JSON object, progress to stderr. Nothing is written elsewhere (temporary files only).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from armsmc import __version__
from armsmc.control.scenario import GAIN_NAMES, PAPER, preset
from armsmc.sim.executors import cpu_count, make_executor
from armsmc.sim.simulate import rollout
from armsmc.tuning.tune import TuneSettings, tune

WOLVES, ITERATIONS = 20, 100
BUDGET = WOLVES * (ITERATIONS + 1)
ARMSMC = [sys.executable, "-c", "import sys; from armsmc.cli.main import main; sys.exit(main())"]


def log(msg: str) -> None:
    print(f"[bench_tune] {msg}", file=sys.stderr, flush=True)


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _iterations_to_within(history: list[float], final: float, rel: float = 0.01) -> int | None:
    """First iteration (1-based) whose best J is within ``rel`` of the final best J."""
    for i, v in enumerate(history, start=1):
        if v is not None and math.isfinite(v) and v <= final * (1 + rel):
            return i
    return None


def cli_run(cache: Path, out: Path, seed: int) -> dict:
    """``armsmc tune --optimizer egwo`` 20 x 100 on the paper scenario, as a subprocess."""
    env = {**os.environ, "ARMSMC_CACHE": str(cache)}
    cmd = [*ARMSMC, "tune", "--optimizer", "egwo", "--wolves", str(WOLVES), "--iterations",
           str(ITERATIONS), "--seed", str(seed), "--out", str(out), "--quiet"]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"armsmc tune failed ({proc.returncode}): {proc.stderr.strip()}")
    data = json.loads(out.read_text())
    return {
        "command": f"armsmc tune --optimizer egwo --wolves 20 --iterations 100 --seed {seed}",
        "wall_end_to_end_s": wall,
        "wall_time_recorded_s": data["wall_time"],
        "evaluations_per_second": data["evaluations_per_second"],
        "J": data["J"],
        "nfev": data["nfev"],
        "executor": data["executor"],
        "gains": data["gains"],
    }


def gwo_runs(method: str, seeds: list[int]) -> list[dict]:
    out = []
    for seed in seeds:
        r = tune(PAPER, TuneSettings(method=method, wolves=WOLVES, iterations=ITERATIONS,
                                     seed=seed), executor="threads")  # fmt: skip
        hist = r.history.tolist()
        out.append({
            "seed": seed,
            "J": _finite(r.J),
            "initial_J": _finite(r.initial_J),
            "nfev": r.nfev,
            "wall_time_s": r.wall_time,
            "iterations_to_within_1pct": _iterations_to_within(hist, r.J),
            "J_at_iteration_40": _finite(hist[39]),
            "gains": r.gains.as_dict(),
        })  # fmt: skip
        log(f"{method} seed {seed}: J = {r.J:.6g} ({r.wall_time:.1f} s)")
    return out


class _Counted:
    """Vectorized objective for scipy: x of shape (7, S) -> J of shape (S,)."""

    def __init__(self, ex):
        self.ex = ex
        self.nfev = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(x, float).T)
        self.nfev += X.shape[0]
        return self.ex.map_population(PAPER, "nsmc", X)


def de_runs(seeds: list[int]) -> list[dict]:
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    bounds = [PAPER.bounds_dict[n] for n in GAIN_NAMES]
    lo, hi = np.array(bounds).T
    out = []
    with make_executor("threads") as ex:
        for seed in seeds:
            init = qmc.scale(qmc.LatinHypercube(d=7, seed=seed).random(WOLVES), lo, hi)
            fun = _Counted(ex)
            t0 = time.perf_counter()
            with warnings.catch_warnings(), np.errstate(invalid="ignore", over="ignore"):
                warnings.simplefilter("ignore", RuntimeWarning)
                res = differential_evolution(
                    fun, bounds, init=init, maxiter=ITERATIONS, popsize=WOLVES, tol=0.0,
                    atol=0.0, polish=False, vectorized=True, updating="deferred", rng=seed,
                )  # fmt: skip
            wall = time.perf_counter() - t0
            out.append({
                "seed": seed,
                "J": _finite(res.fun),
                "nfev": int(res.nfev),
                "nfev_counted": fun.nfev,
                "nit": int(res.nit),
                "message": str(res.message),
                "wall_time_s": wall,
                "gains": dict(zip(GAIN_NAMES, map(float, res.x), strict=True)),
            })  # fmt: skip
            log(f"differential_evolution seed {seed}: J = {res.fun:.6g}, nfev {res.nfev}")
    return out


def random_runs(seeds: list[int]) -> list[dict]:
    lo, hi = np.array([PAPER.bounds_dict[n] for n in GAIN_NAMES]).T
    out = []
    with make_executor("threads") as ex:
        for seed in seeds:
            rng = np.random.default_rng(seed)
            best, t0 = math.inf, time.perf_counter()
            for _ in range(ITERATIONS + 1):
                X = lo + rng.random((WOLVES, 7)) * (hi - lo)
                best = min(best, float(np.min(ex.map_population(PAPER, "nsmc", X))))
            out.append({"seed": seed, "J": _finite(best), "nfev": BUDGET,
                        "wall_time_s": time.perf_counter() - t0})  # fmt: skip
            log(f"random search seed {seed}: J = {best:.6g}")
    return out


def executor_rates(repeats: int = 5) -> dict:
    lo, hi = np.array([PAPER.bounds_dict[n] for n in GAIN_NAMES]).T
    X = lo + np.random.default_rng(0).random((WOLVES, 7)) * (hi - lo)
    rates, ref = {}, None
    for name, workers in (("serial", None), ("threads", None), ("processes", None)):
        with make_executor(name, workers) as ex:
            J = ex.map_population(PAPER, "nsmc", X)  # warm-up: start-up and compile
            ref = J if ref is None else ref
            t0 = time.perf_counter()
            for _ in range(repeats):
                J = ex.map_population(PAPER, "nsmc", X)
            dt = time.perf_counter() - t0
            rates[name] = {
                "workers": ex.workers,
                "rollouts_per_second": repeats * WOLVES / dt,
                "seconds_per_population": dt / repeats,
                "identical_to_serial": bool(np.array_equal(J, ref)),
            }
        log(f"{name}: {rates[name]['rollouts_per_second']:.0f} rollouts/s")
    return rates


def _summary(runs: list[dict]) -> dict:
    J = [r["J"] for r in runs if r["J"] is not None]
    return {
        "J": [r["J"] for r in runs],
        "best": min(J) if J else None,
        "mean": float(np.mean(J)) if J else None,
        "worst": max(J) if J else None,
        # Rollouts actually evaluated (scipy's nfev counts calls when vectorized=True).
        "nfev": sorted({r.get("nfev_counted", r["nfev"]) for r in runs}),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per optimizer (default 3)")
    ap.add_argument("--skip-cli", action="store_true", help="skip the armsmc tune runs")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds))
    findings: dict = {
        "benchmark": "bench_tune",
        "armsmc_version": __version__,
        "machine": {"cpus_available": cpu_count(), "python": sys.version.split()[0]},
        "scenario": {
            "name": PAPER.name,
            "horizon": PAPER.horizon,
            "dt": PAPER.dt,
            "digest": PAPER.digest(),
            "bounds": PAPER.bounds_dict,
        },  # fmt: skip
        "budget": {"wolves": WOLVES, "iterations": ITERATIONS, "rollouts": BUDGET},
    }
    findings["table1"] = {
        name: _finite(rollout(PAPER, preset(name)).J) for name in ("nsmc-gwo", "nsmc-egwo")
    }
    log(f"Table 1 under the paper scenario: {findings['table1']}")
    if not args.skip_cli:
        with tempfile.TemporaryDirectory(prefix="bench-tune-") as tmp:
            cache = Path(tmp) / "cache"
            cold = cli_run(cache, Path(tmp) / "cold.json", seed=0)
            log(f"armsmc tune (cold cache): {cold['wall_end_to_end_s']:.1f} s, J {cold['J']}")
            warm = cli_run(cache, Path(tmp) / "warm.json", seed=0)
            log(f"armsmc tune (warm cache): {warm['wall_end_to_end_s']:.1f} s, J {warm['J']}")
        findings["armsmc_tune"] = {
            "cold_cache": cold,
            "warm_cache": warm,
            "target_wall_s": 60,
            "under_target": cold["wall_end_to_end_s"] < 60 and warm["wall_end_to_end_s"] < 60,
            "same_result_cold_and_warm": cold["J"] == warm["J"] and cold["gains"] == warm["gains"],
            "J_vs_table1_egwo": cold["J"] / findings["table1"]["nsmc-egwo"],
        }
    findings["executors"] = executor_rates()
    runs = {
        "gwo": gwo_runs("gwo", seeds),
        "egwo": gwo_runs("egwo", seeds),
        "differential_evolution": de_runs(seeds),
        "random_search": random_runs(seeds),
    }
    findings["runs"] = runs
    findings["summary"] = {k: _summary(v) for k, v in runs.items()}
    print(json.dumps(findings, indent=2, allow_nan=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
