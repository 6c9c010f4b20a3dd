"""``armsmc bench --arm NAME|FILE``: how fast one arm runs, and how that grows with joints.

For each arm asked for (one, or ``planar-1 … planar-6``), on its default scenario
(:func:`armsmc.params.default_scenario`, NSMC, T = 10 s, dt = 1 ms, RK4): the model's
derivation (the cached SymPy model, then its CasADi functions), the generated C (size and
time to generate) and a cold compile into an empty cache, one rollout of the specialised
closed loop (plant = nominal model) and of the general one (a plant 10 % heavier at the
tip) in generated C and in the CasADi VM, and a 20 × 100 EGWO tuning (quick: 5 × 3). The
paper-only measurements of :mod:`armsmc.experiments.bench` (the NumPy reference,
``solve_ivp``, the floor estimate) are not repeated here.

A described arm (a shipped arm or a file) is measured the same way, with a cold start
instead of the SymPy model (the file read, the Newton–Euler/CRBA functions built, code
generated and compiled: the targets of README "Arms"), the general loop as *the* rollout
(friction and the plant 10 % heavier in its last link's mass parameter), and beside it, for
a URDF arm when Pinocchio is installed, Pinocchio's ``rnea`` and ``aba`` on the rollout's
own states: four of each per RK4 step, as the compiled step evaluates the law (inverse
dynamics) and the plant (forward dynamics) four times, less the Python call overhead
measured by the same loop around a no-op.

And (issue 26): ``batch_rollout_ms``, per rollout in a population of 20 on all cores with
exact lanes (the default), vector lanes and the scalar loop, timed in turn; ``tune_s`` (the
20 × 100 tuning above, exact lanes) and ``tune_vector_s``; the SX instructions of the step
and of the plant's forward dynamics by CRBA + solve and by the articulated-body algorithm
(``sx_instructions``, and the method the plant uses); and for a URDF arm, when a C++ compiler
and Pinocchio's headers are installed, the same closed loop in Pinocchio's C++
(``benchmarks/pinocchio_loop.cpp``: ``rnea`` law, ``aba`` plant, RK4, ``-O3``), timed in turn
with the rollout.
"""

from __future__ import annotations

import os
import time
from typing import Any

from .. import __version__
from ..control.scenario import default_scenario
from ..params import arm_joints
from .bench import _cold_compile, _timed, machine

SCHEMA = "armsmc.bench.arms/1"
ARMS = tuple(f"planar-{n}" for n in range(1, 7))


def tip_mass_parameter(arm: str) -> str:
    """The parameter that is the last link's mass: ``Mn`` of a planar arm, the name the
    description gives the last link's mass (a URDF arm: ``mn``)."""
    from ..errors import ParameterError
    from ..models.arm import describe

    d = describe(arm)
    if d.closed_form:  # a planar arm: its tip mass
        return f"M{arm_joints(arm)}"
    mass = d.joints[-1].link.mass
    if not isinstance(mass, str) or mass.startswith("-"):
        raise ParameterError(
            f"arm {d.name}: the last link's mass is not a parameter, so the bench cannot make "
            'the plant 10 % heavier there; name it (mass = "m_tip", [parameters])'
        )
    return mass


def heavy_plant(scn):
    """``scn`` with a plant 10 % heavier in the last link's mass."""
    tip = tip_mass_parameter(scn.arm.model)
    return scn.replace(plant=scn.arm.replace(**{tip: 1.1 * scn.arm.as_dict()[tip]}))


def _rollouts(scn, repeats: int, budget: float) -> dict[str, Any]:
    from ..sim.simulate import rollout

    g = scn.gains
    heavy = heavy_plant(scn)
    out = {}
    for label, s, backend in (("c_nominal", scn, "c"), ("c_general", heavy, "c"),
                              ("vm_nominal", scn, "vm")):  # fmt: skip
        stats, r = _timed(lambda s=s, b=backend: rollout(s, g, backend=b), repeats, budget)
        out[label] = {
            "ms": stats["median_ms"],
            "runs": stats["runs"],
            "J": r.J,
            "diverged": r.diverged,
        }
    return out


def cold_description(arm: str):
    """Read the arm's file afresh and build its Newton–Euler/CRBA functions (a cold start:
    no description or function cached)."""
    from ..control import base
    from ..models import arm as arms

    arms._DESCRIPTIONS.pop(arm, None)
    base._arm_functions.cache_clear()
    return arms.describe(arm)


def urdf_file(arm: str) -> str | None:
    """The URDF file behind ``arm`` (a shipped URDF arm or a URDF path), else ``None``."""
    from importlib.resources import files

    from ..models.arm import SHIPPED

    path = arm.partition("?")[0]
    if path in SHIPPED:
        path = str(files("armsmc") / "arms" / SHIPPED[path])
    return path if path.lower().endswith(".urdf") else None


