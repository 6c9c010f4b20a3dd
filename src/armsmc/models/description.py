"""Arm descriptions: rigid links, joints, friction, armature and limits, with named parameters.

An :class:`ArmDescription` is what an arm file says (:mod:`armsmc.models.arm_file` for the
TOML format, :mod:`armsmc.models.urdf` for URDF), already reduced to a serial chain: ``n``
joints in order, joint ``i`` carrying link ``i`` (a rigid body: mass, centre of mass and
inertia about it, in the link frame), joint origins from the previous link's frame
(URDF's ``xyz``/``rpy``), the gravity vector in the base frame, and per joint viscous and
Coulomb friction, armature (reflected rotor inertia, added to ``B``'s diagonal), and torque
and velocity limits.

Every number of the mechanics (not the limits) is a :data:`Num`: a float, or the name of a
parameter (``"m3"``), or its negation (``"-g"``). Parameters stay symbolic in the CasADi
functions (inputs ``par`` in :attr:`ArmDescription.param_names` order), and are what a plant
mismatch, a Monte Carlo or a region audit perturbs. :meth:`ArmDescription.check_values`
validates a set of values by building the numeric chain (a mass < 0, an inertia that is not
positive semi-definite, … name the link).

Two derivations, each from the same description:

* :meth:`ArmDescription.casadi_functions` — recursive Newton–Euler (``C q̇ + G``, ``G``) and
  composite rigid bodies (``B``) of :mod:`armsmc.models.chain`: what codegen uses, and
  :meth:`ArmDescription.forward_dynamics_function`, the articulated-body algorithm, which
  the plant uses where it takes fewer operations (:func:`armsmc.control.base.forward_dynamics`);
* :meth:`ArmDescription.lagrangian_functions` — the Lagrangian ``T − V`` from link
  velocities and positions, differentiated by CasADi's AD (``B = ∂²T/∂q̇²``,
  ``C q̇ = (∂²T/∂q̇∂q) q̇ − ∂T/∂q``, ``G = ∂V/∂q``): the cross-check for any ``n``.

Friction ``F(q̇) = f_v q̇ + f_c w(q̇)`` with ``w = sign`` or ``w(q̇) = tanh(q̇/ε)``
(:attr:`ArmDescription.coulomb_model`) acts in the plant only: the control laws use the
nominal ``B``, ``C q̇ + G`` and treat friction as a disturbance.
"""

from __future__ import annotations

import hashlib
import json
import keyword
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca

from ..errors import ParameterError, closest, shorten
from ..limits import check_joints
from .chain import Chain, Joint, Link, aba, bias, gravity, kinetic_energy, mass_matrix, rnea
from .chain import potential_energy as _potential
from .payload import PARAM as PAYLOAD
from .payload import Payload, combine

#: A number of the mechanics: a float, a parameter name, or ``-name``.
Num = float | str

#: Parameter names: identifiers, not the state's own names.
PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
RESERVED = re.compile(r"(d?q[0-9]+|t)")
COULOMB_MODELS = ("tanh", "sign")
#: What :attr:`ArmDescription.inertia_check` may be.
INERTIA_CHECKS = ("strict", "mass-matrix")
#: Default ``ε`` of the smooth Coulomb model [rad/s or m/s].
DEFAULT_EPS = 0.01


def _zero3() -> tuple:
    return ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class LinkSpec:
    """A link as written: ``mass``, ``com`` (3) and ``inertia`` (3×3 about the centre of
    mass, link frame), each entry a :data:`Num`."""

    name: str
    mass: Num = 0.0
    com: tuple = (0.0, 0.0, 0.0)
    inertia: tuple = field(default_factory=_zero3)


