# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # armsmc tutorial: derive, simulate, audit, tune, plot
#
# This notebook walks through armsmc's Python API on the paper's 2-DOF arm: derive the
# equations of motion, simulate Table 1's NSMC-EGWO gains, audit the Lyapunov reaching
# condition, tune the gains with EGWO on a small budget, and plot the result.
#
# It is a [Jupytext](https://jupytext.readthedocs.io) notebook in percent format: open it
# in Jupyter with Jupytext installed, or convert it (`jupytext --to notebook
# examples/tutorial.py`), or run it as a plain script (`python examples/tutorial.py`).
# The test suite runs it as a script, so it stays in step with the code. Everything it
# writes goes to a temporary folder (set `ARMSMC_TUTORIAL_OUT` to choose another).
#
# The mathematics behind each step is in `docs/mathematics.md`, the assumptions (arm
# parameters, horizon, step, search box) in `docs/assumptions.md`.

# %%
# ruff: noqa: E402  (a notebook imports where it first uses a module)
import os
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

if "MPLBACKEND" not in os.environ and "ipykernel" not in sys.modules:
    matplotlib.use("Agg")  # a script writes files; a notebook shows the figures inline
import matplotlib.pyplot as plt
import numpy as np

OUT = Path(os.environ.get("ARMSMC_TUTORIAL_OUT") or tempfile.mkdtemp(prefix="armsmc-tutorial-"))
OUT.mkdir(parents=True, exist_ok=True)
T0 = time.perf_counter()
print(f"outputs go to {OUT}")

# %% [markdown]
# ## 1. Derive the arm
#
# SymPy derives `B(q) q̈ + C(q, q̇) q̇ + G(q) = τ` from the Lagrangian (point masses at the
# link tips, angles from the upward vertical), and armsmc compares the result with the
# paper's Appendix A term by term. One term differs: the second entry of `C(q, q̇) q̇`.

# %%
from armsmc.models import paper as model

arm = model.derive()
print("B(q) =", arm.B)
for row in model.compare_appendix_a():
    mark = "matches" if row["matches"] else "DIFFERS"
    print(f"{row['term']:<7} {mark}")
    if not row["matches"]:
        print("   derived:", row["derived"])
        print("   printed:", row["printed"])
written = model.write_symbolic(OUT / "symbolic")
print("wrote", ", ".join(p.name for p in written))

# %% [markdown]
# ## 2. Simulate
#
# A `Scenario` holds everything but the gains (the paper's is `PAPER`: T = 10 s,
# dt = 1 ms, decoupled reaching, sign switching, no noise). To keep this notebook quick we
# use a 2 s horizon. `simulate` runs the compiled RK4 rollout (the first call compiles the
# C library into the cache, later calls reuse it) and returns a `SimResult` with named
# signals and `J` of eq. 27.

# %%
from armsmc.control.scenario import PAPER, preset
from armsmc.reports.figures import plot_simulation
from armsmc.sim.simulate import simulate

scn = PAPER.replace(horizon=2.0)
table1 = preset("nsmc-egwo")
res = simulate(scn, table1)
print(f"Table 1 NSMC-EGWO: J = {res.J:.4f}, ISE = {res.ise.round(3)}, backend {res.backend}")
print("peak |tau| per joint [N m]:", np.nanmax(np.abs(res.tau), axis=0).round(1))
res.to_csv(OUT / "table1.csv")
plot_simulation(res, OUT / "table1.png", title="NSMC-EGWO, Table 1 gains")

# %% [markdown]
# Table 1's NSMC row (γ = 800, μ = 5) is stiff at `e = π`: RK4 at 1 ms diverges, and the
# diagnosis says why. A CVODES reference run of the same closed loop (adaptive, implicit)
# checks it on the same 1 ms output grid; RK4 at 0.1 ms agrees.

# %%
from armsmc.sim.cvodes import simulate_cvodes

