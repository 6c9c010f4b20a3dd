"""``armsmc bench``: how fast one rollout and one tuning run, against NumPy, solve_ivp, the VM.

Everything is measured in one process and one run, on the paper scenario (NSMC with the
EGWO gains of Table 1, T = 10 s, dt = 1 ms, RK4, no disturbance):

``numpy``
    The independent NumPy reference ``benchmarks/numpy_reference.simulate(...,
    record=False)`` (same equations, same RK4), the loop a user would otherwise write.
``solve_ivp``
    ``scipy.integrate.solve_ivp`` on the same right-hand side (the NumPy reference's
    ``closed_loop_rhs``), with RK45 at ``max_step = dt`` (the RK4 rollout's resolution), and
    RK45, LSODA and Radau at their default tolerances, for two candidates: the paper's (it
    never reaches the sliding surface within 10 s, so the right-hand side stays smooth) and
    the optimum of the tuning below (good gains reach ``s = 0`` early, where the ``sign``
    law makes the right-hand side discontinuous; the report says when). A run that needs
    more than a budget of right-hand-side evaluations is stopped and reported as
    unfinished, with how far it got.
``vm``
    The same CasADi functions in CasADi's virtual machine (no C compiler).
``c``
    The generated C (the libraries :func:`armsmc.sim.simulate.rollout` uses): one rollout,
    through the Python API and as the bare library call; the general closed loop (without
    the nominal-plant specialisation) for comparison; a batch of 20 candidates in one call
    (``armsmc_batch``) on one core and on all cores; the wall time of a full 20 × 100 EGWO
    tuning (``optimize.minimize(..., batch=True)`` over :func:`~armsmc.sim.simulate.rollout_batch`).

``native``
    Two references outside armsmc, in ``benchmarks/`` (:mod:`benchmarks.native`): a
    hand-written scalar C loop of the same closed loop (plain C, ``-O3 -march=native``, the
    same RK4 and NSMC law; its ``J`` is compared with ours), run in turn with the C rollout;
    the goals of issue 26 are ratios to it.
``lanes``
    Populations in the vector lanes of :mod:`armsmc.sim.lanes`: a batch of 20 on all cores
    with exact lanes (the default, bit-identical), vector lanes (libmvec) and the scalar
    loop, in turn; the tuning again with vector lanes.

Also: the same library compiled with ``-march=native`` (and with ``-ffp-contract=off``) to
show what per-machine flags would buy and what FMA contraction does to the results; the
floor (operations per RK4 step counted in the generated step function, times what this CPU
needs per operation, measured by a small C program compiled here; :mod:`armsmc.experiments.floor`);
and the scaling of the cost with the horizon and with the population size (a PNG).

Times are medians over repeats (``time.perf_counter``); ratios are taken between numbers of
the same run. The machine (CPU model, cores, load average), the Python, NumPy, SciPy and
CasADi versions, the compiler and its flags are recorded. Outputs: ``bench.json``,
``README.md`` and ``scaling.png`` in ``--out-dir`` (default ``runs/bench``; ``--quick``,
for tests, uses a tiny horizon and writes nothing unless ``--out-dir`` is given), written
by :mod:`armsmc.reports.bench`; the command line is :mod:`armsmc.cli.bench`.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from .bench_util import (  # noqa: F401  (TARGETS, machine, native_cache: re-exported)
    TARGETS,
    _benchmarks_module,
    _Budget,
    _cold_compile,
    _linearity,
    _numpy_reference,
    _opts,
    _ratios,
    _rel,
    _solve_ivp,
    _targets,
    _timed,
    _timed_together,
    machine,
    native_cache,
)
from .floor import (
    critical_path,
    floor_estimate,
    libm_costs,
    op_counts,
    simd_costs,
)

__all__ = [
    "BenchConfig",
    "critical_path",
    "floor_estimate",
    "machine",
    "op_counts",
    "run",
]

SCHEMA = "armsmc.bench/1"


@dataclass(frozen=True)
class BenchConfig:
    """What one ``armsmc bench`` run measures.

    Attributes
    ----------
    quick : bool
        Tiny horizon and few repeats (for tests); the targets are then not meaningful.
    horizon : float
        T of the main measurements [s].
    repeats : int
        Repeats of the fast measurements (C, VM); slow ones (NumPy, solve_ivp) run fewer
        times within ``budget_s``.
    budget_s : float
        Time budget of the repeats of one measurement (at least one run is always made).
    n_batch : int
        Population of the batch measurements.
    n_agents, max_iter : int
        The tuning run.
    ivp_max_nfev : int
        Right-hand-side evaluations after which a ``solve_ivp`` run is stopped.
    horizons : tuple of float
        Horizons of the scaling figure [s].
    populations : tuple of int
        Population sizes of the scaling figure.
    seed : int
        Seed of the tuning and of the random batch.
    """

    quick: bool = False
    horizon: float = 10.0
    repeats: int = 15
    budget_s: float = 6.0
    n_batch: int = 20
    n_agents: int = 20
    max_iter: int = 100
    ivp_max_nfev: int = 200_000
    horizons: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0, 20.0)
    populations: tuple[int, ...] = (1, 2, 5, 10, 20, 40, 80)
    seed: int = 0

    @classmethod
    def make(cls, quick: bool = False, repeats: int | None = None) -> BenchConfig:
        """The full configuration, or the quick one; ``repeats`` overrides the default."""
        if repeats is not None and (
            isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1
        ):
            raise ParameterError(f"repeats must be an integer >= 1; got {repeats!r}")
        if quick:
            cfg = cls(
                quick=True,
                horizon=0.2,
                repeats=3,
                budget_s=1.0,
                n_batch=4,
                n_agents=4,
                max_iter=3,
                ivp_max_nfev=5_000,
                horizons=(0.05, 0.1, 0.2),
                populations=(1, 2, 4),
            )
        else:
            cfg = cls()
        return cfg if repeats is None else cls(**{**asdict(cfg), "repeats": repeats})


# --------------------------------------------------------------------------- machine


# --------------------------------------------------------------------------- timing


# --------------------------------------------------------------------------- references


# --------------------------------------------------------------------------- floor


# --------------------------------------------------------------------------- run


def run(config: BenchConfig | None = None, progress: Callable[[str], None] | None = None) -> dict:
    """Run every measurement of ``config`` and return the result (JSON-able dict).

    Parameters
    ----------
    config : BenchConfig, optional
        Default: the full benchmark.
    progress : callable, optional
        ``progress(message)`` before each measurement.

    Returns
    -------
    dict
        ``schema``, ``config``, ``scenario``, ``machine``, ``results``, ``ratios``,
        ``targets`` (see ``reports/bench/README.md``).
    """
    from ..control.scenario import PAPER, preset

    cfg = config or BenchConfig.make()
    say = progress or (lambda msg: None)
    load0 = os.getloadavg()
    scn = PAPER.replace(horizon=cfg.horizon)
    g = preset("nsmc-egwo")
    res: dict[str, Any] = {}
    rep, budget = cfg.repeats, cfg.budget_s

    ctx = _Context(cfg, say, scn, g, rep, budget, res)
    _cold_start(ctx)
    one, lib, gen_lib, ins, J_c = _one_rollout(ctx)
    nr = _numpy(ctx, J_c)
    _native(ctx, J_c)
    batch, bounds, cores, rng = _batches(ctx)
    tuned = _tuning(ctx)
    _tuning(ctx, lanes="vector")
    _memory(ctx)
    if nr is not None:
        _solve_ivps(ctx, nr, tuned)
    _flags(ctx, lib, ins, J_c)
    _floor(ctx, lib, gen_lib, one)
    _scaling(ctx, bounds, rng, cores)
    _instructions(ctx, lib, gen_lib)
    ratios = _ratios(res, one, batch, scn)
    targets = _targets(ratios)
    return {
        "schema": SCHEMA,
        **_summary(res, lib),
        "config": asdict(cfg),
        "scenario": {
            "name": scn.name,
            "controller": "nsmc",
            "candidate": "nsmc-egwo",
            "gains": g.as_dict(),
            "horizon": scn.horizon,
            "dt": scn.dt,
            "n_steps": scn.n_steps,
            "integrator": "RK4 (fixed step)",
            "reaching": scn.reaching,
            "switching": scn.switching,
            "noise_std": scn.noise_std,
        },
        "machine": {
            **machine(),
            "loadavg_start": list(load0),
            "loadavg_end": list(os.getloadavg()),
        },
        "results": res,
        "ratios": ratios,
        "targets": targets,
    }


@dataclass
class _Context:
    """What every stage of :func:`run` reads (and ``res``, the results it adds to)."""

    cfg: BenchConfig
    say: Callable[[str], None]
    scn: Any
    g: Any
    rep: int
    budget: float
    res: dict[str, Any]


def _cold_start(ctx: _Context):
    """The cold start: derivation, code generation and compilation into an empty cache."""

    from ..control import laws
    from ..control.laws import LawSpec
    from ..sim import codegen
    from ..sim.codegen import BuildKey

    say = ctx.say
    scn = ctx.scn
    res = ctx.res
    # --- cold start: derivation, code generation, compilation
    say("cold start: derive the model, generate and compile the rollout library")
    t0 = time.perf_counter()
    laws._model_functions()
    derive_s = time.perf_counter() - t0
    key = BuildKey(LawSpec.for_rollout(scn, "nsmc"))
    t0 = time.perf_counter()
    src = codegen.generate_source(key)
    generate_s = time.perf_counter() - t0
    compile_s = _cold_compile(src)
    res["cold_start"] = {
        "derive_s": derive_s,
        "generate_s": generate_s,
        "compile_s": compile_s,
        "source_bytes": len(src.encode()),
    }


def _one_rollout(ctx: _Context):
    """One rollout: generated C (API and bare call), the general closed loop and the VM, in turn."""

    from ..sim import simulate

    say = ctx.say
    scn = ctx.scn
    g = ctx.g
    rep = ctx.rep
    budget = ctx.budget
    res = ctx.res
    # --- one rollout: generated C (API and bare call), general closed loop, VM; in turn
    lib = simulate.library(scn, "nsmc", backend="c")
    gen_lib = simulate.library(scn, "nsmc", backend="c", specialise=False)
    ins = simulate._inputs(scn, g, None)
    say("one rollout: generated C, general closed loop and CasADi VM, in turn")
    one, outs = _timed_together(
        {
            "c": lambda: simulate.rollout(scn, g, backend="c"),
            "raw": lambda: lib.call("armsmc_rollout", *ins),
            "general": lambda: simulate.rollout(scn, g, backend="c", specialise=False),
            "vm": lambda: simulate.rollout(scn, g, backend="vm"),
        },
        rep,
        3 * budget,
    )
    J_c = outs["c"].J
    res["c_rollout"] = {**one["c"], "raw_call": one["raw"], "J": J_c,
                        "library_spec": lib.key.spec.tag}  # fmt: skip
    res["c_rollout_general"] = {**one["general"], "J": outs["general"].J,
                                "library_spec": gen_lib.key.spec.tag,
                                "rel_diff_J": _rel(outs["general"].J, J_c)}  # fmt: skip
    res["casadi_vm"] = {**one["vm"], "J": outs["vm"].J, "rel_diff_J": _rel(outs["vm"].J, J_c)}

    return one, lib, gen_lib, ins, J_c


def _numpy(ctx: _Context, J_c):
    """The NumPy reference, in turn with C rollouts (None when it is not in the source tree)."""

    from ..sim import simulate

    say = ctx.say
    scn = ctx.scn
    g = ctx.g
    budget = ctx.budget
    res = ctx.res
    # --- NumPy reference (in turn with C rollouts, for the ratio) and solve_ivp below
    nr = _numpy_reference()
    if nr is None:
        res["numpy_reference"] = None
        res["solve_ivp"] = []
    else:
        say("NumPy reference: one rollout (in turn with C rollouts)")
        pair, pouts = _timed_together(
            {
                "numpy": lambda: nr.simulate("nsmc", g.as_dict(), dt=scn.dt, T=scn.horizon,
                                             record=False),
                "c": lambda: simulate.rollout(scn, g, backend="c"),
            },
            3,
            budget,
            warmup=False,
        )  # fmt: skip
        J_np = pouts["numpy"]["J"]
        res["numpy_reference"] = {**pair["numpy"], "J": J_np, "rel_diff_J": _rel(J_np, J_c),
                                  "c_in_turn_ms": pair["c"]["median_ms"]}  # fmt: skip

    return nr


def _batches(ctx: _Context):
    """Batches of ``n_batch`` candidates on one core and on all cores."""

    from ..control.scenario import GAIN_NAMES
    from ..sim import simulate

    cfg = ctx.cfg
    say = ctx.say
    scn = ctx.scn
    g = ctx.g
    rep = ctx.rep
    budget = ctx.budget
    res = ctx.res
    # --- batches: one core and all cores
    rng = np.random.default_rng(cfg.seed)
    bounds = np.array([scn.bounds_dict[n] for n in GAIN_NAMES])
    X = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * rng.random((cfg.n_batch, len(GAIN_NAMES)))
    X[0] = g.law_vector()
    say(f"C: batch of {cfg.n_batch} on one core and on all cores")
    cores = {"one_core": 1, "all_cores": 0}
    variants = {label: (threads, "exact") for label, threads in cores.items()}
    variants |= {"all_cores_vector": (0, "vector"), "all_cores_scalar": (0, "off")}
    tbs, Jbs = _timed_together(
        {
            label: (
                lambda t=threads, m=mode: simulate.rollout_batch(
                    scn, "nsmc", X, threads=t, backend="c", lanes=m
                )
            )
            for label, (threads, mode) in variants.items()
        },
        rep,
        2 * budget,
    )
    batch = {}
    for label, (threads, mode) in variants.items():
        tb = tbs[label]
        J = np.asarray(Jbs[label], float)
        Jref = np.asarray(Jbs["all_cores_scalar"], float)
        ok = np.isfinite(Jref)
        batch[label] = {
            **tb,
            "n": cfg.n_batch,
            "lanes": mode,
            "threads": max(1, min(threads or (os.cpu_count() or 1), cfg.n_batch)),
            "ms_per_rollout": tb["median_ms"] / cfg.n_batch,
            "rollouts_per_s": 1e3 * cfg.n_batch / tb["median_ms"],
            "J0": float(J[0]),
            "bitwise_equal_to_scalar": bool(np.array_equal(J, Jref)),
            "max_rel_diff_J_to_scalar": float(
                np.max(np.abs(J[ok] - Jref[ok]) / np.abs(Jref[ok])) if ok.any() else 0.0
            ),
        }
    res["c_batch"] = batch

    return batch, bounds, cores, rng


def _tuning(ctx: _Context, lanes: str = "exact"):
    """A full EGWO tuning over batched C rollouts (``lanes``: see
    :func:`~armsmc.sim.simulate.rollout_batch`); returns the tuned gains."""

    from ..control.scenario import GAIN_NAMES, Gains
    from ..sim import simulate
    from ..tuning import optimize

    cfg = ctx.cfg
    say = ctx.say
    scn = ctx.scn
    g = ctx.g
    res = ctx.res
    # --- tuning
    say(f"C: EGWO tuning {cfg.n_agents} x {cfg.max_iter}")
    lo_hi = [tuple(scn.bounds_dict[n]) for n in GAIN_NAMES]
    simulate.rollout_batch(
        scn, "nsmc", np.tile(g.law_vector(), (cfg.n_agents, 1)), backend="c", lanes=lanes
    )
    t0, cpu0 = time.perf_counter(), time.process_time()
    opt = optimize.minimize(
        lambda P: simulate.rollout_batch(scn, "nsmc", P, backend="c", lanes=lanes),
        lo_hi,
        method="egwo",
        n_agents=cfg.n_agents,
        max_iter=cfg.max_iter,
        seed=cfg.seed,
        batch=True,
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    res["tuning" if lanes == "exact" else f"tuning_{lanes}"] = {
        "method": "egwo",
        "lanes": lanes,
        "n_agents": cfg.n_agents,
        "max_iter": cfg.max_iter,
        "seed": cfg.seed,
        "nfev": int(opt.nfev),
        "wall_s": wall,
        "cpu_parallelism": cpu / wall,
        "rollouts_per_s": opt.nfev / wall,
        "J": float(opt.fun),
        "x": dict(zip(GAIN_NAMES, map(float, opt.x), strict=True)),
    }
    tuned = Gains.from_vector("nsmc", opt.x)

    return tuned


def _native(ctx: _Context, J_c):
    """The hand-written scalar C loop of ``benchmarks/paper_loop.c``, in turn with the C
    rollout (two rounds; its own timer, ``repeats`` runs a round)."""
    from ..sim import simulate

    res, scn, g = ctx.res, ctx.scn, ctx.g
    nat = _benchmarks_module("native")
    res["native_c"] = None
    if nat is None:
        return
    ctx.say("native references: the hand-written C loop, in turn with the C rollout")
    reps = max(3, ctx.rep)
    try:
        rounds = []
        for _ in range(2):
            r = nat.paper_loop(native_cache(), reps, g.law_vector(), steps=scn.n_steps)
            ours, _ = _timed(lambda: simulate.rollout(scn, g, backend="c"), reps, ctx.budget)
            rounds.append((r, ours["median_ms"]))
    except (RuntimeError, OSError) as exc:
        res["native_c"] = {"error": str(exc)[:300]}
        return
    res["native_c"] = {
        "source": "benchmarks/paper_loop.c",
        "flags": rounds[0][0]["flags"],
        "median_ms": statistics.median(r["median_ms"] for r, _ in rounds),
        "min_ms": min(r["min_ms"] for r, _ in rounds),
        "J": rounds[0][0]["J"],
        "rel_diff_J": _rel(rounds[0][0]["J"], J_c),
        "c_rollout_in_turn_ms": statistics.median(o for _, o in rounds),
    }


def _memory(ctx: _Context):
    """Peak RSS of a fresh process running one rollout of 2·10⁶ steps (2000 s at 1 ms)."""
    import json
    import subprocess
    import sys

    steps = 20_000 if ctx.cfg.quick else 2_000_000
    ctx.say(f"memory: peak RSS of one rollout of {steps} steps (a fresh process)")
    code = (
        "import json, resource\n"
        "from armsmc.params import PAPER, preset\n"
        "from armsmc.sim.simulate import rollout\n"
        f"scn = PAPER.replace(horizon={steps} * PAPER.dt)\n"
        "r = rollout(scn, preset('nsmc-egwo'), backend='c')\n"
        "print(json.dumps({'J': r.J, 'rss_kb': resource.getrusage(resource.RUSAGE_SELF)"
        ".ru_maxrss}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=1800)  # fmt: skip
    if out.returncode != 0:
        ctx.res["memory"] = {"error": out.stderr.strip()[-300:]}
        return
    d = json.loads(out.stdout.strip().splitlines()[-1])
    ctx.res["memory"] = {"steps": steps, "peak_rss_mb": d["rss_kb"] / 1024, "J": d["J"]}


def _instructions(ctx: _Context, lib, gen_lib):
    """SX instructions of the step functions that ran (specialised and general)."""
    from ..sim import codegen

    ctx.res["sx_instructions"] = {
        lib.key.spec.tag: codegen.step_function(lib.key.spec).n_instructions(),
        gen_lib.key.spec.tag: codegen.step_function(gen_lib.key.spec).n_instructions(),
    }


def _summary(res: dict[str, Any], lib) -> dict[str, Any]:
    """The headline fields of issue 26 at the top of the result."""
    b = res["c_batch"]
    lane_lib = lib.lanes("exact")
    return {
        "rollout_ms": res["c_rollout"]["median_ms"],
        "batch_rollout_ms": b["all_cores"]["ms_per_rollout"],
        "batch_rollout_vector_ms": b["all_cores_vector"]["ms_per_rollout"],
        "lanes": {
            "used": lane_lib is not None,
            "mode": "exact",
            "L": None if lane_lib is None else lane_lib.lanes,
            "isa": None if lane_lib is None else ("avx2" if lane_lib.avx2 else "sse2"),
        },
        "tune_s": res["tuning"]["wall_s"],
        "tune_vector_s": res["tuning_vector"]["wall_s"],
        "sx_instructions": res["sx_instructions"],
    }


def _solve_ivps(ctx: _Context, nr, tuned):
    """``solve_ivp`` for the paper's candidate and for the tuned one."""

    from ..sim import simulate

    cfg = ctx.cfg
    say = ctx.say
    scn = ctx.scn
    g = ctx.g
    res = ctx.res
    # --- solve_ivp, for the paper's candidate and for the tuned one
    ivp = []
    methods = (("RK45", {"max_step": scn.dt}), ("RK45", {}), ("LSODA", {}), ("Radau", {}))
    for name, cand in (("paper (nsmc-egwo)", g), ("tuned optimum", tuned)):
        sim = simulate.simulate(scn, cand, backend="c")
        band = cand.Ks * scn.dt  # |s| that one RK4 step of ṡ = −K_s sign(s) can cross
        on = np.abs(sim.s) <= band
        sw = np.diff(np.sign(sim.s), axis=0) != 0
        entry = {
            "candidate": name,
            "gains": cand.as_dict(),
            "J_rk4": sim.J,
            "surface_band": band,
            "reaches_surface_t": [float(sim.t[c].min()) if c.any() else None for c in on.T],
            "sign_changes_of_s": sw.sum(axis=0).tolist(),
            "runs": [],
        }
        for method, opts in methods:
            say(f"solve_ivp {method} {opts or 'default tolerances'} ({name})")
            r = _solve_ivp(nr, cand, scn, method, opts, cfg.ivp_max_nfev)
            r["rel_diff_J_vs_rk4"] = _rel(r["J"], sim.J) if r["finished"] else None
            entry["runs"].append(r)
        ivp.append(entry)
    res["solve_ivp"] = ivp


