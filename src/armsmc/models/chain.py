"""Serial chains of rigid bodies and their dynamics in CasADi SX, for any number of joints.

A :class:`Chain` is ``n`` joints and ``n`` links, link ``i`` carried by joint ``i``, each
joint's origin given from the previous link's frame (the base for joint 1) as in URDF:
a translation ``origin_xyz`` and a rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` from
``origin_rpy = (roll, pitch, yaw)``; then the joint's motion, a rotation by ``q`` about
``axis`` (revolute) or a translation by ``q`` along it (prismatic), both in the joint
frame, which after the motion is the link's frame. A link has a mass, a centre of mass
``com`` and an inertia tensor about the centre of mass, both in the link frame.

Every number may be a float or a CasADi ``SX`` (a parameter kept symbolic); floats are
validated (:class:`armsmc.errors.ParameterError` naming the element), symbols are not.

Dynamics ``B(q) q̈ + C(q, q̇) q̇ + G(q) = τ``:

* :func:`rnea`: recursive Newton–Euler in 3-vector form (link frames; gravity as an
  upward acceleration of the base), ``τ`` from ``(q, q̇, q̈)``;
* :func:`mass_matrix`: composite rigid bodies (CRBA) in 3-vector form, a separate
  computation from :func:`rnea` (the tests check that they agree);
* :func:`aba`: the articulated-body algorithm (Featherstone), ``q̈ = B⁻¹ (τ − C q̇ − G)``
  in O(n) without forming ``B`` (joint armature included), the plant's forward dynamics
  where it is cheaper than :func:`mass_matrix` and an LDLᵀ solve;
* :func:`bias` ``= rnea(q, q̇, 0) = C q̇ + G`` and :func:`gravity` ``= rnea(q, 0, 0)``;
* :func:`kinetic_energy`, :func:`potential_energy` (from link velocities and positions);
* :func:`casadi_functions`: ``(B, Cq, G)`` as ``ca.Function`` of ``x = (q, q̇)``.

:func:`planar_chain` writes the ``planar-N`` arm (:mod:`armsmc.models.planar`) as a chain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..limits import check_physical

KINDS = ("revolute", "prismatic")
_TOL = 1e-9


def _is_sym(x: object) -> bool:
    return isinstance(x, (ca.SX, ca.MX))


def _number(where: str, x: object) -> object:
    """A finite float, or a CasADi symbol/expression as is."""
    if _is_sym(x):
        if x.numel() != 1:
            raise ParameterError(f"{where}: expected a scalar, got a {x.size1()}x{x.size2()} SX")
        return x
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{where}: expected a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise ParameterError(f"{where}: expected a finite number, got {v}")
    return v


def _vec3(where: str, v: object) -> tuple:
    if _is_sym(v):
        if v.numel() != 3:
            raise ParameterError(f"{where}: expected 3 numbers, got {v.numel()}")
        return tuple(v[k] for k in range(3))
    try:
        items = list(v)  # type: ignore[call-overload]
    except TypeError:
        raise ParameterError(f"{where}: expected 3 numbers, got {v!r}") from None
    if len(items) != 3:
        raise ParameterError(f"{where}: expected 3 numbers, got {len(items)}")
    return tuple(_number(f"{where}[{k}]", x) for k, x in enumerate(items))


def _all_float(xs: Sequence) -> bool:
    return all(isinstance(x, float) for x in xs)


@dataclass(frozen=True)
class Joint:
    """A joint: ``kind`` (``"revolute"`` or ``"prismatic"``), unit ``axis`` in the joint
    frame (normalised here; a zero axis is an error), and the joint frame's origin in the
    parent link's frame, ``origin_xyz`` and ``origin_rpy`` (URDF convention)."""

    kind: str = "revolute"
    axis: tuple = (0.0, 0.0, 1.0)
    origin_xyz: tuple = (0.0, 0.0, 0.0)
    origin_rpy: tuple = (0.0, 0.0, 0.0)
    name: str = "joint"

    def __post_init__(self) -> None:
        w = self.name
        if self.kind not in KINDS:
            raise ParameterError(f"{w}: kind must be 'revolute' or 'prismatic', got {self.kind!r}")
        axis = _vec3(f"{w}: axis", self.axis)
        if _all_float(axis):
            norm = math.sqrt(sum(a * a for a in axis))
            if norm < 1e-12:
                raise ParameterError(f"{w}: axis must be non-zero, got {axis}")
            axis = tuple(a / norm for a in axis)
        object.__setattr__(self, "axis", axis)
        xyz = _vec3(f"{w}: origin_xyz", self.origin_xyz)
        for k, x in enumerate(xyz):
            if isinstance(x, float):
                check_physical("length", f"{w}: origin_xyz[{k}]", x)
        object.__setattr__(self, "origin_xyz", xyz)
        object.__setattr__(self, "origin_rpy", _vec3(f"{w}: origin_rpy", self.origin_rpy))