def _pinocchio(scn, rollout_ms: float) -> dict[str, Any] | None:
    """Pinocchio's ``rnea`` + ``aba`` on the states of the heavy plant's rollout (see the
    module docstring); ``None`` without Pinocchio or for an arm that is not a URDF chain
    Pinocchio can load as a whole (a chain with ``tip`` or ``base`` is reduced by us)."""
    import numpy as np

    path = urdf_file(scn.arm.model)
    if path is None or "?" in scn.arm.model:
        return None
    try:
        import pinocchio as pin
    except ImportError:
        return None
    from ..sim.simulate import simulate

    heavy = heavy_plant(scn)
    sim = simulate(heavy, heavy.gains)
    model = pin.buildModelFromUrdf(path)
    if model.nv != scn.n:
        return None
    last = model.inertias[model.njoints - 1]
    model.inertias[model.njoints - 1] = pin.Inertia(
        1.1 * last.mass, np.array(last.lever), np.array(last.inertia)
    )
    data = model.createData()
    Q = np.ascontiguousarray(sim.q[:-1])
    V = np.ascontiguousarray(sim.dq[:-1])
    A = np.zeros(scn.n)
    T = np.ascontiguousarray(sim.tau[:-1])
    steps = Q.shape[0]

    def loop(f_rnea, f_aba):
        t0 = time.perf_counter()
        for k in range(steps):
            q, v, tau = Q[k], V[k], T[k]
            for _ in range(4):
                f_rnea(model, data, q, v, A)
                f_aba(model, data, q, v, tau)
        return time.perf_counter() - t0

    def noop(*a):
        return None

    total = min(loop(pin.rnea, pin.aba) for _ in range(3))
    overhead = min(loop(noop, noop) for _ in range(3))
    ms = 1e3 * max(total - overhead, 0.0)
    return {
        "version": pin.__version__,
        "steps": steps,
        "calls": 8 * steps,
        "total_ms": 1e3 * total,
        "python_overhead_ms": 1e3 * overhead,
        "ms": ms,
        "armsmc_over_pinocchio": rollout_ms / ms if ms > 0 else None,
    }