def _flags(ctx: _Context, lib, ins, J_c):
    """Per-machine flags: the same rollout library, timed in turn with the default build."""
    import casadi as ca

    from ..sim import codegen
    from ..sim.codegen import Library

    say = ctx.say
    rep = ctx.rep
    budget = ctx.budget
    res = ctx.res
    # --- per-machine flags (the same rollout library, timed in turn with the default build)
    say("C: -march=native variants")
    variants = {
        "default": (),
        "march_native": ("-march=native",),
        "march_native_no_fma_contraction": ("-march=native", "-ffp-contract=off"),
    }
    lib_src = codegen.generate_source(lib.key)
    calls = {}
    for label, extra in variants.items():
        path = codegen.compile_library(lib_src, flags=(*codegen.CFLAGS, *extra))
        fns = {n: ca.external(n, str(path)) for n in ("armsmc_step", "armsmc_signals1")}
        nl = Library(lib.key, "c", fns, path)
        calls[label] = lambda nl=nl: nl.call("armsmc_rollout", *ins)
    tflags, fouts = _timed_together(calls, rep, 2 * budget)
    res["flags"] = {}
    for label, extra in variants.items():
        Jn = float(fouts[label][0].item())
        res["flags"][label] = {**tflags[label], "flags": [*codegen.CFLAGS, *extra], "J": Jn,
                               "rel_diff_J": _rel(Jn, J_c),
                               "bitwise_equal_J": Jn == J_c}  # fmt: skip