def _inertia3(where: str, inertia: object) -> tuple:
    if _is_sym(inertia):
        if inertia.shape != (3, 3):
            raise ParameterError(f"{where}: expected a 3x3 matrix, got shape {inertia.shape}")
        return tuple(tuple(inertia[i, j] for j in range(3)) for i in range(3))
    try:
        rows = [list(r) for r in inertia]  # type: ignore[union-attr]
    except TypeError:
        raise ParameterError(f"{where}: expected a 3x3 matrix, got {inertia!r}") from None
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise ParameterError(f"{where}: expected a 3x3 matrix (3 rows of 3)")
    return tuple(
        tuple(_number(f"{where}[{i}][{j}]", x) for j, x in enumerate(r)) for i, r in enumerate(rows)
    )


@dataclass(frozen=True)
class Link:
    """A rigid body: ``mass``, centre of mass ``com`` and inertia tensor ``inertia``
    (3×3, about the centre of mass), both in the link frame.

    Numeric inertias must be symmetric and positive semi-definite with principal moments
    that satisfy the triangle inequality (``I1 + I2 ≥ I3``, as every real body's do); the
    mass must be positive, or zero with a zero inertia (a massless link). With
    ``physical=False`` only the mass's sign and the inertia's symmetry are checked (a URDF
    whose inertias are not all physical: its reader checks the mass matrix instead)."""

    mass: object = 0.0
    com: tuple = (0.0, 0.0, 0.0)
    inertia: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    name: str = "link"
    physical: bool = True

    def __post_init__(self) -> None:
        w = self.name
        mass = _number(f"{w}: mass", self.mass)
        com = _vec3(f"{w}: com", self.com)
        inertia = _inertia3(f"{w}: inertia", self.inertia)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)
        flat = [x for r in inertia for x in r]
        if isinstance(mass, float) and mass < 0:
            raise ParameterError(f"{w}: mass must be >= 0, got {mass}")
        if isinstance(mass, float):
            check_physical("mass", f"{w}: mass", mass)
        for k, x in enumerate(com):
            if isinstance(x, float):
                check_physical("length", f"{w}: com[{k}]", x)
        for k, x in enumerate(flat):
            if isinstance(x, float):
                check_physical("inertia", f"{w}: inertia[{k // 3}][{k % 3}]", x)
        if not _all_float(flat):
            return
        a = np.array(inertia, dtype=float)
        scale = max(1.0, float(np.abs(a).max()))
        if not np.allclose(a, a.T, rtol=0, atol=_TOL * scale):
            raise ParameterError(f"{w}: inertia must be symmetric, got {a.tolist()}")
        if not self.physical:
            return
        ev = np.linalg.eigvalsh(0.5 * (a + a.T))
        if ev[0] < -_TOL * scale:
            raise ParameterError(
                f"{w}: inertia must be positive semi-definite, eigenvalues {ev.tolist()}"
            )
        if ev[0] + ev[1] < ev[2] - _TOL * scale:
            raise ParameterError(
                f"{w}: inertia principal moments {ev.tolist()} violate the triangle "
                "inequality I1 + I2 >= I3"
            )
        if isinstance(mass, float) and mass == 0 and np.abs(a).max() > 0:
            raise ParameterError(f"{w}: mass 0 needs a zero inertia, got {a.tolist()}")