def _population(scn, rows: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    b = np.array([scn.bounds_dict[n] for n in scn.gain_names])
    X = b[:, 0] + (b[:, 1] - b[:, 0]) * rng.random((rows, len(scn.gain_names)))
    X[0] = scn.gains.law_vector()
    return X


def _batches(scn, repeats: int, budget: float, rows: int = 20) -> dict[str, Any]:
    """A population of ``rows`` on all cores: exact lanes, vector lanes, the scalar loop."""
    import numpy as np

    from ..sim.simulate import rollout_batch
    from .bench import _timed_together

    X = _population(scn, rows)
    modes = ("exact", "vector", "off")
    stats, outs = _timed_together(
        {m: (lambda m=m: rollout_batch(scn, "nsmc", X, threads=0, lanes=m)) for m in modes},
        repeats,
        budget,
    )
    ref = np.asarray(outs["off"], float)
    ok = np.isfinite(ref)
    out = {}
    for m in modes:
        J = np.asarray(outs[m], float)
        out[m] = {
            "ms_per_rollout": stats[m]["median_ms"] / rows,
            "cpu_parallelism": stats[m]["cpu_parallelism"],
            "bitwise_equal_to_scalar": bool(np.array_equal(J, ref)),
            "max_rel_diff_J_to_scalar": float(
                np.max(np.abs(J[ok] - ref[ok]) / np.abs(ref[ok])) if ok.any() else 0.0
            ),
        }
    return {"n": rows, **out}


def _instructions(scn, spec) -> dict[str, Any]:
    from ..control.base import forward_method, forward_method_counts
    from ..sim.codegen import step_function

    arm = scn.arm.model
    return {
        "step": step_function(spec).n_instructions(),
        "forward_dynamics": forward_method_counts(arm),
        "plant_method": forward_method(arm),
    }


def _pinocchio_cpp(scn, repeats: int, budget: float) -> dict[str, Any] | None:
    """The Pinocchio C++ loop of ``benchmarks/pinocchio_loop.cpp`` on a URDF arm (its own
    default scenario: the heavy plant), in turn with our rollout; None where it cannot run."""
    from ..sim.simulate import rollout
    from .bench import _benchmarks_module, _rel, native_cache

    path = urdf_file(scn.arm.model)
    nat = _benchmarks_module("native")
    if path is None or "?" in scn.arm.model or nat is None or not nat.pinocchio_available():
        return None
    heavy = heavy_plant(scn)
    try:
        rounds = []
        for _ in range(2):
            r = nat.pinocchio_loop(path, native_cache(), max(3, repeats // 2))
            ours, res = _timed(lambda: rollout(heavy, heavy.gains), repeats, budget)
            rounds.append((r, ours["median_ms"], res.J))
    except (RuntimeError, OSError) as exc:
        return {"error": str(exc)[:300]}
    import statistics

    med = statistics.median(r["median_ms"] for r, _, _ in rounds)
    ours = statistics.median(o for _, o, _ in rounds)
    return {
        "source": "benchmarks/pinocchio_loop.cpp",
        "flags": rounds[0][0]["flags"],
        "median_ms": med,
        "J": rounds[0][0]["J"],
        "rel_diff_J": _rel(rounds[0][0]["J"], rounds[0][2]),
        "rollout_in_turn_ms": ours,
        "rollout_over_pinocchio_cpp": ours / med,
    }


def _vector_tuning(scn, wolves: int, iterations: int) -> dict[str, Any]:
    """EGWO over the compiled gain vector in the scenario's box with vector lanes."""
    from ..sim.simulate import rollout_batch
    from ..tuning import optimize

    box = [tuple(scn.bounds_dict[n]) for n in scn.gain_names]
    t0 = time.perf_counter()
    opt = optimize.minimize(
        lambda P: rollout_batch(scn, "nsmc", P, lanes="vector"),
        box, method="egwo", n_agents=wolves, max_iter=iterations, seed=0, batch=True,
    )  # fmt: skip
    return {"wall_s": time.perf_counter() - t0, "nfev": int(opt.nfev), "J": float(opt.fun)}


def _tuning(scn, wolves: int, iterations: int) -> dict[str, Any]:
    from ..tuning.settings import TuneSettings
    from ..tuning.tune import tune

    st = TuneSettings(method="egwo", wolves=wolves, iterations=iterations, seed=0)
    t0 = time.perf_counter()
    res = tune(scn, st, executor="threads")
    return {
        "wall_s": time.perf_counter() - t0,
        "wolves": wolves,
        "iterations": iterations,
        "nfev": res.nfev,
        "J": res.J,
        "initial_J": res.initial_J,
    }


def measure(arm: str, *, quick: bool = False, repeats: int | None = None) -> dict[str, Any]:
    """Every measurement of one arm (see the module docstring)."""
    from ..control.base import _model_functions
    from ..control.laws import LawSpec
    from ..models.arm import describe
    from ..models.planar import derive_planar
    from ..sim import codegen
    from ..sim.codegen import BuildKey, load

    n = arm_joints(arm)
    described = not describe(arm).closed_form
    scn = default_scenario(arm)
    if quick:
        scn = scn.replace(horizon=0.2)
    rep = repeats or (3 if quick else 10)
    t0 = time.perf_counter()
    if described:
        cold_description(arm)
    else:
        derive_planar(n)
    derive_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _model_functions(arm)
    casadi_s = time.perf_counter() - t0
    key = BuildKey(LawSpec.for_rollout(heavy_plant(scn) if described else scn, "nsmc"))
    t0 = time.perf_counter()
    src = codegen.generate_source(key)
    generate_s = time.perf_counter() - t0
    compile_s = _cold_compile(src)
    wolves, iters = (5, 3) if quick else (20, 100)
    measured = heavy_plant(scn) if described else scn
    batches = _batches(measured, rep, 5.0 if quick else 30.0)
    tuning = _tuning(measured, wolves, iters)
    vtuning = _vector_tuning(measured, wolves, iters)
    pin_cpp = _pinocchio_cpp(scn, rep, 5.0 if quick else 30.0) if described else None
    lane_lib = load(BuildKey(LawSpec.for_rollout(measured, "nsmc")), "c").lanes("exact")
    return {
        "arm": arm,
        "joints": n,
        "horizon": scn.horizon,
        "dt": scn.dt,
        "model": {"derive_cached_s": derive_s, "casadi_functions_s": casadi_s},
        "codegen": {
            "source_bytes": len(src.encode()),
            "generate_s": generate_s,
            "compile_s": compile_s,
        },  # fmt: skip
        "rollout": (ro := _rollouts(scn, rep, 5.0 if quick else 30.0)),
        "described": described,
        "rollout_ms": ro["c_general"]["ms"] if described else ro["c_nominal"]["ms"],
        "cold_start_s": derive_s + casadi_s + generate_s + compile_s,
        "pinocchio": _pinocchio(scn, ro["c_general"]["ms"]) if described else None,
        "pinocchio_cpp": pin_cpp,
        "tuning": tuning,
        "tuning_vector": vtuning,
        "batch": batches,
        "batch_rollout_ms": batches["exact"]["ms_per_rollout"],
        "lanes": {
            "used": lane_lib is not None,
            "mode": "exact",
            "L": None if lane_lib is None else lane_lib.lanes,
            "isa": None if lane_lib is None else ("avx2" if lane_lib.avx2 else "sse2"),
        },
        "tune_s": tuning["wall_s"],
        "tune_vector_s": vtuning["wall_s"],
        "sx_instructions": _instructions(measured, key.spec),
    }


def run(arms=ARMS, *, quick: bool = False, repeats: int | None = None, progress=None) -> dict:
    """:func:`measure` of each arm in ``arms``, with the machine it ran on."""
    say = progress or (lambda msg: None)
    rows = []
    load0 = os.getloadavg()
    for arm in arms:
        say(f"{arm}: model, code generation, cold compile, rollouts, tuning")
        rows.append(measure(arm, quick=quick, repeats=repeats))
    return {
        "schema": SCHEMA,
        "armsmc_version": __version__,
        "quick": quick,
        "machine": {
            **machine(),
            "loadavg_start": list(load0),
            "loadavg_end": list(os.getloadavg()),
        },  # fmt: skip
        "arms": rows,
    }