def _floor(ctx: _Context, lib, gen_lib, one):
    """The floor: operation counts, libm costs, the latency bound, the SIMD estimate."""

    from ..sim import codegen

    cfg = ctx.cfg
    say = ctx.say
    scn = ctx.scn
    res = ctx.res
    # --- floor
    say("floor: operation counts and libm costs")
    step = codegen.step_function(lib.key.spec)
    counts = op_counts(step)
    costs = libm_costs(200_000 if cfg.quick else 2_000_000)
    fl = floor_estimate(counts, costs)
    measured_ns = 1e6 * one["raw"]["median_ms"] / scn.n_steps
    res["floor"] = {
        "step_function": lib.key.spec.tag,
        "ops_per_step": counts,
        "costs": costs,
        **fl,
        "rollout_floor_ms": fl["step_ns"] * scn.n_steps / 1e6,
        "measured_step_ns": measured_ns,
        "measured_over_floor": measured_ns / fl["step_ns"],
    }
    res["floor"]["critical_path"] = critical_path(step, costs)
    gstep = codegen.step_function(gen_lib.key.spec)
    gcounts = op_counts(gstep)
    res["floor"]["ops_per_step_general"] = gcounts
    res["floor"]["critical_path_general"] = critical_path(gstep, costs)
    simd = simd_costs(20 if cfg.quick else 200)
    if simd is not None:
        fs = floor_estimate(counts, simd)
        res["floor"]["simd_estimate"] = {
            "costs": simd,
            **fs,
            "rollout_floor_ms": fs["step_ns"] * scn.n_steps / 1e6,
        }