@dataclass(frozen=True)
class Chain:
    """``n = len(joints)`` joints and as many links (link ``i`` after joint ``i``), and the
    gravity vector in the base frame."""

    joints: tuple
    links: tuple
    gravity: tuple = (0.0, 0.0, -9.81)

    def __post_init__(self) -> None:
        joints, links = tuple(self.joints), tuple(self.links)
        if not joints:
            raise ParameterError("chain: needs at least one joint")
        if len(links) != len(joints):
            raise ParameterError(
                f"chain: {len(joints)} joints need {len(joints)} links, got {len(links)}"
            )
        for k, j in enumerate(joints):
            if not isinstance(j, Joint):
                raise ParameterError(f"chain: joints[{k}] is not a Joint: {j!r}")
        for k, link in enumerate(links):
            if not isinstance(link, Link):
                raise ParameterError(f"chain: links[{k}] is not a Link: {link!r}")
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "links", links)
        grav = _vec3("chain: gravity", self.gravity)
        for k, x in enumerate(grav):
            if isinstance(x, float):
                check_physical("gravity", f"chain: gravity[{k}]", x)
        object.__setattr__(self, "gravity", grav)

    @property
    def n(self) -> int:
        return len(self.joints)


# --------------------------------------------------------------------------- geometry


def _col(v: Sequence) -> ca.SX:
    return ca.vertcat(*[ca.SX(x) if not _is_sym(x) else x for x in v])


def _mat3(rows: Sequence[Sequence]) -> ca.SX:
    return ca.vertcat(*[ca.horzcat(*[ca.SX(x) if not _is_sym(x) else x for x in r]) for r in rows])


def _skew(v: ca.SX) -> ca.SX:
    return _mat3(((0, -v[2], v[1]), (v[2], 0, -v[0]), (-v[1], v[0], 0)))


def _snap(v: float) -> float:
    """``cos``/``sin`` of a float angle with rounding residue below 1e-15 dropped, so that
    ``cos(π/2)`` is an exact 0 (and the generated code has no term multiplied by 6e-17)."""
    if abs(v) < 1e-15:
        return 0.0
    if abs(abs(v) - 1.0) < 1e-15:
        return math.copysign(1.0, v)
    return v


def _rpy(rpy: Sequence) -> ca.SX:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (exact zeros and ones at multiples of π/2)."""
    if _all_float(rpy):
        r, p, y = rpy
        cx, sx, cy, sy, cz, sz = (_snap(f(a)) for a in (r, p, y) for f in (math.cos, math.sin))
    else:
        r, p, y = (ca.SX(a) for a in rpy)
        cx, sx, cy, sy, cz, sz = (ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y))
    Rx = _mat3(((1, 0, 0), (0, cx, -sx), (0, sx, cx)))
    Ry = _mat3(((cy, 0, sy), (0, 1, 0), (-sy, 0, cy)))
    Rz = _mat3(((cz, -sz, 0), (sz, cz, 0), (0, 0, 1)))
    return ca.mtimes(Rz, ca.mtimes(Ry, Rx))


def _axis_rotation(axis: Sequence, q: ca.SX) -> ca.SX:
    """Rodrigues: ``I + sin q K + (1 − cos q) K²`` with ``K = [axis]×``."""
    if _all_float(axis):
        K = np.array(((0, -axis[2], axis[1]), (axis[2], 0, -axis[0]), (-axis[1], axis[0], 0)))
        K2 = K @ K
        return ca.SX.eye(3) + ca.sin(q) * ca.SX(ca.DM(K)) + (1 - ca.cos(q)) * ca.SX(ca.DM(K2))
    K = _skew(_col(axis))
    return ca.SX.eye(3) + ca.sin(q) * K + (1 - ca.cos(q)) * ca.mtimes(K, K)


def _joint_transform(joint: Joint, q: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(R, p, z)``: the link frame's rotation and origin in the parent frame, and the
    joint axis in the link frame."""
    R0 = _rpy(joint.origin_rpy)
    p0 = _col(joint.origin_xyz)
    z = _col(joint.axis)
    if joint.kind == "revolute":
        return ca.mtimes(R0, _axis_rotation(joint.axis, q)), p0, z
    return R0, p0 + ca.mtimes(R0, z) * q, z


