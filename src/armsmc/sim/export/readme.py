"""``README.md`` of an export: the interface, the units, the sample period the gains were
tuned for, the golden vectors and the version stamp.

Only armsmc's own words, numbers, identifiers made by the whitelist and the canonical text
of the reference expressions (:func:`armsmc.expr.canonical`) appear in it.
"""

from __future__ import annotations

import math

from .golden import DE, KINDS, E, Golden
from .law import ExportLaw
from .render import STRICT_FLAGS, Stamp, Tolerances

_UNITS = {"revolute": ("rad", "rad/s", "rad/s²", "N m"), "prismatic": ("m", "m/s", "m/s²", "N")}


def _g(x: float) -> str:
    return "none" if math.isinf(x) else f"{x:.10g}"


def _interface(P: str, law: ExportLaw) -> list[str]:
    U = P.upper()
    args = "q, dq, qd, dqd, ddqd"
    rows = [
        "| function | computes |",
        "|---|---|",
        f"| `void {P}_reference(t, qd, dqd, ddqd)` | `q_d(t)`, `q̇_d(t)`, `q̈_d(t)` of the "
        "scenario's reference (below) |",
    ]
    ret = "returns 0, or non-zero with `tau = 0` when an input or the result is not finite " \
          "(1: an input, 2: the result)"  # fmt: skip
    if law.states == 0:
        rows += [
            f"| `int {P}_torque({args}, tau)` | the torque after the torque limits — what the "
            f"plant receives — with the gains and the nominal arm built in; {ret} |",
            f"| `int {P}_torque_p({args}, gains, arm, tau)` | the same with `gains[{U}_NG]` "
            f"and `arm[{U}_NA]` given (in the order of `{P}_gain_names`, `{P}_arm_names`) |",
        ]
    if law.stateful:
        rows += [
            f"| `void {P}_init({P}_state *st)` | the state before the first step (zeros) |",
            f"| `int {P}_step(st, t, {args}, tau)` | one control instant, called once per "
            f"`{U}_PERIOD` = {law.period:g} s: the torque to hold until the next; {ret}, the "
            "state then left as it was |",
            f"| `int {P}_step_p(st, t, {args}, gains, arm, tau)` | the same with the gains and "
            "the arm given |",
        ]
    rows += [
        f"| `{P}_gains`, `{P}_arm` | the built-in gains and nominal arm (`const`) |",
        f"| `{P}_joint_names`, `{P}_gain_names`, `{P}_arm_names` | their names, in order |",
        f"| `{P}_version` | the version stamp (below) |",
    ]
    return rows


def _units(P: str, law: ExportLaw) -> list[str]:
    rows = ["| joint | name | q | dq | ddq | tau | torque limit |", "|---|---|---|---|---|---|---|"]
    for i, (nm, kind) in enumerate(zip(law.joint_names, law.joint_kinds, strict=True)):
        u = _UNITS.get(kind, _UNITS["revolute"])
        rows.append(f"| {i + 1} | `{nm}` | {u[0]} | {u[1]} | {u[2]} | {u[3]} | "
                    f"{_g(law.limits[i])} |")  # fmt: skip
    return rows


def _timing(P: str, law: ExportLaw) -> list[str]:
    U = P.upper()
    if law.held:
        return [
            f"The gains were tuned for a **sampled-data** controller: the law evaluated every "
            f"`{U}_PERIOD` = {law.period:g} s from the state then and its torque held until the "
            f"next instant (the plant integrated by RK4 at dt = {law.dt:g} s). Call "
            f"`{P}_step` exactly once per period."
        ]
    out = [
        f"The gains were tuned in continuous time: the closed loop integrated by RK4 at "
        f"`{U}_DT` = {law.dt:g} s with the law evaluated at every stage. On a real-time "
        f"computer call it at {1 / law.dt:g} Hz or faster; at a slower rate the closed loop is "
        "not the one that was tuned (tune for it with `armsmc tune --control-period T`)."
    ]
    if law.states:
        out.append(
            f"The law has its own state `v` (one per joint). `{P}_step` advances it by one "
            f"period `{U}_PERIOD` = {law.period:g} s by explicit Euler, `v ← v + T v̇` with "
            "`v̇ = −k2 sign(s)`, after computing the torque from the old `v`: the sampled-data "
            f"law with T = dt (`armsmc simulate --control-period {law.period:g}`); the "
            "continuous closed loop the gains were tuned in integrated `v` by RK4 with the plant."
        )
    return out