def _scaling(ctx: _Context, bounds, rng, cores):
    """The scaling of the cost with the horizon and with the population."""

    from ..control.scenario import GAIN_NAMES, PAPER
    from ..sim import simulate

    cfg = ctx.cfg
    say = ctx.say
    scn = ctx.scn
    g = ctx.g
    rep = ctx.rep
    budget = ctx.budget
    res = ctx.res
    # --- scaling
    say("scaling with the horizon and the population")
    hz = []
    for T in cfg.horizons:
        s2 = PAPER.replace(horizon=T)
        l2 = simulate.library(s2, "nsmc", backend="c")
        i2 = simulate._inputs(s2, g, None)
        t2, _ = _timed(lambda l2=l2, i2=i2: l2.call("armsmc_rollout", *i2), rep, budget)
        hz.append(
            {
                "horizon": T,
                "n_steps": s2.n_steps,
                **t2,
                "ns_per_step": 1e6 * t2["median_ms"] / s2.n_steps,
            }
        )
    pop = []
    for n in cfg.populations:
        Xn = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * rng.random((n, len(GAIN_NAMES)))
        tps, _ = _timed_together(
            {
                label: (
                    lambda Xn=Xn, t=threads: simulate.rollout_batch(
                        scn, "nsmc", Xn, threads=t, backend="c"
                    )
                )
                for label, threads in cores.items()
            },
            max(3, rep // 3),
            budget,
        )
        row = {"n": n}
        for label in cores:
            row[label] = {**tps[label], "ms_per_rollout": tps[label]["median_ms"] / n}
        pop.append(row)
    res["scaling"] = {"horizon": hz, "population": pop, **_linearity(hz, pop)}