def _as_col(v: object, n: int, what: str) -> ca.SX:
    v = ca.SX(v) if not isinstance(v, ca.SX) else v
    if v.numel() != n:
        raise ParameterError(f"{what}: expected {n} entries, got {v.numel()}")
    return ca.reshape(v, n, 1)


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.cross(a, b)


def _transforms(chain: Chain, q: ca.SX) -> list[tuple[ca.SX, ca.SX, ca.SX]]:
    return [_joint_transform(j, q[i]) for i, j in enumerate(chain.joints)]


def _link_inertia(link: Link) -> tuple[ca.SX, ca.SX, ca.SX]:
    return (
        ca.SX(link.mass) if not _is_sym(link.mass) else link.mass,
        _col(link.com),
        _mat3(link.inertia),
    )


# --------------------------------------------------------------------------- dynamics


def rnea(chain: Chain, q: object, dq: object, ddq: object) -> ca.SX:
    """Joint forces ``τ = B(q) q̈ + C(q, q̇) q̇ + G(q)`` by recursive Newton–Euler.

    3-vector form in link frames: velocities and accelerations outward from the base
    (which accelerates at ``−gravity``, so gravity needs no separate term), forces and
    moments inward; ``τ_i`` is the moment (revolute) or force (prismatic) along the axis.
    """
    n = chain.n
    q, dq, ddq = (_as_col(v, n, w) for v, w in ((q, "q"), (dq, "dq"), (ddq, "ddq")))
    tf = _transforms(chain, q)
    w = ca.SX.zeros(3)
    dw = ca.SX.zeros(3)
    a = -_col(chain.gravity)
    forces = []
    for i, (joint, link) in enumerate(zip(chain.joints, chain.links, strict=True)):
        R, p, z = tf[i]
        Rt = R.T
        a = ca.mtimes(Rt, a + _cross(dw, p) + _cross(w, _cross(w, p)))
        w_in = ca.mtimes(Rt, w)
        dw = ca.mtimes(Rt, dw)
        if joint.kind == "revolute":
            w = w_in + z * dq[i]
            dw = dw + z * ddq[i] + _cross(w_in, z * dq[i])
        else:
            w = w_in
            a = a + z * ddq[i] + 2 * _cross(w, z * dq[i])
        m, c, Ic = _link_inertia(link)
        ac = a + _cross(dw, c) + _cross(w, _cross(w, c))
        F = m * ac
        N = ca.mtimes(Ic, dw) + _cross(w, ca.mtimes(Ic, w))
        forces.append((F, N, c))
    tau = [None] * n
    f_next = ca.SX.zeros(3)
    n_next = ca.SX.zeros(3)
    for i in reversed(range(n)):
        F, N, c = forces[i]
        if i + 1 < n:
            R1, p1, _ = tf[i + 1]
            f_child = ca.mtimes(R1, f_next)
            n_child = ca.mtimes(R1, n_next) + _cross(p1, f_child)
        else:
            f_child = ca.SX.zeros(3)
            n_child = ca.SX.zeros(3)
        f_next = F + f_child
        n_next = N + _cross(c, F) + n_child
        z = tf[i][2]
        tau[i] = ca.dot(z, n_next if chain.joints[i].kind == "revolute" else f_next)
    return ca.vertcat(*tau)