def _golden(golden: Golden, law: ExportLaw, tol: Tolerances, measured: dict | None,
            precision: str) -> list[str]:  # fmt: skip
    counts = ", ".join(f"{golden.count(k)} {k}" for k in KINDS if golden.count(k))
    out = [
        f"`golden.csv` has {len(golden.rows)} rows ({counts}), every torque evaluated by "
        "armsmc's compiled closed loop, not by this code: columns "
        f"`{','.join(golden.columns[:3])},q…,dq…,qd…,dqd…,ddqd…,tau…,s…"
        f"{',v…' if law.states else ''}` (`kind`: "
        + ", ".join(f"{v} {k}" for k, v in KINDS.items())
        + "; `s` the sliding surface, or `kp e + kd ė` for a law without one"
        + ("; `v` the state after the step" if law.states else "")
        + ").",
    ]
    if law.stateful:
        out.append(
            "The rows are whole sequences of control instants from `_init` (column `seq`): the "
            "first from the scenario's start, the others from random starts near the "
            "reference, each of a sampled-data run of the closed loop."
        )
    else:
        out.append(
            f"Random states: a time in [0, T] and `e_i ∈ [−{E:g}, {E:g}]`, `ė_i ∈ [−{DE:g}, "
            f"{DE:g}]` (rad, rad/s; m, m/s for a prismatic joint) around the reference."
        )
    if law.spec.law in ("sliding", "stsmc"):
        rule = "`|s_i| ≥ 1e-6`" if precision == "double" else (
            "`|s_i| ≥ max(1e-6, 1e-5 S_i)` (`S_i = kp_i (|q_i| + |qd_i|) + kd_i (|dq_i| + "
            "|dqd_i|) + γ (|e_i|^μ + μ |e_i|^(μ−1) (|q_i| + |qd_i|))`, the size of the terms "
            "whose sum is `s_i`)")  # fmt: skip
        out.append(
            f"On every joint every row has {rule}: far enough from the surface that round-off "
            "cannot flip `sign(s_i)`."
        )
    out.append(
        f"`test_golden.c` checks every row: `|Δτ_i| ≤ {tol.tau:.3g} (1 + |τ_i|)` "
        f"(`_torque` and `_torque_p`{', `_step`, `_step_p`' if law.stateful else ''}), "
        f"the reference to {tol.reference:.3g}"
        + (f", the state `v` to {tol.state:.3g}" if law.states else "")
        + ", and that a non-finite input returns non-zero with a zero torque."
    )
    if measured:
        m = measured
        out.append(
            f"Measured when exported ({m.get('compiler', 'cc')}, `-O2 {' '.join(STRICT_FLAGS)}`):"
            f" torque {m['tau']:.3g}, reference {m['reference']:.3g}"
            + (f", state {m['state']:.3g}" if law.states else "")
            + (
                "; the float tolerances are 8 times these, rounded up (other compilers and "
                "libm differ in the last bits)."
                if precision == "float"
                else "."
            )
        )
    return out


def readme(P: str, law: ExportLaw, golden: Golden, stamp: Stamp, tol: Tolerances,
           measured: dict | None, reference: tuple[str, ...], summary: str) -> str:  # fmt: skip
    """The text of ``README.md``."""
    U = P.upper()
    opts = law.spec
    sliding = f", reaching `{opts.reaching}`, switching `{opts.switching}`" if (
        law.spec.law_object.options) else ""  # fmt: skip
    lines = [
        f"# {P}: {law.controller} exported by armsmc",
        "",
        f"{summary[:1].upper()}{summary[1:]}{sliding}, on the arm `{stamp.arm_model}` "
        f"({law.n} joints), in "
        f"`{stamp.precision}` (`{P}_real`). Generated by `armsmc export`; do not edit: "
        f"`armsmc export --check` finds a changed file.",
        "",
        "## Build",
        "",
        "Nothing but a C99 compiler and its `<math.h>`: no `malloc`, no writable globals, no "
        "`printf`, no CasADi runtime.",
        "",
        "```sh",
        "make && make check          # or: cmake -S . -B build && cmake --build build && "
        "ctest --test-dir build",
        f"cc {' '.join(STRICT_FLAGS)} -O2 -c {P}.c   # by hand",
        "```",
        "",
        "## Interface",
        "",
        *_interface(P, law),
        "",
        f"Sizes: `{U}_N` = {law.n} joints, `{U}_NG` = {len(law.gain_names)} gains, "
        f"`{U}_NA` = {len(law.arm_names)} parameters of the nominal arm. Arrays are per joint "
        "in the order below; `qd, dqd, ddqd` are the reference and its derivatives at the "
        "same instant as the measured `q, dq`.",
        "",
        "## Units",
        "",
        *_units(P, law),
        "",
        "Gains (built in as `"
        + P
        + "_gains`): "
        + ", ".join(f"`{k}` = {v!r}" for k, v in zip(law.gain_names, law.gains, strict=True))
        + ".",
        "",
        "Nominal arm (built in as `"
        + P
        + "_arm`): "
        + (
            ", ".join(f"`{k}` = {v!r}" for k, v in zip(law.arm_names, law.arm, strict=True))
            or "no parameters"
        )
        + (f"; boundary layer φ = {law.phi!r}" if law.spec.switching != "sign" and sliding else "")
        + ". The law uses the nominal model without friction; the torque limits (the arm's "
        "and the scenario's, the smaller) are applied to the returned torque.",
        "",
        "## Sample period",
        "",
        *_timing(P, law),
        "",
        "## Reference",
        "",
        *(f"- `qd{i + 1}(t) = {r}`" for i, r in enumerate(reference)),
        "",
        "## Golden vectors",
        "",
        *_golden(golden, law, tol, measured, stamp.precision),
        "",
        "## Checking it",
        "",
        "```sh",
        "armsmc export --check DIR     # rebuild, the golden test, time per call; the files",
        "                              # against manifest.json and a fresh export of its inputs",
        "armsmc simulate ... --controller-precision "
        + stamp.precision
        + "   # this law in the closed loop",
        "```",
        "",
        "`--check` must run where the scenario's arm file (if any) is found by the path the "
        "manifest records.",
        "",
        "## Version stamp",
        "",
        f"Also compiled in as `{P}_version`:",
        "",
        f"    {stamp.text(law.controller)}",
        "",
    ]
    return "\n".join(lines)
