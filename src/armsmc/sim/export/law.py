"""The exported law: the closed loop's control law as SX functions of a measured state and
a reference, with its names, sizes and version stamp.

:func:`export_law` takes the law from :func:`armsmc.control.laws.control` — the very
expressions the compiled closed loop evaluates — with the reference given as inputs
(``q_d, q̇_d, q̈_d``) instead of expressions in ``t``, the torque limited by the arm's and
the scenario's limits, the boundary layer a constant, and

- ``torque_p(q, dq, qd, dqd, ddqd, gains, arm[, v]) -> (tau[, v+])`` with the family's
  gains (:meth:`~armsmc.control.family.Family.gain_names`) and the nominal arm's
  parameters as inputs;
- ``torque(q, dq, qd, dqd, ddqd[, v]) -> (tau[, v+])``, the same with the gains and the
  nominal arm substituted as constants;
- ``reference(t) -> (qd, dqd, ddqd)`` from the scenario's expressions.

A law with its own state (super-twisting's ``v``) advances it by one control period ``T``
per call by explicit Euler, ``v+ = v + T v̇`` — what the sampled-data closed loop does at
each control instant (:func:`armsmc.sim.codegen.step_function`). ``T`` is the scenario's
control period, or its ``dt`` for a continuous-time scenario.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import casadi as ca

from ...control.base import Reference, reference
from ...control.family import Family, Gains
from ...control.laws import LawSpec, control
from ...control.scenario import Scenario
from ...errors import ParameterError
from ...params import arm_param_names
from .emit import identifiers

#: A gains vector and its law vector must agree to this (relative) when checked.
_AGREE = 1e-15


@dataclass(frozen=True)
class ExportLaw:
    """The exported law of one scenario and gains (see the module docstring).

    Attributes
    ----------
    n : int
        Joints.
    controller : str
        The family.
    gain_names, arm_names, joint_names : tuple of str
        The names of the gains, of the nominal arm's parameters and of the joints, as C
        identifiers (:func:`armsmc.sim.export.emit.identifiers`).
    gains, arm : tuple of float
        Their values (the constants of ``torque``).
    limits : tuple of float
        The torque limit per joint (``inf``: none).
    states : int
        The law's own states per joint (super-twisting: 1).
    held : bool
        The scenario is a sampled-data one (``control_period``).
    period : float
        ``T`` of one call of the step (the control period, else ``dt``).
    """

    n: int
    controller: str
    spec: LawSpec
    gain_names: tuple[str, ...]
    arm_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    gains: tuple[float, ...]
    arm: tuple[float, ...]
    limits: tuple[float, ...]
    phi: float
    states: int
    held: bool
    period: float
    dt: float
    torque: ca.Function
    torque_p: ca.Function
    reference: ca.Function

    @property
    def stateful(self) -> bool:
        """Whether the export has ``_state``, ``_init`` and ``_step`` (a law with its own
        state, or a held one)."""
        return self.states > 0 or self.held


def law_vector_sx(fam: Family, g: ca.SX, n: int) -> ca.SX:
    """The compiled law's vector (:meth:`Family.law_vector`) as SX in the gains ``g``
    (in :meth:`Family.gain_names` order)."""
    names = fam.gain_names(n)
    vals = {k: g[i] for i, k in enumerate(names)}
    if type(fam).law_vector is Family.law_vector:
        return ca.vertcat(*(vals[k] for k in names))
    return ca.vertcat(*(ca.SX(v) if isinstance(v, (int, float)) else v
                        for v in fam.law_vector(vals, n)))  # fmt: skip


def _check_law_vector(fam: Family, gains: Gains) -> None:
    """The SX mapping gives the family's own law vector at ``gains`` (an internal check)."""
    g = ca.SX.sym("g", len(gains.names))
    f = ca.Function("lv", [g], [law_vector_sx(fam, g, gains.n)])
    got = [float(v) for v in ca.DM(f(ca.DM(gains.values()))).full().ravel()]
    want = gains.law_vector()
    if len(got) != len(want) or any(
        abs(a - b) > _AGREE * max(1.0, abs(b)) for a, b in zip(got, want, strict=True)
    ):
        raise ParameterError(f"export: the {fam.name} law vector does not map symbolically")