@dataclass(frozen=True)
class JointSpec:
    """A joint as written, with the link it carries.

    ``kind`` ``revolute`` or ``prismatic``; ``axis`` (floats, normalised by the chain);
    ``xyz``/``rpy`` its origin in the parent link's frame (:data:`Num` each); ``viscous``
    [N m s/rad], ``coulomb`` [N m] and ``armature`` [kg m²] (:data:`Num`, ``>= 0``);
    ``torque_limit`` [N m] and ``velocity_limit`` [rad/s] (floats ``> 0``, ``None``: none);
    ``position_limit`` ``(lower, upper)`` [rad or m] with ``lower < upper`` (``None``: none),
    checked on a start state and a reference by :func:`check_positions`, never enforced.
    """

    name: str
    link: LinkSpec
    kind: str = "revolute"
    axis: tuple = (0.0, 0.0, 1.0)
    xyz: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    viscous: Num = 0.0
    coulomb: Num = 0.0
    armature: Num = 0.0
    torque_limit: float | None = None
    velocity_limit: float | None = None
    position_limit: tuple | None = None


def _resolve(x: Num, env: Mapping[str, object]) -> object:
    if isinstance(x, str):
        neg = x.startswith("-")
        v = env[x[1:] if neg else x]
        return -v if neg else v
    return float(x)


def _names_in(x: object) -> list[str]:
    if isinstance(x, str):
        return [x[1:] if x.startswith("-") else x]
    if isinstance(x, (tuple, list)):
        return [n for y in x for n in _names_in(y)]
    return []


