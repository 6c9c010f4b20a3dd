"""``armsmc bench --arm planar-N``: how fast one arm runs, and how that grows with joints.

For each arm asked for (one, or ``planar-1 … planar-6``), on its default scenario
(:func:`armsmc.params.default_scenario`, NSMC, T = 10 s, dt = 1 ms, RK4): the model's
derivation (the cached SymPy model, then its CasADi functions), the generated C (size and
time to generate) and a cold compile into an empty cache, one rollout of the specialised
closed loop (plant = nominal model) and of the general one (a plant 10 % heavier at the
tip) in generated C and in the CasADi VM, and a 20 × 100 EGWO tuning (quick: 5 × 3). The
paper-only measurements of :mod:`armsmc.experiments.bench` (the NumPy reference,
``solve_ivp``, the floor estimate) are not repeated here.
"""

from __future__ import annotations

import os
import time
from typing import Any

from .. import __version__
from ..params import arm_joints, default_scenario
from .bench import _cold_compile, _timed, machine

SCHEMA = "armsmc.bench.arms/1"
ARMS = tuple(f"planar-{n}" for n in range(1, 7))


def _rollouts(scn, repeats: int, budget: float) -> dict[str, Any]:
    from ..sim.simulate import rollout

    g = scn.gains
    tip = f"M{scn.n}"
    heavy = scn.replace(plant=scn.arm.replace(**{tip: 1.1 * scn.arm.as_dict()[tip]}))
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
    from ..models.planar import derive_planar
    from ..sim import codegen
    from ..sim.codegen import BuildKey

    n = arm_joints(arm)
    scn = default_scenario(arm)
    if quick:
        scn = scn.replace(horizon=0.2)
    rep = repeats or (3 if quick else 10)
    t0 = time.perf_counter()
    derive_planar(n)
    derive_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _model_functions(arm)
    casadi_s = time.perf_counter() - t0
    key = BuildKey(LawSpec.for_rollout(scn, "nsmc"))
    t0 = time.perf_counter()
    src = codegen.generate_source(key)
    generate_s = time.perf_counter() - t0
    compile_s = _cold_compile(src)
    wolves, iters = (5, 3) if quick else (20, 100)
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
        "rollout": _rollouts(scn, rep, 5.0 if quick else 30.0),
        "tuning": _tuning(scn, wolves, iters),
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