def mass_matrix(chain: Chain, q: object) -> ca.SX:
    """The n×n inertia matrix ``B(q)`` by the composite-rigid-body algorithm.

    In 3-vector form: each composite body (a link and everything after it) is its mass
    ``m``, first moment ``h = m c`` and rotational inertia ``I`` about its frame's origin,
    moved into the parent frame by ``h' = R h + m p`` and
    ``I' = R I Rᵀ − [Rh×][p×] − [p×][Rh×] − m [p×]²``; the momentum of composite ``i``
    moving with joint ``i`` alone, ``(n, f) = (I z, z × h)`` (prismatic ``(h × z, m z)``),
    carried down the chain by ``f' = R f``, ``n' = R n + p × f'``, gives row ``i`` of ``B``
    against each joint axis. Fewer operations than the 6×6 spatial form; the tests compare
    it with :func:`rnea` and the Lagrangian.
    """
    n = chain.n
    q = _as_col(q, n, "q")
    tf = _transforms(chain, q)
    m, h, I = [], [], []
    for link in chain.links:
        mi, c, Ic = _link_inertia(link)
        cx = _skew(c)
        m.append(mi)
        h.append(mi * c)
        I.append(Ic - mi * ca.mtimes(cx, cx))
    H = [[None] * n for _ in range(n)]

    def along(j: int, nv: ca.SX, fv: ca.SX) -> ca.SX:
        z = tf[j][2]
        return ca.dot(z, nv if chain.joints[j].kind == "revolute" else fv)

    for i in reversed(range(n)):
        z = tf[i][2]
        if chain.joints[i].kind == "revolute":
            nv, fv = ca.mtimes(I[i], z), _cross(z, h[i])
        else:
            nv, fv = _cross(h[i], z), m[i] * z
        H[i][i] = along(i, nv, fv)
        for j in range(i, 0, -1):
            R, p, _ = tf[j]
            fv = ca.mtimes(R, fv)
            nv = ca.mtimes(R, nv) + _cross(p, fv)
            H[i][j - 1] = H[j - 1][i] = along(j - 1, nv, fv)
        if i > 0:
            R, p, _ = tf[i]
            Rh = ca.mtimes(R, h[i])
            px, Rhx = _skew(p), _skew(Rh)
            m[i - 1] = m[i - 1] + m[i]
            h[i - 1] = h[i - 1] + Rh + m[i] * p
            I[i - 1] = (
                I[i - 1]
                + ca.mtimes(R, ca.mtimes(I[i], R.T))
                - ca.mtimes(Rhx, px)
                - ca.mtimes(px, Rhx)
                - m[i] * ca.mtimes(px, px)
            )
    return ca.vertcat(*[ca.horzcat(*row) for row in H])


