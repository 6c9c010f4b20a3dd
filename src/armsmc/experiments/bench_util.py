"""The pieces of ``armsmc bench`` that measure nothing themselves: the machine's facts,
the timing helpers, the independent references (NumPy, ``solve_ivp``, the native loops of
``benchmarks/``), and the ratios and targets computed from the measurements."""

from __future__ import annotations

import importlib.util
import math
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .floor import _cpuinfo

#: The targets of issues 9 and 26 on the reference machine: (key in ``ratios``, bound, kind).
TARGETS = (
    (
        "batch_over_native_c",
        0.1,
        "max",
        "per rollout in a population of 20, all cores (exact lanes) / hand-written C loop",
    ),
    ("rollout_over_native_c", 0.4, "max", "one rollout / hand-written C loop"),
    ("tune_s", 1.0, "max", "20 × 100 EGWO tuning in-process (exact lanes) [s]"),
    ("tune_vector_s", 1.0, "max", "20 × 100 EGWO tuning in-process (vector lanes) [s]"),
    ("rss_mb_2e6_steps", 300.0, "max", "peak RSS of one rollout of 2·10⁶ steps [MB]"),
    ("c_rollout_ms", 5.0, "max", "one rollout on one core [ms]"),
    ("numpy_over_c", 300.0, "min", "NumPy reference time / C rollout time"),
    ("vm_over_c", 5.0, "min", "CasADi VM time / C rollout time"),
    ("tuning_wall_s", 10.0, "max", "full 20 × 100 EGWO tuning, wall [s]"),
    ("all_cores_over_one_core", 1.7, "min", "batch throughput, all cores / one core"),
)


def machine(cc: str | None = None) -> dict[str, Any]:
    """The machine, the software and the compiler flags (no paths, no host names)."""
    import casadi as ca
    import scipy

    from .. import __version__
    from ..sim import codegen

    info = _cpuinfo()
    flags = set(info.get("flags", "").split())
    cc = cc or codegen.compiler()
    return {
        "cpu_model": info.get("model name", platform.processor() or "unknown"),
        "logical_cpus": os.cpu_count(),
        "physical_cores": int(info["physical cores"]) if "physical cores" in info else None,
        "cpu_mhz": float(info["cpu MHz"]) if "cpu MHz" in info else None,
        "cache": info.get("cache size"),
        "virtualised": "hypervisor" in flags,
        "simd": [f for f in ("sse4_2", "avx2", "fma", "avx512f") if f in flags],
        "os": f"{platform.system()} {platform.release()}",
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": ca.__version__,
        "armsmc": __version__,
        "compiler": codegen._compiler_id(cc) if cc else None,
        "cflags": list(codegen.CFLAGS),
    }


def _timed(
    fn: Callable[[], Any], repeats: int, budget_s: float, warmup: bool = True
) -> tuple[dict, Any]:
    """Median/min wall time of ``fn()`` over ``repeats`` runs (fewer if over budget), after
    one untimed call (``warmup``: page faults, lazy binding, first-call set-up)."""
    stats, outs = _timed_together({"f": fn}, repeats, budget_s, warmup)
    return stats["f"], outs["f"]


def _timed_together(
    fns: dict[str, Callable[[], Any]], repeats: int, budget_s: float, warmup: bool = True
) -> tuple[dict[str, dict], dict[str, Any]]:
    """:func:`_timed` of several functions, called in turn in every round so that their
    ratios see the same conditions (other load on the machine comes and goes); also the
    CPU parallelism of each (process CPU time over wall time while it ran)."""
    outs = {k: f() for k, f in fns.items()} if warmup else dict.fromkeys(fns)
    times: dict[str, list[float]] = {k: [] for k in fns}
    cpu = dict.fromkeys(fns, 0.0)
    start = time.perf_counter()
    while min(len(v) for v in times.values()) < repeats:
        for k, f in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            outs[k] = f()
            times[k].append(time.perf_counter() - t0)
            cpu[k] += time.process_time() - c0
        if time.perf_counter() - start > budget_s:
            break
    stats = {
        k: {
            "median_ms": 1e3 * statistics.median(v),
            "min_ms": 1e3 * min(v),
            "runs": len(v),
            "cpu_parallelism": cpu[k] / sum(v),
        }
        for k, v in times.items()
    }
    return stats, outs