def _clip(tau: ca.SX, limits: tuple[float, ...]) -> ca.SX:
    """``clip(τ_i, −lim_i, lim_i)`` for the joints with a finite limit, as
    :func:`armsmc.control.laws.limit` computes it."""
    out = []
    for i, lim in enumerate(limits):
        t = tau[i]
        out.append(t if math.isinf(lim) else ca.fmin(ca.fmax(t, -lim), lim))
    return ca.vertcat(*out)


def _joint_info(model: str, n: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Joint names (raw) and kinds (``revolute``/``prismatic``) of the arm."""
    from ...models.arm import describe

    d = describe(model)
    if d.closed_form:  # a planar arm: revolute joints, named by their number
        return tuple(f"joint{i}" for i in range(1, n + 1)), ("revolute",) * n
    return tuple(j.name for j in d.joints), tuple(j.kind for j in d.joints)


def export_law(scn: Scenario, gains: Gains | None = None) -> ExportLaw:
    """The :class:`ExportLaw` of ``gains`` (default the scenario's) on ``scn``."""
    gains = gains or scn.gains
    if gains.n != scn.n:
        raise ParameterError(f"gains are for {gains.n} joints; the scenario's arm has {scn.n}")
    fam = gains.family
    _check_law_vector(fam, gains)
    spec = LawSpec.for_scenario(scn, gains.controller)
    n, law = scn.n, fam.law
    held = scn.numerics.control_period is not None
    period = scn.numerics.control_period if held else scn.numerics.dt
    limits = scn.effective_torque_limit or (math.inf,) * n
    sym = {k: ca.SX.sym(k, n) for k in ("q", "dq", "qd", "dqd", "ddqd")}
    g = ca.SX.sym("gains", len(gains.names))
    a = ca.SX.sym("arm", len(arm_param_names(scn.arm.model)))
    v = ca.SX.sym("v", law.states * n)
    cfg = ca.vertcat(scn.control.phi, *(ca.inf for _ in range(n)))
    ref = Reference(ca.SX.sym("t"), sym["qd"], sym["dqd"], sym["ddqd"])
    x = ca.vertcat(sym["q"], sym["dq"])
    out = control(spec, x, ref, law_vector_sx(fam, g, n), a, cfg, v, parts=True)
    tau = _clip(out.tau, limits)
    ins = [sym[k] for k in ("q", "dq", "qd", "dqd", "ddqd")]
    names = ["q", "dq", "qd", "dqd", "ddqd"]
    outs, onames = [tau], ["tau"]
    if law.states:
        ins, names = [*ins, v], [*names, "v"]
        outs, onames = [tau, v + period * out.state_dot], ["tau", "v_next"]
    opts = {"cse": True}
    torque_p = ca.Function("torque_p", [*ins[:5], g, a, *ins[5:]], outs,
                           [*names[:5], "gains", "arm", *names[5:]], onames, opts)  # fmt: skip
    consts = ca.vertcat(ca.DM(gains.values()), ca.DM(scn.arm.as_vector()))
    fixed = ca.substitute(outs, [ca.vertcat(g, a)], [consts])
    torque = ca.Function("torque", ins, fixed, names, onames, opts)
    r = reference(tuple(scn.reference))
    ref_fn = ca.Function("reference", [r.t], [r.qd, r.dqd, r.ddqd], ["t"],
                         ["qd", "dqd", "ddqd"], opts)  # fmt: skip
    raw_joints, kinds = _joint_info(scn.arm.model, n)
    return ExportLaw(
        n=n,
        controller=gains.controller,
        spec=spec,
        gain_names=identifiers(gains.names, "gain"),
        arm_names=identifiers(arm_param_names(scn.arm.model), "param"),
        joint_names=identifiers(raw_joints, "joint"),
        joint_kinds=kinds,
        gains=tuple(gains.values()),
        arm=tuple(scn.arm.as_vector()),
        limits=tuple(float(x) for x in limits),
        phi=float(scn.control.phi),
        states=law.states,
        held=held,
        period=float(period),
        dt=float(scn.numerics.dt),
        torque=torque,
        torque_p=torque_p,
        reference=ref_fn,
    )


def arm_digest(scn: Scenario) -> str:
    """SHA-256 (16 hex digits) of the nominal arm: its model (a described arm by its
    description's digest, never its path) and its parameter values."""
    from ...models.arm import describe

    d = describe(scn.arm.model)
    model = scn.arm.model if d.closed_form else f"description:{d.digest}"
    text = json.dumps({"model": model, "parameters": scn.arm.as_dict()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