def _outer(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.mtimes(a, b.T)


def _symmetric(rows: Sequence[Sequence]) -> ca.SX:
    """The symmetric 3×3 matrix whose upper triangle is that of ``rows`` (the lower one is
    not evaluated: half the operations of a product known to be symmetric)."""
    return _mat3([[rows[min(i, j)][max(i, j)] for j in range(3)] for i in range(3)])


def _sym_outer(a: ca.SX, s: ca.SX) -> ca.SX:
    """``s a aᵀ`` (symmetric)."""
    return _symmetric([[s * a[i] * a[j] if j >= i else None for j in range(3)] for i in range(3)])


def _sym_rotate(R: ca.SX, X: ca.SX) -> ca.SX:
    """``R X Rᵀ`` of a symmetric ``X`` (symmetric)."""
    T = ca.mtimes(X, R.T)
    return _symmetric(
        [[ca.dot(R[i, :].T, T[:, j]) if j >= i else None for j in range(3)] for i in range(3)]
    )


def aba(chain: Chain, q: object, dq: object, tau: object, armature: object = None) -> ca.SX:
    """Joint accelerations ``q̈ = (B(q) + diag(armature))⁻¹ (τ − C(q, q̇) q̇ − G(q))`` by the
    articulated-body algorithm (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, §7.3).

    Spatial vectors in link frames as pairs of 3-vectors, angular part first: a velocity
    ``(ω, v)`` of the link frame's origin, a force ``(n, f)`` about it. An articulated inertia
    is held as its three 3×3 blocks ``[[A, H], [Hᵀ, M]]`` (force ``= (A ω + H v, Hᵀ ω + M v)``;
    a rigid body's are ``A = I_o``, ``H = [h×]``, ``M = m 1`` with ``h = m c``). Three passes:
    outward, the link velocities, the velocity-product accelerations ``c = v × S q̇`` and the
    bias forces ``p = v ×* I v``; inward, each link's articulated inertia and bias force,
    with ``U = I S``, ``D = Sᵀ U + armature`` and ``u = τ − Sᵀ p``, passed to its parent as
    ``I − U Uᵀ/D`` and ``p + I c + U u/D``, rotated (``R · Rᵀ`` blockwise) and shifted to the
    parent's origin; outward again, ``q̈ = (u − Uᵀ a')/D`` with ``a' = X a_parent + c``. The
    base accelerates at ``−gravity`` (as in :func:`rnea`). ``armature`` (one entry per
    joint, or None) is the reflected rotor inertia that :class:`~armsmc.models.description.
    ArmDescription` adds to ``B``'s diagonal; it enters ``D`` (as Pinocchio's ``aba`` does).
    """
    n = chain.n
    q, dq, tau = (_as_col(v, n, w) for v, w in ((q, "q"), (dq, "dq"), (tau, "tau")))
    arm = ca.SX.zeros(n) if armature is None else _as_col(armature, n, "armature")
    tf = _transforms(chain, q)
    rev = [j.kind == "revolute" for j in chain.joints]
    # outward: velocities, velocity-product accelerations, bias forces, rigid inertias
    w, v = ca.SX.zeros(3), ca.SX.zeros(3)
    cs, IA, pA = [], [], []
    for i, link in enumerate(chain.links):
        R, p, z = tf[i]
        Rt = R.T
        w_in = ca.mtimes(Rt, w)
        v_in = ca.mtimes(Rt, v + _cross(w, p))
        sq = z * dq[i]
        if rev[i]:
            w, v = w_in + sq, v_in
            cs.append((_cross(w_in, sq), _cross(v_in, sq)))
        else:
            w, v = w_in, v_in + sq
            cs.append((ca.SX.zeros(3), _cross(w_in, sq)))
        m, c, Ic = _link_inertia(link)
        h = m * c
        cx = _skew(c)
        A = Ic - m * ca.mtimes(cx, cx)
        H = _skew(h)
        M = m * ca.SX.eye(3)
        IA.append([A, H, M])
        n_mom = ca.mtimes(A, w) + _cross(h, v)
        f_mom = m * v + _cross(w, h)
        pA.append([_cross(w, n_mom) + _cross(v, f_mom), _cross(w, f_mom)])
    # inward: articulated inertias and bias forces
    U, Dinv, u = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        A, H, M = IA[i]
        pn, pf = pA[i]
        z = tf[i][2]
        if rev[i]:
            Un, Uf = ca.mtimes(A, z), ca.mtimes(H.T, z)
            D = ca.dot(z, Un) + arm[i]
            u[i] = tau[i] - ca.dot(z, pn)
        else:
            Un, Uf = ca.mtimes(H, z), ca.mtimes(M, z)
            D = ca.dot(z, Uf) + arm[i]
            u[i] = tau[i] - ca.dot(z, pf)
        U[i], Dinv[i] = (Un, Uf), 1 / D
        if i == 0:
            break
        Aa = A - _sym_outer(Un, Dinv[i])
        Ha = H - Dinv[i] * _outer(Un, Uf)
        Ma = M - _sym_outer(Uf, Dinv[i])
        cn, cf = cs[i]
        gain = u[i] * Dinv[i]
        pan = pn + ca.mtimes(Aa, cn) + ca.mtimes(Ha, cf) + Un * gain
        paf = pf + ca.mtimes(Ha.T, cn) + ca.mtimes(Ma, cf) + Uf * gain
        _to_parent(tf[i][0], tf[i][1], (Aa, Ha, Ma), (pan, paf), IA[i - 1], pA[i - 1])
    return _aba_accelerations(chain, tf, rev, cs, U, Dinv, u)


def _to_parent(R, p, inertia, force, IA_parent: list, pA_parent: list) -> None:
    """Add a child's articulated inertia and bias force to its parent's (ABA's inward pass):
    rotate the blocks into the parent's frame, then shift them from the child's origin p."""
    Aa, Ha, Ma = inertia
    pan, paf = force
    Ar = _sym_rotate(R, Aa)
    Hr = ca.mtimes(R, ca.mtimes(Ha, R.T))
    Mr = _sym_rotate(R, Ma)
    px = _skew(p)
    pxH = ca.mtimes(px, Hr.T)
    pMp = ca.mtimes(px, Mr)
    shift = _symmetric(
        [[pxH[r, c] + pxH[c, r] - ca.dot(pMp[r, :].T, px[:, c]) if c >= r else None
          for c in range(3)] for r in range(3)]
    )  # fmt: skip
    IA_parent[0] = IA_parent[0] + Ar + shift
    IA_parent[1] = IA_parent[1] + Hr + ca.mtimes(px, Mr)
    IA_parent[2] = IA_parent[2] + Mr
    fp = ca.mtimes(R, paf)
    pA_parent[0] = pA_parent[0] + ca.mtimes(R, pan) + _cross(p, fp)
    pA_parent[1] = pA_parent[1] + fp


def _aba_accelerations(chain: Chain, tf, rev, cs, U, Dinv, u) -> ca.SX:
    """ABA's last, outward pass: the joint accelerations."""
    aw, av = ca.SX.zeros(3), -_col(chain.gravity)
    ddq = [None] * chain.n
    for i in range(chain.n):
        R, p, z = tf[i]
        Rt = R.T
        cn, cf = cs[i]
        aw, av = ca.mtimes(Rt, aw) + cn, ca.mtimes(Rt, av + _cross(aw, p)) + cf
        Un, Uf = U[i]
        ddq[i] = (u[i] - ca.dot(Un, aw) - ca.dot(Uf, av)) * Dinv[i]
        if rev[i]:
            aw = aw + z * ddq[i]
        else:
            av = av + z * ddq[i]
    return ca.vertcat(*ddq)


def bias(chain: Chain, q: object, dq: object) -> ca.SX:
    """``C(q, q̇) q̇ + G(q) = rnea(q, q̇, 0)``."""
    return rnea(chain, q, dq, ca.SX.zeros(chain.n))


def gravity(chain: Chain, q: object) -> ca.SX:
    """``G(q) = rnea(q, 0, 0)``."""
    return rnea(chain, q, ca.SX.zeros(chain.n), ca.SX.zeros(chain.n))


def link_poses(chain: Chain, q: object) -> list[tuple[ca.SX, ca.SX]]:
    """Each link frame's rotation and origin in the base frame."""
    q = _as_col(q, chain.n, "q")
    R, p = ca.SX.eye(3), ca.SX.zeros(3)
    out = []
    for Ri, pi, _ in _transforms(chain, q):
        p = p + ca.mtimes(R, pi)
        R = ca.mtimes(R, Ri)
        out.append((R, p))
    return out


def potential_energy(chain: Chain, q: object) -> ca.SX:
    """``V = −Σ m_i gᵀ p_com,i`` (base frame)."""
    g = _col(chain.gravity)
    V = ca.SX(0)
    for (R, p), link in zip(link_poses(chain, q), chain.links, strict=True):
        m, c, _ = _link_inertia(link)
        V = V - m * ca.dot(g, p + ca.mtimes(R, c))
    return V


def kinetic_energy(chain: Chain, q: object, dq: object) -> ca.SX:
    """``T = Σ ½ m_i |v_com,i|² + ½ ω_iᵀ I_i ω_i`` from the link velocities (link frames)."""
    n = chain.n
    q, dq = _as_col(q, n, "q"), _as_col(dq, n, "dq")
    w, v = ca.SX.zeros(3), ca.SX.zeros(3)
    T = ca.SX(0)
    for i, (R, p, z) in enumerate(_transforms(chain, q)):
        joint, link = chain.joints[i], chain.links[i]
        v = ca.mtimes(R.T, v + _cross(w, p))
        w = ca.mtimes(R.T, w)
        if joint.kind == "revolute":
            w = w + z * dq[i]
        else:
            v = v + z * dq[i]
        m, c, Ic = _link_inertia(link)
        vc = v + _cross(w, c)
        T = T + 0.5 * m * ca.dot(vc, vc) + 0.5 * ca.dot(w, ca.mtimes(Ic, w))
    return T


def casadi_functions(
    chain: Chain, params: ca.SX | None = None
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """``(B, Cq, G)`` as ``ca.Function``s of ``x = (q, q̇)`` (length 2n); ``Cq`` is
    ``C(q, q̇) q̇`` (bias minus gravity). If the chain holds symbols, pass them as
    ``params`` (an SX column): every function then takes ``(x, params)``."""
    n = chain.n
    x = ca.SX.sym("x", 2 * n)
    q, dq = x[:n], x[n:]
    args = [x] if params is None else [x, params]
    G = gravity(chain, q)
    return (
        ca.Function("B", args, [mass_matrix(chain, q)]),
        ca.Function("Cq", args, [bias(chain, q, dq) - G]),
        ca.Function("G", args, [G]),
    )


def planar_chain(n: int, M: Sequence, L: Sequence, g: object = 9.81) -> Chain:
    """The ``planar-N`` arm (:mod:`armsmc.models.planar`) as a chain.

    The arm's plane is the base ``x``–``z`` plane (``z`` up, gravity ``(0, 0, −g)``), every
    joint axis is ``+y``: a rotation by ``q`` about ``y`` carries ``(0, 0, L)`` to
    ``(L sin q, 0, L cos q)``, so ``q1`` is measured from the upward vertical towards
    ``+x`` and every further angle relative to the previous link, with the sign of
    ``planar``. Link ``i`` is a point mass ``M_i`` at its tip ``(0, 0, L_i)`` (zero
    inertia); joint ``i + 1`` sits there.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"planar chain: n must be a positive integer, got {n!r}")
    M, L = list(M), list(L)
    if len(M) != n or len(L) != n:
        raise ParameterError(f"planar chain: need {n} masses and {n} lengths")
    zero = ((0.0, 0.0, 0.0),) * 3
    joints, links = [], []
    for i in range(n):
        origin = (0.0, 0.0, 0.0) if i == 0 else (0.0, 0.0, L[i - 1])
        joints.append(Joint("revolute", (0.0, 1.0, 0.0), origin, name=f"joint {i + 1}"))
        links.append(Link(M[i], (0.0, 0.0, L[i]), zero, name=f"link {i + 1}"))
    neg_g = -g if _is_sym(g) else -_number("planar chain: g", g)
    return Chain(tuple(joints), tuple(links), (0.0, 0.0, neg_g))