def _rel(a: float, b: float) -> float | None:
    """``|a − b| / |b|`` (0 when equal, None when not both finite)."""
    if a == b:
        return 0.0
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None
    return abs(a - b) / abs(b)


def _numpy_reference():
    """``benchmarks/numpy_reference.py`` of the source tree, or None if not present."""
    path = Path(__file__).resolve().parents[3] / "benchmarks" / "numpy_reference.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("armsmc_bench_numpy_reference", path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


class _Budget(Exception):
    """A solve_ivp run used up its right-hand-side evaluations."""


def _solve_ivp(nr, gains, scn, method: str, options: dict, max_nfev: int) -> dict:
    """One ``solve_ivp`` run on the NumPy reference's right-hand side (``d = 0``)."""
    from scipy.integrate import solve_ivp

    ctrl = nr.make_controller(
        "nsmc", gains.as_dict(), reaching=scn.reaching, switching=scn.switching, phi=scn.phi
    )
    f = nr.closed_loop_rhs(ctrl, dict(nr.DEFAULT_ARM))
    zero = np.zeros(2)
    state = {"nfev": 0, "t": 0.0}

    def fun(t, x):
        state["nfev"] += 1
        state["t"] = max(state["t"], t)
        if state["nfev"] > max_nfev:
            raise _Budget
        return f(t, x, zero)

    x0 = np.array([*scn.q0, *scn.dq0, 0.0, 0.0])
    t0 = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            sol = solve_ivp(fun, (0.0, scn.horizon), x0, method=method, **options)
        finished = bool(sol.status == 0)
        J = float(np.sqrt(sol.y[4, -1]) + np.sqrt(sol.y[5, -1])) if finished else math.nan
        message, steps = sol.message, int(sol.t.size - 1)
    except _Budget:
        finished, J, steps = False, math.nan, None
        message = f"stopped after {max_nfev} right-hand-side evaluations"
    wall = time.perf_counter() - t0
    return {
        "method": method,
        "options": {k: v for k, v in options.items()},
        "ms": 1e3 * wall,
        "finished": finished,
        "t_reached": scn.horizon if finished else state["t"],
        "nfev": min(state["nfev"], max_nfev),
        "steps": steps,
        "J": J,
        "message": message,
    }


def _benchmarks_module(name: str):
    """``benchmarks/<name>.py`` of the source tree, or None if not present."""
    path = Path(__file__).resolve().parents[3] / "benchmarks" / f"{name}.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location(f"armsmc_bench_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def native_cache() -> Path:
    """Where the native references' executables are cached (beside the libraries)."""
    from ..io import private_cache_dir

    return private_cache_dir(create=True) / "native"