short = PAPER.replace(horizon=0.2)
stiff = simulate(short, preset("nsmc"))
print(stiff.diagnosis)
ref = simulate_cvodes(short, preset("nsmc"))
fine = simulate(short.replace(dt=1e-4), preset("nsmc"))
print(f"CVODES J = {ref.J:.6f}; RK4 at dt = 0.1 ms J = {fine.J:.6f}")

# %% [markdown]
# ## 3. Audit the reaching condition
#
# Along the trajectory the audit evaluates `s`, the exact `ṡ` and `V̇ = sᵀṡ`. With the
# decoupled reaching law `V̇ < 0` everywhere off the surface, so the verdict is *pass* —
# but the surface is far: with `K_s ≈ 5` it would take about 730 s to reach it, which the
# verdict line says. Eq. 22 as printed (`reaching="paper"`) fails from `t = 0`.

# %%
from armsmc.analysis.audit import audit, verdict_line
from armsmc.reports.audit import write_report

rep = audit(scn, table1, symbolic=False)
print(verdict_line(rep))
for reason in rep.reasons:
    print(" -", reason)
write_report(rep, OUT / "audit")
printed = audit(scn.replace(reaching="paper"), table1, symbolic=False)
print("eq. 22 as printed:", verdict_line(printed))

# %% [markdown]
# ## 4. Tune with EGWO
#
# `tune` runs GWO or EGWO over the compiled rollout, one batch call per population. The
# paper uses 20 wolves × 100 iterations; here 20 × 8 (180 rollouts of 2 s) is enough to
# leave Table 1 far behind. The same seed gives the same result on every executor.

# %%
from armsmc.tuning.tune import TuneSettings, tune

tuned = tune(scn, TuneSettings(method="egwo", wolves=20, iterations=8, seed=1))
print(f"EGWO: J = {tuned.J:.4f} after {tuned.nfev} rollouts (Table 1: {res.J:.4f})")
print("gains:", {k: round(v, 4) for k, v in tuned.gains.as_dict().items()})

# %% [markdown]
# `armsmc.tuning.optimize.minimize` is the optimizer itself and works on any objective; with
# `batch=True` it hands the whole population to the objective at once, which is how
# `rollout_batch` evaluates 20 candidates in one call into C.

# %%
from armsmc.sim.simulate import rollout_batch
from armsmc.tuning.optimize import minimize

names = ("kp1", "kd1", "kp2", "kd2", "Ks", "gamma", "mu")
best = minimize(lambda X: rollout_batch(scn, "nsmc", X),
                [scn.bounds_dict[n] for n in names],
                method="egwo", n_agents=20, max_iter=8, seed=1, batch=True)  # fmt: skip
print(f"minimize: J = {best.fun:.4f}, nfev = {best.nfev}")
assert np.isclose(best.fun, tuned.J)  # the same run as tune() above

# %% [markdown]
# ## 5. Plot
#
# The tuned gains against Table 1's, and the convergence of the tuning.

# %%
better = simulate(scn, tuned.gains)
fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=False)
for j in range(2):
    ax = axes[j]
    ax.plot(res.t, res.e[:, j], label=f"Table 1 (J = {res.J:.2f})")
    ax.plot(better.t, better.e[:, j], label=f"EGWO, 20 × 8 (J = {better.J:.2f})")
    ax.set_ylabel(f"e{j + 1} [rad]")
    ax.legend(loc="upper right")
axes[1].set_xlabel("t [s]")
axes[2].semilogy(np.arange(1, len(tuned.history) + 1), tuned.history, marker="o")
axes[2].set_xlabel("iteration")
axes[2].set_ylabel("best J")
fig.tight_layout()
fig.savefig(OUT / "tutorial.png", dpi=90)
print("wrote", OUT / "tutorial.png")

# %%
print(f"done in {time.perf_counter() - T0:.1f} s; files:")
for p in sorted(OUT.rglob("*")):
    if p.is_file():
        print("  ", p.relative_to(OUT))
