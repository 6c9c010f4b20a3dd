"""The derivations of a described arm, compared: what ``armsmc derive --arm FILE`` runs.

For an :class:`~armsmc.models.description.ArmDescription`:

1. recursive Newton–Euler and composite rigid bodies (:mod:`armsmc.models.chain`): what the
   generated code uses;
2. the Lagrangian differentiated by CasADi's AD
   (:meth:`~armsmc.models.description.ArmDescription.lagrangian_functions`), any ``n``;
3. the SymPy Euler–Lagrange derivation (:mod:`armsmc.models.rigid`), for arms of at most
   :data:`armsmc.models.rigid.RIGID_SYMPY_MAX` joints whose closed form fits its budget
   (:class:`armsmc.models.rigid.SympyBudget`, ``--sympy-budget``; past it the closed form is
   skipped, with one line saying why, and paths 1 and 2 are still compared); up to
   :data:`armsmc.models.rigid_export.RIGID_EXPORT_MAX` joints its closed forms are also
   written, readable, to ``symbolic/<arm>.{json,md}``.

:func:`compare` evaluates ``B``, ``C q̇`` and ``G`` of each at seeded random states and at
the nominal parameters and at parameters moved by up to ±20 %, and reports the largest
relative difference (``|a − b| / max(1, |b|)``, elementwise) against path 1. They must agree
to :data:`TOLERANCE`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from .arm import describe

#: The agreement the derivations must reach (relative, see the module docstring).
TOLERANCE = 1e-10
#: States compared.
SAMPLES = 20


def _states(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.0, 2.0, n)])


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def _sympy_functions(desc, limit: int, budget):
    """``(functions, seconds, why not)``: the SymPy closed form as CasADi functions, or
    ``None`` with the reason."""
    from .rigid import SympyBudgetExceeded, derive_rigid

    if desc.n > limit:
        why = (f"{desc.n} joints > {limit}, the limit of the SymPy derivation, "
               "models.rigid.RIGID_SYMPY_MAX")  # fmt: skip
        return None, None, why
    t0 = time.perf_counter()
    try:
        model = derive_rigid(desc, budget=budget)
    except SympyBudgetExceeded as exc:
        return None, time.perf_counter() - t0, str(exc)
    return model.casadi_functions(), time.perf_counter() - t0, None


def compare(key: str, samples: int = SAMPLES, seed: int = 0, budget=None) -> dict:
    """The derivations of the described arm ``key`` side by side (see the module docstring);
    ``budget`` (a :class:`~armsmc.models.rigid.SympyBudget`, default
    :data:`~armsmc.models.rigid.DEFAULT_BUDGET`) bounds the SymPy closed form."""
    from .rigid import DEFAULT_BUDGET, RIGID_SYMPY_MAX
    from .rigid_export import RIGID_EXPORT_MAX

    budget = DEFAULT_BUDGET if budget is None else budget

    desc = describe(key)
    if desc.closed_form:
        raise ParameterError(f"arm {key} is a planar arm: 'armsmc derive --arm {key}'")
    t0 = time.perf_counter()
    ref = desc.casadi_functions()
    rnea_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    lag = desc.lagrangian_functions()
    lag_s = time.perf_counter() - t0
    sym, sym_s, skipped = _sympy_functions(desc, RIGID_SYMPY_MAX, budget)
    rng = np.random.default_rng(seed)
    nominal = np.array(list(desc.parameters.values()), float)
    worst = {"lagrangian": dict.fromkeys(("B", "Cq", "G"), 0.0)}
    if sym is not None:
        worst["sympy"] = dict.fromkeys(("B", "Cq", "G"), 0.0)
    for k in range(samples):
        x = _states(desc.n, rng)
        par = nominal if k % 2 == 0 else nominal * rng.uniform(0.8, 1.2, nominal.size)
        for label, fs in (("lagrangian", lag), ("sympy", sym)):
            if fs is None:
                continue
            for term, f, g in zip(("B", "Cq", "G"), ref, fs, strict=True):
                worst[label][term] = max(worst[label][term], _rel(g(x, par), f(x, par)))
    agree = all(v <= TOLERANCE for d in worst.values() for v in d.values())
    return {
        "arm": desc.name,
        "joints": desc.n,
        "parameters": dict(desc.parameters),
        "samples": samples,
        "tolerance": TOLERANCE,
        "max_rel_diff": worst,
        "agree": agree,
        "seconds": {"rnea_crba": rnea_s, "lagrangian_ad": lag_s, "sympy": sym_s},
        "sympy_limit": RIGID_SYMPY_MAX,
        "export_limit": RIGID_EXPORT_MAX,
        "sympy": sym is not None,
        "sympy_skipped": skipped,
        "sympy_budget": {"seconds": budget.seconds, "megabytes": budget.megabytes},
    }


def summary(rep: dict) -> str:
    """A few lines for the terminal."""
    lines = [f"arm {rep['arm']}: {rep['joints']} joints, {rep['samples']} random states"]
    names = {"lagrangian": "Lagrangian by CasADi AD", "sympy": "SymPy Euler-Lagrange"}
    for label, d in rep["max_rel_diff"].items():
        diffs = ", ".join(f"{t} {v:.1e}" for t, v in d.items())
        lines.append(f"  {names[label]} vs Newton-Euler/CRBA: max rel. diff {diffs}")
    if not rep["sympy"]:
        why = rep["sympy_skipped"]
        prefix = f"arm {rep['arm']}: "
        lines.append("  " + (why[len(prefix) :] if why.startswith(prefix)
                             else f"(no SymPy closed form: {why})"))  # fmt: skip
    if rep["joints"] > rep["export_limit"]:
        lines.append(
            f"  (no symbolic/ files: readable exports are written for at most "
            f"{rep['export_limit']} joints, models.rigid_export.RIGID_EXPORT_MAX)"
        )
    verdict = "agree" if rep["agree"] else "DISAGREE"
    lines.append(f"  the derivations {verdict} to {rep['tolerance']:g}")
    return "\n".join(lines)


def _files(key: str) -> dict[str, str]:
    from .rigid_export import RIGID_EXPORT_MAX, render_rigid

    desc = describe(key)
    if desc.n > RIGID_EXPORT_MAX:
        return {}
    return render_rigid(desc)


def write(key: str, out: Path) -> list[Path]:
    """Write ``out/<arm>.{json,md}`` (the SymPy export) when the arm is small enough."""
    from ..io import write_files

    files = _files(key)
    return write_files(Path(out), files) if files else []


def check(key: str, out: Path) -> list[str]:
    """The export files in ``out`` that differ from a fresh derivation."""
    from ..io import stale_files

    files = _files(key)
    return stale_files(Path(out), files) if files else []


__all__ = ["SAMPLES", "TOLERANCE", "check", "compare", "summary", "write"]