def _ratios(res: dict[str, Any], one: dict, batch: dict, scn) -> dict[str, Any]:
    """The ratios between the numbers of this run (and what the floor says they could be)."""
    c_ms = res["c_rollout"]["median_ms"]
    ratios = {
        "c_rollout_ms": c_ms,
        "c_raw_call_ms": one["raw"]["median_ms"],
        "vm_over_c": res["casadi_vm"]["median_ms"] / c_ms,
        "general_over_specialised": res["c_rollout_general"]["median_ms"] / c_ms,
        "one_core_batch_ms_per_rollout": batch["one_core"]["ms_per_rollout"],
        "all_cores_batch_ms_per_rollout": batch["all_cores"]["ms_per_rollout"],
        "all_cores_over_one_core": batch["one_core"]["median_ms"] / batch["all_cores"]["median_ms"],
        "tuning_wall_s": res["tuning"]["wall_s"],
        "march_native_speedup": res["flags"]["default"]["median_ms"]
        / res["flags"]["march_native"]["median_ms"],
        "measured_over_floor": res["floor"]["measured_over_floor"],
        # What the VM/C ratio could be at most with scalar libm calls: C doing nothing else.
        "vm_over_libm_floor": res["casadi_vm"]["median_ms"]
        / (res["floor"]["libm_ns"] * scn.n_steps / 1e6),
        # The VM/C ratio of a C rollout at the throughput floor (plus the measured cost of
        # the Python call around the bare library call), and what the 5x target asks of C.
        "vm_over_c_at_floor": res["casadi_vm"]["median_ms"]
        / (res["floor"]["rollout_floor_ms"] + max(c_ms - one["raw"]["median_ms"], 0.0)),
        "c_step_ns_for_vm_target": 1e6
        * (res["casadi_vm"]["median_ms"] / 5.0 - max(c_ms - one["raw"]["median_ms"], 0.0))
        / scn.n_steps,
    }
    ratios["tune_s"] = res["tuning"]["wall_s"]
    ratios["tune_vector_s"] = res["tuning_vector"]["wall_s"]
    ratios["rss_mb_2e6_steps"] = res.get("memory", {}).get("peak_rss_mb")
    nat = res.get("native_c")
    if nat and "median_ms" in nat:
        ratios["rollout_over_native_c"] = nat["c_rollout_in_turn_ms"] / nat["median_ms"]
        ratios["batch_over_native_c"] = batch["all_cores"]["ms_per_rollout"] / nat["median_ms"]
        ratios["batch_vector_over_native_c"] = (
            batch["all_cores_vector"]["ms_per_rollout"] / nat["median_ms"]
        )
        ratios["batch_scalar_over_native_c"] = (
            batch["all_cores_scalar"]["ms_per_rollout"] / nat["median_ms"]
        )
    if res["numpy_reference"] is not None:
        npr = res["numpy_reference"]
        ratios["numpy_over_c"] = npr["median_ms"] / npr["c_in_turn_ms"]
        ratios["numpy_over_c_all_cores_batch"] = (
            res["numpy_reference"]["median_ms"] / batch["all_cores"]["ms_per_rollout"]
        )
        ratios["solve_ivp_over_c"] = {
            f"{e['candidate']}: {r['method']} {_opts(r['options'])}": (
                r["ms"] / c_ms if r["finished"] else None
            )
            for e in res["solve_ivp"]
            for r in e["runs"]
        }
    return ratios


def _targets(ratios: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of :data:`TARGETS` with the measured value and whether it is met."""
    targets = []
    for key, bound, kind, what in TARGETS:
        v = ratios.get(key)
        met = None if v is None else (v <= bound if kind == "max" else v >= bound)
        targets.append(
            {"name": key, "what": what, "value": v, "target": bound, "kind": kind, "met": met}
        )
    return targets


def _cold_compile(source: str) -> float:
    """Seconds to compile ``source`` into an empty cache (a temporary ``$ARMSMC_CACHE``)."""
    from ..sim import codegen

    old = os.environ.get("ARMSMC_CACHE")
    with tempfile.TemporaryDirectory(prefix="armsmc-bench-cache-") as tmp:
        os.environ["ARMSMC_CACHE"] = tmp
        try:
            t0 = time.perf_counter()
            codegen.compile_library(source)
            return time.perf_counter() - t0
        finally:
            if old is None:
                del os.environ["ARMSMC_CACHE"]
            else:
                os.environ["ARMSMC_CACHE"] = old


def _opts(options: dict) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in options.items()) or "default tolerances"


def _linearity(hz: list[dict], pop: list[dict]) -> dict:
    """Linear fits of time against steps and against population, and how much a quadratic
    term would add at the largest size (share of the measured time)."""

    def fit(x, y):
        x, y = np.asarray(x, float), np.asarray(y, float)
        lin = np.polyfit(x, y, 1)
        quad = np.polyfit(x, y, 2) if len(x) >= 3 else np.zeros(3)
        return {
            "slope": float(lin[0]),
            "intercept": float(lin[1]),
            "quadratic_share_at_max": float(quad[0] * x.max() ** 2 / y[x.argmax()]),
        }

    out = {"fit_horizon": fit([h["n_steps"] for h in hz], [h["median_ms"] for h in hz])}
    for label in ("one_core", "all_cores"):
        out[f"fit_population_{label}"] = fit(
            [p["n"] for p in pop], [p[label]["median_ms"] for p in pop]
        )
    return out
