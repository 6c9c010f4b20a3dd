"""URDF → :class:`~armsmc.models.description.ArmDescription`: the serial chain from the root
link (or ``base``) to ``tip``.

Read with the standard library's XML parser (``xml.parsers.expat`` into an
``xml.etree.ElementTree`` tree); nothing is fetched: a file with a ``<!DOCTYPE>`` (and so
any ``<!ENTITY>``) is refused outright, and meshes (``<visual>``, ``<collision>``) are
never read.

The rules:

* the chain is the path from ``base`` (default: the root link) to ``tip``; its
  ``revolute``, ``continuous`` (= revolute without position limits) and ``prismatic`` joints
  are the arm's joints, named as in the file. Without ``tip``: if every leaf below ``base``
  lies on one moving chain (the leaves differ only by fixed joints, as ``ur5_robot.urdf``'s
  ``base``, ``ee_link`` and ``tool0``), that chain, the tip named by ``tool0`` if it is a
  leaf, else by the deepest leaf, else the first by name (every such tip is the same arm);
  leaves on different moving chains are an error listing them;
* ``fixed`` joints are merged: the bodies they join are one rigid body (mass, centre of
  mass and inertia combined by the parallel-axis theorem, frames composed); joints off
  the chain are locked at zero and their subtrees ride rigidly on the chain body they hang
  from (what ``pinocchio.buildReducedModel`` does); bodies before the first moving joint
  are fixed to the base and play no part;
* a ``<mimic joint multiplier offset>`` joint on the chain whose source is off the chain
  (locked at 0) is locked at its offset; one whose source is on the chain (a coupled joint
  ``q_j = a q_i + b``) is refused, naming the tip above it;
* ``<inertial><origin xyz rpy>`` places and rotates the inertia (``R I Rᵀ``). An inertia
  that is not a real body's only by round-off (:data:`INERTIA_RTOL`) is accepted silently;
  one that is not a real body's (:func:`inertia_defect`) is accepted with one note naming
  the links, provided ``B`` stays positive definite at ``q = 0`` and at random
  configurations (:data:`B_RTOL`, :data:`B_SAMPLES`) — the description's
  ``inertia_check`` is then ``"mass-matrix"``;
* ``<limit effort velocity>`` → torque and velocity limits (``"0"``: no limit, a note),
  ``<limit lower upper>`` → position limits (``lower >= upper``: none, a note),
  ``<dynamics damping friction>`` → viscous and Coulomb friction (Coulomb model
  ``tanh(q̇/0.01)``);
* parameters: ``m1 … mn``, the mass of each moving (merged) body — its centre of mass and
  its inertia about it stay fixed, so changing ``m_i`` adds or removes mass at the body's
  centre of mass — and ``g``, gravity ``(0, 0, −g)`` in the base link's frame.

Notes are one :class:`~armsmc.errors.ArmFileWarning` per file. Refused, in one line naming
the element (:class:`~armsmc.errors.ConfigError` for the file's structure,
:class:`~armsmc.errors.ParameterError` for its values): malformed XML or numbers, a
``<!DOCTYPE>``, a joint type other than revolute, continuous, prismatic or fixed
(``floating`` and ``planar`` too), a coupled ``<mimic>`` joint on the chain, a link with two
parents, a loop, several roots, an unknown ``tip`` or ``base`` (with the closest link), a
negative mass or limit, a chain with no moving joint, a mass matrix that is not positive
definite, and a chain whose mass matrix at ``q = 0`` is singular (a joint that moves no
mass, e.g. a massless last link), which names the joint and the tip above it.
"""

from __future__ import annotations

import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

import numpy as np

from ..errors import ArmFileWarning, ConfigError, ParameterError, closest, shorten
from .arm_file import check_mass_matrix, safe_arm_name
from .chain import Link
from .description import ArmDescription, JointSpec, LinkSpec