@dataclass(frozen=True)
class ArmDescription:
    """A serial arm: joints (each with its link), gravity, parameters and friction model.

    Attributes
    ----------
    name : str
        The arm's name (``ur5``, a file's stem, …).
    joints : tuple of JointSpec
    gravity : tuple of Num
        Gravity in the base frame (``(0, 0, -9.81)``: ``z`` up).
    parameters : dict
        Parameter name → nominal value, in the order of the compiled input.
    coulomb_model, coulomb_eps : str, float
        ``tanh`` (``f_c tanh(q̇/ε)``) or ``sign`` (``f_c sign(q̇)``) in the plant.
    title, source : str
        What the arm is, and where its numbers come from (cited in reports).
    path : str or None
        The file it was read from.
    inertia_check : str
        ``"strict"`` (default): every link must be a real rigid body (inertia positive
        semi-definite, principal moments satisfying the triangle inequality, a zero mass only
        with a zero inertia). ``"mass-matrix"``: only masses ``>= 0`` per link — what a URDF
        whose inertias are not all physical gets (:mod:`armsmc.models.urdf`, which then
        checks that ``B`` is positive definite instead).
    payload : Payload or None
        A body attached to the tip, its mass the parameter ``m_payload``
        (:mod:`armsmc.models.payload`; :func:`attach_payload` adds it).
    tip_frame : tuple or None
        The tip's pose in the last moving link's frame (4×4; a URDF ``tip`` below fixed
        joints), where a payload's ``com`` and ``inertia`` are given; ``None``: the link's.
    """

    name: str
    joints: tuple
    gravity: tuple = (0.0, 0.0, -9.81)
    parameters: Mapping[str, float] = field(default_factory=dict)
    coulomb_model: str = "tanh"
    coulomb_eps: float = DEFAULT_EPS
    title: str = ""
    source: str = ""
    path: str | None = None
    inertia_check: str = "strict"
    payload: Payload | None = None
    tip_frame: tuple | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        w = f"arm {self.name}"
        if self.inertia_check not in INERTIA_CHECKS:
            raise ParameterError(
                f"{w}: inertia_check must be one of {', '.join(INERTIA_CHECKS)}; "
                f"got {shorten(self.inertia_check)}"
            )
        if not self.joints:
            raise ParameterError(f"{w}: needs at least one joint")
        check_joints(len(self.joints), w)
        params = dict(self.parameters)
        for k, v in params.items():
            if not isinstance(k, str) or not PARAM_NAME.fullmatch(k) or keyword.iskeyword(k):
                raise ParameterError(f"{w}: parameter name {shorten(k)} is not an identifier")
            if RESERVED.fullmatch(k):
                raise ParameterError(
                    f"{w}: parameter name {k} is reserved (q1 …, dq1 …, t name the state and time)"
                )
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{w}: parameter {k} must be a finite number; got {v!r}")
            params[k] = float(v)
        object.__setattr__(self, "parameters", params)
        if self.coulomb_model not in COULOMB_MODELS:
            raise ParameterError(
                f"{w}: coulomb_model must be one of {', '.join(COULOMB_MODELS)}; "
                f"got {shorten(self.coulomb_model)}"
            )
        eps = self.coulomb_eps
        if isinstance(eps, bool) or not isinstance(eps, (int, float)) or not eps > 0:
            raise ParameterError(f"{w}: coulomb_eps must be > 0; got {eps!r}")
        object.__setattr__(self, "coulomb_eps", float(eps))
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ParameterError(f"{w}: joint names must be distinct; got {', '.join(names)}")
        used = set(_names_in(self.gravity))
        for j in self.joints:
            for x in (j.xyz, j.rpy, j.viscous, j.coulomb, j.armature,
                      j.link.mass, j.link.com, j.link.inertia):  # fmt: skip
                used.update(_names_in(x))
            for lim, what in (
                (j.torque_limit, "torque_limit"),
                (j.velocity_limit, "velocity_limit"),
            ):
                if lim is not None and not (isinstance(lim, float) and lim > 0 and lim == lim):
                    raise ParameterError(f"{w}: joint {j.name}: {what} must be > 0; got {lim!r}")
            pl = j.position_limit
            if pl is not None and not (
                isinstance(pl, tuple)
                and len(pl) == 2
                and all(isinstance(v, float) and math.isfinite(v) for v in pl)
                and pl[0] < pl[1]
            ):
                raise ParameterError(
                    f"{w}: joint {j.name}: position_limit must be (lower, upper) with "
                    f"lower < upper; got {shorten(pl)}"
                )
        unknown = sorted(used - set(params))
        if unknown:
            raise ParameterError(
                f"{w}: {unknown[0]} is used but not defined under [parameters]"
                f"{closest(unknown[0], tuple(params))}"
            )
        self.check_values(params)

    # ------------------------------------------------------------------ structure

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(self.parameters)

    @property
    def torque_limits(self) -> tuple[float, ...]:
        """Per joint, ``inf`` where none is given."""
        return tuple(math.inf if j.torque_limit is None else j.torque_limit for j in self.joints)

    @property
    def velocity_limits(self) -> tuple[float, ...]:
        return tuple(
            math.inf if j.velocity_limit is None else j.velocity_limit for j in self.joints
        )

    @property
    def position_limits(self) -> tuple[tuple[float, float], ...]:
        """Per joint ``(lower, upper)``, ``(-inf, inf)`` where none is given."""
        return tuple(
            (-math.inf, math.inf) if j.position_limit is None else j.position_limit
            for j in self.joints
        )

    def check_positions(self, q0, reference_samples, times=None, **kw) -> list[str]:
        """:func:`check_positions` of this arm."""
        return check_positions(self, q0, reference_samples, times, **kw)

    @property
    def has_friction(self) -> bool:
        return any(j.viscous != 0.0 or j.coulomb != 0.0 for j in self.joints)

    def to_dict(self) -> dict:
        """A canonical, JSON-ready form (what :attr:`digest` hashes)."""

        def link(s: LinkSpec) -> dict:
            return {"name": s.name, "mass": s.mass, "com": list(s.com),
                    "inertia": [list(r) for r in s.inertia]}  # fmt: skip

        return {
            "name": self.name,
            "gravity": list(self.gravity),
            "parameters": dict(self.parameters),
            "coulomb_model": self.coulomb_model,
            "coulomb_eps": self.coulomb_eps,
            "joints": [
                {
                    "name": j.name,
                    "kind": j.kind,
                    "axis": list(j.axis),
                    "xyz": list(j.xyz),
                    "rpy": list(j.rpy),
                    "viscous": j.viscous,
                    "coulomb": j.coulomb,
                    "armature": j.armature,
                    "torque_limit": j.torque_limit,
                    "velocity_limit": j.velocity_limit,
                    "link": link(j.link),
                    # only when given, so that the digests of arms without them stay
                    **(
                        {}
                        if j.position_limit is None
                        else {"position_limit": list(j.position_limit)}
                    ),
                }  # fmt: skip
                for j in self.joints
            ],
            **({} if self.inertia_check == "strict" else {"inertia_check": self.inertia_check}),
            **({} if self.payload is None else {"payload": self._payload_dict()}),
        }

    def _payload_dict(self) -> dict:
        com, J = self.payload.in_link(self.tip_frame)
        return {"mass": self.payload.mass, "com_in_link": list(com),
                "inertia_per_kg_in_link": [list(r) for r in J]}  # fmt: skip

    #: Its equations come from the chain (Newton–Euler and composite rigid bodies), not a
    #: closed form (:class:`armsmc.models.planar_arm.PlanarArm` is the closed-form kind).
    closed_form = False

    @property
    def c_tag(self) -> str:
        """A C-identifier-safe tag: the arm's name (letters and digits only) and the first 10
        hex digits of its digest."""
        stem = re.sub(r"[^A-Za-z0-9]", "", self.name)[:24] or "arm"
        return f"{stem}{self.digest[:10]}"

    @cached_property
    def digest(self) -> str:
        """SHA-256 (hex) of :meth:`to_dict` — the arm's identity in tags and caches."""
        text = json.dumps(self.to_dict(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

    # ------------------------------------------------------------------ values

    def chain(self, values: Mapping[str, object]) -> Chain:
        """The :class:`~armsmc.models.chain.Chain` at ``values`` (floats or SX per name)."""

        def r(x: Num) -> object:
            return _resolve(x, values)

        def r3(v: tuple) -> tuple:
            return tuple(r(x) for x in v)

        joints, links = [], []
        for k, j in enumerate(self.joints):
            s = j.link
            joints.append(
                Joint(j.kind, tuple(j.axis), r3(j.xyz), r3(j.rpy), name=f"joint {j.name}")
            )
            body = (r(s.mass), r3(s.com), tuple(r3(row) for row in s.inertia))
            if self.payload is not None and k == self.n - 1:  # one rigid body with the tip
                body = combine(*body, values[PAYLOAD], *self.payload.in_link(self.tip_frame))
            links.append(
                Link(*body, name=f"link {s.name}", physical=self.inertia_check == "strict")
            )
        return Chain(tuple(joints), tuple(links), r3(self.gravity))

    def check_values(self, values: Mapping[str, float]) -> dict[str, float]:
        """Validate a full set of parameter values (the chain they give must be physical,
        friction and armature ``>= 0``); return them as floats in :attr:`param_names` order."""
        out = {}
        for k in self.param_names:
            v = values[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"arm {self.name}: {k} must be a finite number; got {v!r}")
            out[k] = float(v)
        if self.payload is not None and out[PAYLOAD] < 0:
            raise ParameterError(f"arm {self.name}: {PAYLOAD} must be >= 0; got {out[PAYLOAD]}")
        self.chain(out)  # raises naming the link or joint
        for j in self.joints:
            for what in ("viscous", "coulomb", "armature"):
                v = _resolve(getattr(j, what), out)
                if v < 0:
                    raise ParameterError(
                        f"arm {self.name}: joint {j.name}: {what} must be >= 0; got {v}"
                    )
        return out

    # ------------------------------------------------------------------ CasADi

    @cached_property
    def _symbols(self) -> tuple[ca.SX, ca.SX, dict]:
        x = ca.SX.sym("x", 2 * self.n)
        par = ca.SX.sym("par", len(self.parameters))
        env = {k: par[i] for i, k in enumerate(self.param_names)}
        return x, par, env

    def _armature(self, env: Mapping[str, object]) -> ca.SX:
        return ca.diag(ca.vertcat(*[ca.SX(_resolve(j.armature, env)) for j in self.joints]))

    def friction_sx(self, dq: ca.SX, env: Mapping[str, object]) -> ca.SX:
        """``F(q̇) = f_v q̇ + f_c w(q̇)`` (the plant's friction torques)."""
        out = []
        for i, j in enumerate(self.joints):
            fv, fc = _resolve(j.viscous, env), _resolve(j.coulomb, env)
            w = (
                ca.sign(dq[i])
                if self.coulomb_model == "sign"
                else ca.tanh(dq[i] / self.coulomb_eps)
            )
            out.append(fv * dq[i] + fc * w)
        return ca.vertcat(*out)

    @cached_property
    def _rnea(self) -> tuple[ca.Function, ...]:
        x, par, env = self._symbols
        n = self.n
        ch = self.chain(env)
        q, dq = x[:n], x[n:]
        G = gravity(ch, q)
        h = bias(ch, q, dq)
        B = mass_matrix(ch, q) + self._armature(env)
        args = [x, par]
        return (
            ca.Function("B", args, [B]),
            ca.Function("Cq", args, [h - G]),
            ca.Function("G", args, [G]),
            ca.Function("F", args, [self.friction_sx(dq, env)]),
            ca.Function("h", args, [h]),
        )

    def casadi_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """``(B, Cq, G)`` by CRBA and RNEA, each ``f(x, par)``; ``B`` includes the armature."""
        return self._rnea[:3]

    @cached_property
    def _inverse_dynamics(self) -> ca.Function:
        x, par, env = self._symbols
        n = self.n
        a = ca.SX.sym("a", n)
        ch = self.chain(env)
        tau = rnea(ch, x[:n], x[n:], a) + ca.mtimes(self._armature(env), a)
        return ca.Function("ID", [x, par, a], [tau])

    def inverse_dynamics_function(self) -> ca.Function:
        """``ID(x, par, a) = B a + C q̇ + G`` by one Newton–Euler pass (armature included)."""
        return self._inverse_dynamics

    @cached_property
    def _forward_dynamics(self) -> ca.Function:
        x, par, env = self._symbols
        n = self.n
        tau = ca.SX.sym("tau", n)
        ch = self.chain(env)
        arm = ca.vertcat(*[ca.SX(_resolve(j.armature, env)) for j in self.joints])
        rhs = tau - self.friction_sx(x[n:], env) if self.has_friction else tau
        return ca.Function("FD", [x, par, tau], [aba(ch, x[:n], x[n:], rhs, arm)])

    def forward_dynamics_function(self) -> ca.Function:
        """``FD(x, par, τ) = B⁻¹ (τ − C q̇ − G − F(q̇))`` by the articulated-body algorithm
        (:func:`armsmc.models.chain.aba`; friction and armature included): the plant's
        forward dynamics without forming ``B``."""
        return self._forward_dynamics

    def bias_function(self) -> ca.Function:
        """``h(x, par) = C q̇ + G`` from one Newton–Euler pass (what the laws and the plant
        use; :meth:`casadi_functions`' ``Cq`` is this minus ``G``)."""
        return self._rnea[4]

    def friction_function(self) -> ca.Function:
        """``F(x, par)``: the friction torques of the plant."""
        return self._rnea[3]

    def coriolis_function(self) -> ca.Function:
        """``C(x, par)``: the Christoffel matrix of ``B``,
        ``C_ij = Σ_k ½ (∂B_ij/∂q_k + ∂B_ik/∂q_j − ∂B_jk/∂q_i) q̇_k``."""
        x, par, _ = self._symbols
        n = self.n
        q, dq = x[:n], x[n:]
        B = self._rnea[0](x, par)
        dB = [ca.jacobian(B[:, k], q) for k in range(n)]  # dB[k][i, j] = ∂B_ik/∂q_j
        C = ca.SX.zeros(n, n)
        for i in range(n):
            for j in range(n):
                C[i, j] = sum(
                    (0.5 * (dB[j][i, k] + dB[k][i, j] - dB[k][j, i]) * dq[k] for k in range(n)),
                    ca.SX(0),
                )
        return ca.Function("C", [x, par], [C])

    @cached_property
    def _lagrangian(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        x, par, env = self._symbols
        n = self.n
        ch = self.chain(env)
        q, dq = x[:n], x[n:]
        arm = ca.vertcat(*[ca.SX(_resolve(j.armature, env)) for j in self.joints])
        T = kinetic_energy(ch, q, dq) + 0.5 * ca.dot(arm * dq, dq)
        V = _potential(ch, q)
        B, _ = ca.hessian(T, dq)
        dTdq = ca.gradient(T, q)
        Cq = ca.mtimes(ca.jacobian(ca.gradient(T, dq), q), dq) - dTdq
        G = ca.gradient(V, q)
        args = [x, par]
        return (
            ca.Function("B_lagrange", args, [B]),
            ca.Function("Cq_lagrange", args, [Cq]),
            ca.Function("G_lagrange", args, [G]),
        )

    def lagrangian_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """``(B, Cq, G)`` from the Lagrangian by CasADi's AD (the second derivation)."""
        return self._lagrangian


def attach_payload(desc: ArmDescription, payload: Payload) -> ArmDescription:
    """``desc`` with ``payload`` attached to its tip, its mass the parameter ``m_payload``
    (default: the payload's mass)."""
    from dataclasses import replace

    if desc.payload is not None or PAYLOAD in desc.parameters:
        raise ParameterError(f"arm {desc.name} has a payload already ({PAYLOAD})")
    return replace(desc, payload=payload, parameters={**desc.parameters, PAYLOAD: payload.mass})


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def check_positions(
    desc: ArmDescription, q0, reference_samples, times=None, *, what: str = "the reference"
) -> list[str]:
    """The joints whose start position or reference leave their position limits, one line each.

    Parameters
    ----------
    desc : ArmDescription
    q0 : array_like, shape (n,)
        The start state's joint positions (``None``: not checked).
    reference_samples : array_like, shape (m, n)
        The reference ``q_d`` (or a trajectory) at ``m`` sample times (``None``: none).
    times : array_like, shape (m,), optional
        The sample times, to say when a joint first leaves its range.
    what : str
        What the samples are, in the message (``"the reference"``, ``"the trajectory"``).

    Returns
    -------
    list of str
        Empty when every position lies in its joint's ``[lower, upper]``; otherwise one line
        per joint and check, naming the joint (``joint 'elbow' (3): the start q0 = 2.1 lies
        outside its position limits [-1.5, 1.5] rad``). Joints without limits are skipped.

    Examples
    --------
    >>> from armsmc.models.arm import describe
    >>> check_positions(describe("ur5"), [0.0] * 6, [[0.1] * 6])
    []
    """
    import numpy as np

    n = desc.n
    out: list[str] = []
    q0 = None if q0 is None else np.asarray(q0, dtype=float).reshape(-1)
    ref = None if reference_samples is None else np.asarray(reference_samples, dtype=float)
    if q0 is not None and q0.size != n:
        raise ParameterError(f"check_positions: q0 needs {n} entries; got {q0.size}")
    if ref is not None:
        ref = ref.reshape(-1, n) if ref.ndim != 2 else ref
        if ref.shape[1] != n:
            raise ParameterError(f"check_positions: the reference needs {n} columns")
    t = None if times is None else np.asarray(times, dtype=float).reshape(-1)
    for i, j in enumerate(desc.joints):
        if j.position_limit is None:
            continue
        lo, hi = j.position_limit
        unit = "m" if j.kind == "prismatic" else "rad"
        rng = f"[{_fmt(lo)}, {_fmt(hi)}] {unit}"
        who = f"joint {j.name!r} ({i + 1})"
        if q0 is not None and not lo <= q0[i] <= hi:
            out.append(f"{who}: the start q0 = {_fmt(q0[i])} lies outside its position "
                       f"limits {rng}")  # fmt: skip
        if ref is not None and ref.shape[0]:
            col = ref[:, i]
            bad = (col < lo) | (col > hi)  # NaN (after a divergence) is not a position
            if bad.any():
                k = int(np.argmax(bad))
                when = "" if t is None or t.size != col.size else f", first at t = {_fmt(t[k])} s"
                out.append(f"{who}: {what} leaves its position limits {rng} (from "
                           f"{_fmt(np.nanmin(col))} to {_fmt(np.nanmax(col))}{when})")  # fmt: skip
    return out


__all__ = [
    "COULOMB_MODELS",
    "INERTIA_CHECKS",
    "ArmDescription",
    "JointSpec",
    "attach_payload",
    "LinkSpec",
    "Num",
    "check_positions",
]