#: Joint types of the URDF that a chain may hold.
MOVING = ("revolute", "continuous", "prismatic")
TYPES = (*MOVING, "fixed")
#: Largest URDF read [bytes] (a real robot's URDF without meshes is well under 1 MB).
MAX_BYTES = 20_000_000
#: How many link names an error message lists at most.
_LIST = 12
#: A link's inertia may miss being a real body's by this much, relative to its largest
#: principal moment, and count as round-off (accepted silently; see :func:`inertia_defect`).
INERTIA_RTOL = 1e-6
#: ... and by this much absolutely [kg m²] (an inertia of 1e-35 is a zero written in floats).
INERTIA_ATOL = 1e-15
#: ``B`` may have an eigenvalue down to ``-B_RTOL * max|λ|`` (round-off) at the random
#: configurations checked when some inertia is not physical (:func:`_check_mass_matrix`).
B_RTOL = 1e-12
#: Random configurations at which ``B`` must be positive definite (seeded).
B_SAMPLES = 32


class _Refused(Exception):
    pass


def _parse_xml(path: str) -> ET.Element:
    """The document's root element; ``<!DOCTYPE>``/``<!ENTITY>`` refused, nothing fetched."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None
    if len(data) > MAX_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_BYTES} bytes; not a URDF armsmc reads")
    builder = ET.TreeBuilder()
    parser = expat.ParserCreate()

    def refuse(*_args: object) -> None:
        raise _Refused

    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.StartElementHandler = builder.start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(data, True)
    except _Refused:
        raise ConfigError(
            f"{path}: line {parser.CurrentLineNumber}: <!DOCTYPE>/<!ENTITY> declarations are "
            "not allowed in a URDF"
        ) from None
    except expat.ExpatError as e:
        raise ConfigError(f"{path}: not well-formed XML: {e}") from None
    return builder.close()


# --------------------------------------------------------------------------- numbers


def _floats(where: str, text: str | None, n: int, default: tuple | None = None) -> tuple:
    if text is None:
        if default is None:
            raise ConfigError(f"{where} is missing")
        return default
    parts = text.split()
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(parts) != n or len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{where} must be {n} finite number{'s' * (n > 1)}; got {shorten(text)}")
    return vals


def _float(where: str, text: str | None, default: float | None = None) -> float:
    return _floats(where, text, 1, None if default is None else (default,))[0]


def _rot(rpy: tuple) -> np.ndarray:
    r, p, y = rpy
    cx, sx, cy, sy, cz, sz = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))  # fmt: skip
    Rx = np.array(((1, 0, 0), (0, cx, -sx), (0, sx, cx)))
    Ry = np.array(((cy, 0, sy), (0, 1, 0), (-sy, 0, cy)))
    Rz = np.array(((cz, -sz, 0), (sz, cz, 0), (0, 0, 1)))
    return Rz @ Ry @ Rx


def rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """``(roll, pitch, yaw)`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (any rotation)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: only roll ∓ yaw is defined; take yaw = 0
        yaw = 0.0
        roll = math.atan2(-R[1, 2], R[1, 1])
    return (roll, pitch, yaw)


def _origin(where: str, el: ET.Element | None) -> tuple[tuple, tuple]:
    if el is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return (
        _floats(f"{where}: <origin xyz>", el.get("xyz"), 3, (0.0, 0.0, 0.0)),
        _floats(f"{where}: <origin rpy>", el.get("rpy"), 3, (0.0, 0.0, 0.0)),
    )


def _transform(xyz: tuple, rpy: tuple) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _rot(rpy)
    T[:3, 3] = xyz
    return T


# --------------------------------------------------------------------------- elements


class _Body:
    """Mass, centre of mass and inertia about it, accumulated in one frame."""

    def __init__(self) -> None:
        self.parts: list[tuple[float, np.ndarray, np.ndarray]] = []

    def add(self, T: np.ndarray, inertial: tuple | None) -> None:
        if inertial is None:
            return
        m, c, Ic = inertial
        R = T[:3, :3]
        self.parts.append((m, T[:3, :3] @ c + T[:3, 3], R @ Ic @ R.T))

    def merged(self) -> tuple[float, np.ndarray, np.ndarray]:
        if len(self.parts) == 1:  # as written, no round-off
            m, c, Ic = self.parts[0]
            return float(m), c, Ic
        M = sum(m for m, _, _ in self.parts)
        inertia = np.zeros((3, 3))
        if M == 0:
            for _, _, Ic in self.parts:
                inertia += Ic
            return 0.0, np.zeros(3), inertia
        com = sum(m * c for m, c, _ in self.parts) / M
        for m, c, Ic in self.parts:
            d = c - com
            inertia += Ic + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
        return float(M), com, 0.5 * (inertia + inertia.T)


def _inertial(path: str, name: str, el: ET.Element) -> tuple | None:
    """``(mass, com, inertia about com)`` in the link frame, or ``None``; the inertia as
    written (its physics is judged later, for the links that move: :func:`inertia_defect`)."""
    inertial = el.find("inertial")
    if inertial is None:
        return None
    w = f"{path}: link {name!r}: <inertial>"
    xyz, rpy = _origin(w, inertial.find("origin"))
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise ConfigError(f"{w} has no <mass>")
    m = _float(f"{w}: <mass value>", mass_el.get("value"))
    if m < 0:
        raise ParameterError(f"{w}: <mass value> must be >= 0; got {m}")
    i_el = inertial.find("inertia")
    if i_el is None:
        raise ConfigError(f"{w} has no <inertia>")
    k = {a: _float(f"{w}: <inertia {a}>", i_el.get(a), 0.0)
         for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}  # fmt: skip
    inertia = np.array(
        ((k["ixx"], k["ixy"], k["ixz"]), (k["ixy"], k["iyy"], k["iyz"]),
         (k["ixz"], k["iyz"], k["izz"]))
    )  # fmt: skip
    R = _rot(rpy)
    Ic = R @ inertia @ R.T
    return m, np.array(xyz), 0.5 * (Ic + Ic.T)


def inertia_defect(mass: float, inertia) -> str | None:
    """What keeps ``(mass, inertia)`` from being a real rigid body, beyond round-off; ``None``
    if nothing does.

    Round-off is anything within :data:`INERTIA_RTOL` of the largest principal moment (URDF
    files write 6 or 7 significant digits): an eigenvalue of ``-2.5e-22`` beside ``3e-6``, or
    principal moments that miss ``I1 + I2 >= I3`` by less. Beyond it: a negative principal
    moment, the triangle inequality broken, or a zero mass with a non-zero inertia.
    """
    a = np.asarray(inertia, dtype=float)
    ev = np.linalg.eigvalsh(0.5 * (a + a.T))
    top = float(np.abs(ev).max())
    tol = INERTIA_RTOL * top + INERTIA_ATOL
    if ev[0] < -tol:
        return f"a negative principal moment of inertia (principal moments {_moments(ev)})"
    if ev[0] + ev[1] < ev[2] - tol:
        return (f"principal moments {_moments(ev)} that break the triangle inequality "
                "I1 + I2 >= I3")  # fmt: skip
    if mass == 0 and top > INERTIA_ATOL:
        return f"mass 0 with a non-zero inertia (principal moments {_moments(ev)})"
    return None


def _moments(ev) -> str:
    return ", ".join(f"{v:.4g}" for v in ev)


class _Joint:
    def __init__(self, path: str, el: ET.Element, links: dict) -> None:
        name = el.get("name")
        if not name:
            raise ConfigError(f"{path}: a <joint> has no name")
        self.name = name
        w = self.where = f"{path}: joint {name!r}"
        kind = el.get("type")
        if kind not in TYPES:
            extra = closest(kind, TYPES) if isinstance(kind, str) else ""
            raise ConfigError(
                f"{w}: type {shorten(kind)} is not supported (only revolute, continuous, "
                f"prismatic, fixed){extra}"
            )
        self.kind = kind
        for end in ("parent", "child"):
            e = el.find(end)
            link = None if e is None else e.get("link")
            if link is None:
                raise ConfigError(f"{w}: <{end} link=...> is missing")
            if link not in links:
                raise ConfigError(
                    f"{w}: <{end} link={link!r}> is not a link of the file{closest(link, links)}"
                )
            setattr(self, end, link)
        xyz, rpy = _origin(w, el.find("origin"))
        self.xyz, self.rpy = xyz, rpy
        self.T = _transform(xyz, rpy)
        axis_el = el.find("axis")
        self.axis = _floats(
            f"{w}: <axis xyz>", None if axis_el is None else axis_el.get("xyz"), 3,
            (1.0, 0.0, 0.0),
        )  # fmt: skip
        if kind in MOVING and math.sqrt(sum(a * a for a in self.axis)) < 1e-12:
            raise ParameterError(f"{w}: <axis xyz> must be non-zero; got {self.axis}")
        lim = el.find("limit")
        self.effort = self.velocity = None
        self.position: tuple | None = None
        self.notes: list[str] = []
        if lim is not None:
            lower, upper = (
                None if lim.get(a) is None else _float(f"{w}: <limit {a}>", lim.get(a))
                for a in ("lower", "upper")
            )
            if kind != "continuous" and lower is not None and upper is not None:
                if lower < upper:
                    self.position = (lower, upper)
                else:
                    self.notes.append("<limit lower upper> with lower >= upper read as no "
                                      "position limit")  # fmt: skip
            for a in ("effort", "velocity"):
                if lim.get(a) is not None:
                    v = _float(f"{w}: <limit {a}>", lim.get(a))
                    if v == 0:  # what exporters write for "none", as other readers take it
                        self.notes.append(f'<limit {a}="0"> read as no {a} limit')
                    else:
                        setattr(self, a, v)
        dyn = el.find("dynamics")
        self.damping = self.friction = 0.0
        if dyn is not None:
            for a in ("damping", "friction"):
                setattr(self, a, _float(f"{w}: <dynamics {a}>", dyn.get(a), 0.0))
        mim = el.find("mimic")
        self.mimic: tuple | None = None
        if mim is not None:
            src = mim.get("joint")
            if not src:
                raise ConfigError(f"{w}: <mimic joint=...> is missing")
            self.mimic = (
                src,
                _float(f"{w}: <mimic multiplier>", mim.get("multiplier"), 1.0),
                _float(f"{w}: <mimic offset>", mim.get("offset"), 0.0),
            )

    def motion(self, q: float) -> np.ndarray:
        """The joint's own motion by ``q`` (a rotation about, or a translation along, its
        axis) as a 4×4 transform."""
        T = np.eye(4)
        if q == 0.0 or self.kind == "fixed":
            return T
        a = np.asarray(self.axis, dtype=float)
        a = a / np.linalg.norm(a)
        if self.kind == "prismatic":
            T[:3, 3] = q * a
            return T
        K = np.array(((0, -a[2], a[1]), (a[2], 0, -a[0]), (-a[1], a[0], 0)))
        T[:3, :3] = np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * (K @ K)
        return T

    def check_moving(self) -> None:
        """What a joint of the chain must satisfy (joints off it are locked: not checked)."""
        w = self.where
        for a in ("effort", "velocity"):
            v = getattr(self, a)
            if v is not None and not v > 0:
                raise ParameterError(
                    f'{w}: <limit {a}> must be > 0 (leave it out, or write {a}="0", for no '
                    f"limit); got {v}"
                )
        for a in ("damping", "friction"):
            if getattr(self, a) < 0:
                raise ParameterError(f"{w}: <dynamics {a}> must be >= 0; got {getattr(self, a)}")


def _tip_rule(leaves: list[str], depth: dict[str, int]) -> str:
    """The tip among leaves on one moving chain: ``tool0`` (the ROS-Industrial tool frame)
    if it is one of them, else the deepest (most joints from the base), else the first by
    name. All of them give the same arm (the frames after the last moving joint are one
    body), so the rule only names it."""
    if "tool0" in leaves:
        return "tool0"
    return sorted(leaves, key=lambda ln: (-depth[ln], ln))[0]


def _names(names: list[str]) -> str:
    shown = ", ".join(names[:_LIST])
    return shown + (f", ... ({len(names)} in all)" if len(names) > _LIST else "")


@dataclass
class _Tree:
    """The links and joints of a URDF, checked to form one tree."""

    path: str
    robot: str
    name: str
    links: dict
    inertials: dict
    joints: dict
    parent_of: dict
    children: dict
    root: str

    def below(self, ln: str) -> list[str]:
        out, stack = [], [ln]
        while stack:
            cur = stack.pop()
            out.append(cur)
            stack.extend(j.child for j in reversed(self.children[cur]))
        return out

    def path_to(self, ln: str, base: str, tip: str | None) -> list[_Joint]:
        out, cur = [], ln
        while cur != base:
            if cur not in self.parent_of:
                raise ConfigError(f"{self.path}: tip {tip!r} is not below base {base!r}")
            out.append(self.parent_of[cur])
            cur = self.parent_of[cur].parent
        return out[::-1]


def _links(path: str, root: ET.Element, robot: str) -> dict[str, ET.Element]:
    links: dict[str, ET.Element] = {}
    for el in root.findall("link"):
        ln = el.get("name")
        if not ln:
            raise ConfigError(f"{path}: a <link> has no name")
        if ln in links:
            raise ConfigError(f"{path}: link {ln!r} is defined twice")
        if len(el.findall("inertial")) > 1:
            raise ConfigError(f"{path}: link {ln!r} has more than one <inertial>")
        links[ln] = el
    if not links:
        raise ConfigError(f"{path}: robot {robot!r} has no <link>")
    return links


def _read_tree(path: str) -> _Tree:
    """The URDF's links and joints as one tree (one line for a loop, a second parent, several
    roots, an unexpanded xacro file)."""
    root = _parse_xml(path)
    if root.tag != "robot":
        raise ConfigError(f"{path}: the root element is <{root.tag}>, not <robot>")
    robot = root.get("name") or Path(path).stem
    name = safe_arm_name(f"{path}: <robot name>", robot)
    if any(el.tag.startswith("xacro:") for el in root.iter()):
        raise ConfigError(
            f"{path}: an unexpanded xacro file; expand it first (xacro FILE > FILE.urdf)"
        )
    links = _links(path, root, robot)
    inertials = {ln: _inertial(path, ln, el) for ln, el in links.items()}
    joints: dict[str, _Joint] = {}
    parent_of: dict[str, _Joint] = {}
    children: dict[str, list[_Joint]] = {ln: [] for ln in links}
    for el in root.findall("joint"):
        j = _Joint(path, el, links)
        if j.name in joints:
            raise ConfigError(f"{path}: joint {j.name!r} is defined twice")
        joints[j.name] = j
        if j.child == j.parent:
            raise ConfigError(f"{j.where}: a loop (link {j.child!r} is its own parent)")
        if j.child in parent_of:
            raise ConfigError(
                f"{j.where}: link {j.child!r} has two parents (joints "
                f"{parent_of[j.child].name!r} and {j.name!r})"
            )
        parent_of[j.child] = j
        children[j.parent].append(j)
    roots = [ln for ln in links if ln not in parent_of]
    reached, stack = set(roots), list(roots)
    while stack:  # every link a root does not reach is on a loop or below one
        for j in children[stack.pop()]:
            reached.add(j.child)
            stack.append(j.child)
    if len(reached) < len(links):
        cur = next(ln for ln in links if ln not in reached)
        seen = {cur}
        while parent_of[cur].parent not in seen:
            cur = parent_of[cur].parent
            seen.add(cur)
        raise ConfigError(
            f"{parent_of[cur].where}: a loop (link {parent_of[cur].parent!r} is its own ancestor)"
        )
    if len(roots) > 1:
        raise ConfigError(
            f"{path}: several root links ({_names(roots)}); the joints must join all links "
            "into one tree"
        )
    return _Tree(path, robot, name, links, inertials, joints, parent_of, children, roots[0])


def _chain(tree: _Tree, tip: str | None, base: str | None) -> tuple[str, str, list[_Joint]]:
    """``(base, tip, the joints from base to tip)``: with no tip, the only moving chain's
    leaf by :func:`_tip_rule` (several moving chains: one line listing the leaves)."""
    path, robot = tree.path, tree.robot
    known = sorted(tree.links)
    for what, ln in (("base", base), ("tip", tip)):
        if ln is not None and ln not in tree.links:
            raise ConfigError(
                f"{path}: {what} {ln!r} is not a link of robot {robot!r}{closest(ln, known)}; "
                f"links: {_names(known)}"
            )
    base = tree.root if base is None else base
    if tip is None:
        leaves = sorted(ln for ln in tree.below(base) if not tree.children[ln])
        paths = {ln: tree.path_to(ln, base, tip) for ln in leaves}
        moves = {ln: [j.name for j in p if j.kind in MOVING] for ln, p in paths.items()}
        deepest = max(moves.values(), key=len)
        if any(m != deepest[: len(m)] for m in moves.values()):
            raise ConfigError(
                f"{path}: robot {robot!r} has several leaves below {base!r} on different "
                f"moving chains ({_names(leaves)}); choose one as the tip (--tip LINK, or "
                "tip= of load_arm)"
            )
        # leaves that differ only by fixed joints (ur5: base, ee_link, tool0): one chain
        tip = _tip_rule([ln for ln in leaves if len(moves[ln]) == len(deepest)],
                        {ln: len(p) for ln, p in paths.items()})  # fmt: skip
    return base, tip, tree.path_to(tip, base, tip)


def _moving(path: str, chain: list[_Joint], base: str, tip: str):
    """``(the moving joints, mimic joints locked at their offsets, notes)`` of the chain."""
    notes: list[str] = []
    on_chain = {j.name for j in chain if j.kind in MOVING}
    locked_at: dict[str, float] = {}  # mimic joints of the chain whose source is locked
    for j in chain:
        if j.kind not in MOVING or j.mimic is None:
            continue
        src, mult, off = j.mimic
        if src in on_chain:
            raise ConfigError(
                f"{j.where}: mimics joint {src!r} (q = {mult:g} q_{src} + {off:g}), which is on "
                "the chain too; coupled joints are not supported: take a tip above it "
                f"(--tip {j.parent}), or delete its <mimic> to make it an independent joint"
            )
        locked_at[j.name] = off
        notes.append(f"joint {j.name!r} mimics {src!r}, a joint off the chain (locked at 0), "
                     f"so it is locked at its offset {off:g}")  # fmt: skip
    moving = [j for j in chain if j.kind in MOVING and j.name not in locked_at]
    joint_notes: dict[str, list[str]] = {}
    if not moving:
        raise ConfigError(f"{path}: no moving joint between base {base!r} and tip {tip!r}")
    for j in moving:
        j.check_moving()
        for x in j.notes:
            joint_notes.setdefault(x, []).append(j.name)
    notes += [f"{x} (joint{'s' * (len(js) > 1)} {_names(js)})" for x, js in joint_notes.items()]
    return moving, locked_at, notes


def _bodies(tree: _Tree, base: str, moving: list[_Joint], locked_at: dict):
    """Every link below the base merged into its moving body (0: the base): ``(bodies,
    the link frames in their body's frame, the inertia defects of the moving bodies)``."""
    index = {j.name: k + 1 for k, j in enumerate(moving)}
    body_of: dict[str, int] = {base: 0}
    frame: dict[str, np.ndarray] = {base: np.eye(4)}
    stack = [base]
    while stack:
        ln = stack.pop()
        for j in tree.children[ln]:
            if j.name in index:
                body_of[j.child], frame[j.child] = index[j.name], np.eye(4)
            else:  # fixed, or a locked joint: at q = 0 (a locked mimic: at its offset)
                T = j.T @ j.motion(locked_at.get(j.name, 0.0))
                body_of[j.child], frame[j.child] = body_of[ln], frame[ln] @ T
            stack.append(j.child)
    bodies = [_Body() for _ in range(len(moving) + 1)]
    defects = []
    for ln, k in body_of.items():
        bodies[k].add(frame[ln], tree.inertials[ln])
        if k and tree.inertials[ln] is not None:  # the base's links play no part
            bad = inertia_defect(tree.inertials[ln][0], tree.inertials[ln][2])
            if bad:
                defects.append(f"link {ln!r} has {bad}")
    return bodies, frame, defects


def _specs(moving: list[_Joint], bodies: list, frame: dict) -> tuple[list, dict, bool]:
    """The joints as :class:`JointSpec` (masses named ``m1 … mn``), the parameters, and
    whether every merged body is physical."""
    specs, params = [], {}
    physical = True
    for k, j in enumerate(moving, start=1):
        Tp = frame[j.parent]
        if np.array_equal(Tp, np.eye(4)):
            xyz, rpy = j.xyz, j.rpy
        else:
            T = Tp @ j.T
            xyz, rpy = tuple(float(v) for v in T[:3, 3]), rpy_of(T[:3, :3])
        m, com, inertia = bodies[k].merged()
        try:
            Link(m, tuple(com), inertia.tolist())
        except ParameterError:  # round-off, or an inertia defect
            physical = False
        params[f"m{k}"] = m
        link = LinkSpec(
            name=j.child,
            mass=f"m{k}",
            com=tuple(float(v) for v in com),
            inertia=tuple(tuple(float(v) for v in row) for row in inertia),
        )
        specs.append(
            JointSpec(
                name=j.name, link=link, kind="prismatic" if j.kind == "prismatic" else "revolute",
                axis=j.axis, xyz=xyz, rpy=rpy, viscous=j.damping, coulomb=j.friction,
                torque_limit=j.effort, velocity_limit=j.velocity, position_limit=j.position,
            )
        )  # fmt: skip
    params["g"] = 9.81
    return specs, params, physical


def read_urdf(path: str | os.PathLike, tip: str | None = None,
              base: str | None = None) -> ArmDescription:  # fmt: skip
    """The serial arm from ``base`` (default: the root link) to ``tip`` (default: the only
    leaf) of a URDF file (see the module's rules)."""
    path = os.fspath(path)
    tree = _read_tree(path)
    base, tip, chain = _chain(tree, tip, base)
    moving, locked_at, notes = _moving(path, chain, base, tip)
    bodies, frame, defects = _bodies(tree, base, moving, locked_at)
    specs, params, physical = _specs(moving, bodies, frame)
    try:
        desc = ArmDescription(
            name=tree.name,
            joints=tuple(specs),
            gravity=(0.0, 0.0, "-g"),
            parameters=params,
            title=f"{tree.robot} (URDF), {base} to {tip}",
            source=path,
            path=path,
            inertia_check="strict" if physical and not defects else "mass-matrix",
            tip_frame=tuple(tuple(float(v) for v in row) for row in frame[tip]),
        )
    except ParameterError as e:
        msg = re.sub(rf"^arm {re.escape(tree.name)}: ", "", str(e))
        raise ParameterError(f"{path}: {msg}") from None
    if desc.inertia_check != "strict":
        _check_mass_matrix(desc, path, defects)
    try:
        check_mass_matrix(desc, path, massless={j.name: (j.child, bodies[k + 1].parts == [])
                                                for k, j in enumerate(moving)})  # fmt: skip
    except ParameterError as e:
        bad = re.search(r"joint '(.*?)': the mass matrix is singular", str(e))
        j = tree.joints.get(bad.group(1)) if bad else None
        raise ParameterError(str(e) + (f"; end the arm above it (--tip {j.parent})" if j else "")
                             ) from None  # fmt: skip
    if defects:
        notes.append(
            "inertias that are not a real body's, accepted since the arm's mass matrix stays "
            f"positive definite: {'; '.join(defects[:_LIST])}"
            + (f"; ... ({len(defects)} links in all)" if len(defects) > _LIST else "")
        )
    if notes:
        warnings.warn(f"{path}: {'; '.join(notes)}", ArmFileWarning, stacklevel=2)
    return desc


def _check_mass_matrix(desc: ArmDescription, path: str, defects: list[str]) -> None:
    """Refuse an arm whose ``B`` is not positive definite at ``q = 0`` or at :data:`B_SAMPLES`
    seeded random configurations (revolute joints in ``[-π, π]``, prismatic ones within their
    limits or ``[-1, 1]`` m): an eigenvalue below ``-B_RTOL * max|λ|``. Run when some inertia
    is not that of a real body (otherwise ``B`` is positive semi-definite by construction)."""
    B_f = desc.casadi_functions()[0]
    par = [desc.parameters[k] for k in desc.param_names]
    rng = np.random.default_rng(0)
    for k in range(B_SAMPLES + 1):
        q = np.zeros(desc.n) if k == 0 else np.array([
            rng.uniform(-math.pi, math.pi) if j.kind == "revolute"
            else rng.uniform(*(j.position_limit or (-1.0, 1.0)))
            for j in desc.joints
        ])  # fmt: skip
        B = B_f(np.concatenate([q, np.zeros(desc.n)]), par).full()
        ev = np.linalg.eigvalsh(0.5 * (B + B.T))
        if ev[0] < -B_RTOL * float(np.abs(ev).max()):
            why = "; ".join(defects[:3]) or "the merged bodies' inertias are not physical"
            raise ParameterError(
                f"{path}: the mass matrix is not positive definite at q = "
                f"({', '.join(f'{v:.3g}' for v in q)}) (eigenvalue {ev[0]:.3g}, largest "
                f"{ev[-1]:.3g}): {why}"
            )


__all__ = ["INERTIA_RTOL", "MOVING", "TYPES", "inertia_defect", "read_urdf", "rpy_of"]
