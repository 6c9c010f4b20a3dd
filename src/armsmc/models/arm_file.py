"""TOML arm files → :class:`~armsmc.models.description.ArmDescription`.

An arm file is a TOML file with a top-level ``[[joint]]`` array::

    name = "planar-rigid-2"          # optional, default: the file's stem
    title = "..."                    # optional
    source = "..."                   # optional: where the numbers come from
    gravity = [0.0, 0.0, "-g"]       # optional, default (0, 0, -9.81)

    [parameters]                     # optional: name = nominal value (input order)
    g = 9.81

    [friction]                       # optional
    coulomb_model = "tanh"           # "tanh" (default) or "sign"
    epsilon = 0.01                   # eps of tanh(dq/eps), > 0

    [[joint]]
    name = "shoulder"                # optional, default "joint1", ...
    type = "revolute"                # or "prismatic"
    axis = [0, 0, 1]                 # numbers only, non-zero
    xyz = [0, 0, 0]                  # origin in the previous link's frame
    rpy = [0, 0, 0]                  # R = Rz(yaw) Ry(pitch) Rx(roll)
    viscous = 0.1                    # >= 0
    coulomb = 0.2                    # >= 0
    armature = 0.01                  # >= 0, added to B's diagonal
    torque_limit = 50.0              # > 0, optional, numbers only
    velocity_limit = 3.0             # > 0, optional, numbers only

    [joint.link]
    name = "upper_arm"               # optional, default "link1", ...
    mass = 1.0
    com = [0.5, 0, 0]
    inertia = [[0.01, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]   # about the com, link frame
    # or inertia = { ixx = 0.01, iyy = 0.1, izz = 0.1 }  (ixy, ixz, iyz, missing = 0)

Every number of the mechanics (not ``axis``, not the limits) may be a parameter name
defined under ``[parameters]`` or its negation ``"-name"``. Every key is checked: an
unknown key, a wrong type or length, an undefined or unused parameter, a negative
friction, a non-positive limit, an inertia that is not a real body's, a mass matrix that is
singular at ``q = 0`` (a joint that moves no mass) — each is one line naming the file and
the element (:class:`~armsmc.errors.ConfigError` for the file's form,
:class:`~armsmc.errors.ParameterError` for values).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError, closest, shorten
from .chain import Link
from .description import (
    COULOMB_MODELS,
    DEFAULT_EPS,
    PARAM_NAME,
    ArmDescription,
    JointSpec,
    LinkSpec,
    Num,
)

#: An arm's name: it names files (``symbolic/<name>.json``), so letters, digits, ``_.+-``.
ARM_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
#: Joint and link names: printable, no white space.
ELEMENT_NAME = re.compile(r"[^\s\x00-\x1f\x7f]{1,100}")

TOP_KEYS = ("name", "title", "source", "gravity", "parameters", "friction", "joint")
FRICTION_KEYS = ("coulomb_model", "epsilon")
JOINT_KEYS = ("name", "type", "axis", "xyz", "rpy", "viscous", "coulomb", "armature",
              "torque_limit", "velocity_limit", "link")  # fmt: skip
LINK_KEYS = ("name", "mass", "com", "inertia")
INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
JOINT_TYPES = ("revolute", "prismatic")
#: Relative size below which the smallest eigenvalue of ``B`` counts as zero.
SINGULAR_RTOL = 1e-12


def safe_arm_name(where: str, name: object) -> str:
    """``name`` if it is a valid arm name (it names files), else one line naming ``where``."""
    if not isinstance(name, str) or not ARM_NAME.fullmatch(name):
        raise ConfigError(
            f"{where} must be 1 to 64 letters, digits, '_', '.', '+' or '-' (starting with a "
            f"letter or digit); got {shorten(name)}"
        )
    return name


def check_mass_matrix(
    desc: ArmDescription, where: str, massless: Mapping[str, tuple[str, bool]] | None = None
) -> None:
    """Refuse an arm whose numeric ``B`` at ``q = 0`` (nominal parameters) is singular,
    naming the last joint ``k`` whose block ``B[k:, k:]`` is: it moves no mass or inertia
    that the joints after it do not. ``massless`` maps a joint to (its link, whether that
    link's body holds no inertial at all), for the hint."""
    B_f = desc.casadi_functions()[0]
    par = [desc.parameters[k] for k in desc.param_names]
    B = B_f(np.zeros(2 * desc.n), par).full()
    if not np.all(np.isfinite(B)):
        bad = sorted(
            {desc.joints[i].name for i, _ in zip(*np.nonzero(~np.isfinite(B)), strict=True)}
        )
        raise ParameterError(
            f"{where}: the mass matrix at q = 0 is not finite (it overflows at joint "
            f"{', '.join(repr(b) for b in bad)}): a mass, inertia or length too large to compute "
            "with; give values in SI units (kg, m, kg m²)"
        )
    scale = float(np.abs(B).max())
    for k in reversed(range(desc.n)):
        sub = B[k:, k:]
        ev = np.linalg.eigvalsh(0.5 * (sub + sub.T))
        if not ev[0] > SINGULAR_RTOL * scale:
            j = desc.joints[k]
            hint = ""
            if massless and massless.get(j.name, ("", False))[1]:
                hint = f"; link {massless[j.name][0]!r} has no <inertial> and nothing rides on it"
            raise ParameterError(
                f"{where}: joint {j.name!r}: the mass matrix is singular at q = 0 (the joint "
                f"moves no mass or inertia{hint})"
            )


class _Reader:
    def __init__(self, path: str, params: dict[str, float]) -> None:
        self.path = path
        self.params = params
        self.used: set[str] = set()

    def fail(self, where: str, msg: str, cls: type = ConfigError) -> None:
        raise cls(f"{self.path}: {where}{': ' if where else ''}{msg}")

    def keys(self, where: str, table: Mapping, allowed: tuple, prefix: str = "") -> None:
        for k in table:
            if k not in allowed:
                hint = closest(prefix + k, [prefix + a for a in allowed])
                self.fail(where, f"unknown key {prefix + k!r}{hint}")

    def number(self, where: str, key: str, x: object) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            self.fail(where, f"{key} must be a finite number; got {shorten(x)}")
        return float(x)

    def num(self, where: str, key: str, x: object, *, nonneg: bool = False) -> Num:
        """A :data:`Num`: a finite number, or a defined parameter name / ``-name``."""
        if isinstance(x, str):
            name = x[1:] if x.startswith("-") else x
            if not PARAM_NAME.fullmatch(name):
                self.fail(
                    where,
                    f"{key} must be a number or a parameter name (or -name); got {shorten(x)}",
                )
            if name not in self.params:
                self.fail(
                    where,
                    f"{key}: parameter {name!r} is used but not defined under [parameters]"
                    f"{closest(name, self.params)}",
                    ParameterError,
                )
            self.used.add(name)
            if nonneg and (self.params[name] if x == name else -self.params[name]) < 0:
                self.fail(
                    where, f"{key} must be >= 0; {x} is {_resolve(x, self.params)}", ParameterError
                )
            return x
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            self.fail(
                where, f"{key} must be a number or a parameter name (or -name); got {shorten(x)}"
            )
        if not math.isfinite(x):
            self.fail(where, f"{key} must be finite; got {x}", ParameterError)
        if nonneg and x < 0:
            self.fail(where, f"{key} must be >= 0; got {x}", ParameterError)
        return float(x)

    def vec3(self, where: str, key: str, v: object, *, numbers: bool = False) -> tuple:
        what = "numbers" if numbers else "numbers or parameter names"
        if not isinstance(v, list) or len(v) != 3:
            got = f"{len(v)} entries" if isinstance(v, list) else shorten(v)
            self.fail(where, f"{key} must be a list of 3 {what}; got {got}")
        if numbers:
            return tuple(self.number(where, f"{key}[{i}]", x) for i, x in enumerate(v))
        return tuple(self.num(where, f"{key}[{i}]", x) for i, x in enumerate(v))

    def inertia(self, where: str, v: object) -> tuple:
        key = "link.inertia"
        if isinstance(v, dict):
            self.keys(where, v, INERTIA_KEYS, prefix="link.inertia.")
            k = {a: self.num(where, f"{key}.{a}", v.get(a, 0.0)) for a in INERTIA_KEYS}
            return ((k["ixx"], k["ixy"], k["ixz"]), (k["ixy"], k["iyy"], k["iyz"]),
                    (k["ixz"], k["iyz"], k["izz"]))  # fmt: skip
        if (not isinstance(v, list) or len(v) != 3
                or any(not isinstance(r, list) or len(r) != 3 for r in v)):  # fmt: skip
            got = f"{len(v)} rows" if isinstance(v, list) else shorten(v)
            if isinstance(v, list) and len(v) == 3:
                got = "rows of " + ", ".join(
                    str(len(r)) if isinstance(r, list) else shorten(r) for r in v
                )
            self.fail(
                where,
                f"{key} must be 3x3 (3 rows of 3 numbers or parameter names) or a table "
                f"{{ixx, iyy, izz, ixy, ixz, iyz}}; got {got}",
            )
        rows = tuple(
            tuple(self.num(where, f"{key}[{i}][{j}]", x) for j, x in enumerate(r))
            for i, r in enumerate(v)
        )
        for i in range(3):
            for j in range(i + 1, 3):
                a, b = rows[i][j], rows[j][i]
                same = (a == b if isinstance(a, str) or isinstance(b, str)
                        else abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b)))  # fmt: skip
                if not same:
                    self.fail(
                        where,
                        f"{key} must be symmetric; [{i}][{j}] = {a!r} but [{j}][{i}] = {b!r}",
                        ParameterError,
                    )
        return rows

    def string(self, where: str, key: str, x: object, pattern: re.Pattern | None = None) -> str:
        if not isinstance(x, str) or (pattern is not None and not pattern.fullmatch(x)):
            need = "a string" if pattern is None else "a name (no white space, 1-100 characters)"
            self.fail(where, f"{key} must be {need}; got {shorten(x)}")
        return x

    def limit(self, where: str, key: str, x: object) -> float | None:
        if x is None:
            return None
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            self.fail(
                where, f"{key} must be a number (leave it out for no limit); got {shorten(x)}"
            )
        if not (math.isfinite(x) and x > 0):
            self.fail(
                where,
                f"{key} must be a finite number > 0 (leave it out for no limit); got {x}",
                ParameterError,
            )
        return float(x)


def _resolve(x: Num, values: Mapping[str, float]) -> float:
    if isinstance(x, str):
        return -values[x[1:]] if x.startswith("-") else values[x]
    return float(x)


def _load(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not valid TOML: not UTF-8 text") from None


def _parameters(path: str, doc: dict) -> dict[str, float]:
    params_raw = doc.get("parameters", {})
    if not isinstance(params_raw, dict):
        raise ConfigError(f"{path}: [parameters] must be a table of name = number")
    params: dict[str, float] = {}
    for k, v in params_raw.items():
        if not PARAM_NAME.fullmatch(k):
            raise ConfigError(
                f"{path}: [parameters]: {shorten(k)} is not a parameter name (letters, digits, "
                "'_', not starting with a digit)"
            )
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(
                f"{path}: [parameters]: {k} must be a finite number; got {shorten(v)}"
            )
        params[k] = float(v)
    return params


def _friction(r: _Reader, doc: dict) -> tuple[str, float]:
    fr = doc.get("friction", {})
    if not isinstance(fr, dict):
        r.fail("", "[friction] must be a table")
    r.keys("[friction]", fr, FRICTION_KEYS)
    model = fr.get("coulomb_model", "tanh")
    if model not in COULOMB_MODELS:
        r.fail(
            "[friction]",
            f"coulomb_model must be one of {', '.join(COULOMB_MODELS)}; got {shorten(model)}"
            + (closest(model, COULOMB_MODELS) if isinstance(model, str) else ""),
        )
    eps = r.number("[friction]", "epsilon", fr.get("epsilon", DEFAULT_EPS))
    if not eps > 0:
        r.fail("[friction]", f"epsilon must be > 0; got {eps}", ParameterError)
    return model, eps


def _link(r: _Reader, w: str, i: int, t: dict, link_names: dict, jname: str) -> LinkSpec:
    path, params = r.path, r.params
    lt = t.get("link", {})
    if not isinstance(lt, dict):
        r.fail(w, f"link must be a table [joint.link]; got {shorten(lt)}")
    r.keys(w, lt, LINK_KEYS, prefix="link.")
    lname = lt.get("name", f"link{i}")
    if not isinstance(lname, str) or not ELEMENT_NAME.fullmatch(lname):
        r.fail(w, f"link.name must be a name (no white space, 1-100 characters); "
                  f"got {shorten(lname)}")  # fmt: skip
    if lname in link_names:
        r.fail(w, f"link.name {lname!r} is already the link of joint {link_names[lname]!r}")
    link_names[lname] = jname
    mass = r.num(w, "link.mass", lt.get("mass", 0.0), nonneg=True)
    com = r.vec3(w, "link.com", lt.get("com", [0.0, 0.0, 0.0]))
    inertia = r.inertia(w, lt.get("inertia", [[0.0] * 3] * 3))
    try:  # a real body's inertia, at the nominal values (named like the file)
        Link(
            _resolve(mass, params),
            tuple(_resolve(c, params) for c in com),
            tuple(tuple(_resolve(c, params) for c in row) for row in inertia),
            name=f"{path}: {w}: link {lname!r}",
        )
    except ParameterError as e:
        raise ParameterError(str(e)) from None
    return LinkSpec(name=lname, mass=mass, com=com, inertia=inertia)


def _joint(r: _Reader, i: int, t: dict, specs: list, link_names: dict) -> JointSpec:
    jname = t.get("name", f"joint{i}")
    if not isinstance(jname, str) or not ELEMENT_NAME.fullmatch(jname):
        r.fail(f"[[joint]] {i}", f"name must be a name (no white space, 1-100 characters); "
                                 f"got {shorten(jname)}")  # fmt: skip
    w = f"joint {jname!r}"
    if any(s.name == jname for s in specs):
        r.fail(w, "two joints have this name")
    r.keys(w, t, JOINT_KEYS)
    kind = t.get("type", "revolute")
    if kind not in JOINT_TYPES:
        r.fail(
            w,
            f"type must be revolute or prismatic; got {shorten(kind)}"
            + (closest(kind, JOINT_TYPES) if isinstance(kind, str) else ""),
        )
    axis = r.vec3(w, "axis", t.get("axis", [0.0, 0.0, 1.0]), numbers=True)
    if math.sqrt(sum(a * a for a in axis)) < 1e-12:
        r.fail(w, f"axis must be non-zero; got {list(axis)}", ParameterError)
    xyz = r.vec3(w, "xyz", t.get("xyz", [0.0, 0.0, 0.0]))
    rpy = r.vec3(w, "rpy", t.get("rpy", [0.0, 0.0, 0.0]))
    fv, fc, arm = (r.num(w, k, t.get(k, 0.0), nonneg=True)
                   for k in ("viscous", "coulomb", "armature"))  # fmt: skip
    tl = r.limit(w, "torque_limit", t.get("torque_limit"))
    vl = r.limit(w, "velocity_limit", t.get("velocity_limit"))
    link = _link(r, w, i, t, link_names, jname)
    return JointSpec(
        name=jname, link=link, kind=kind, axis=axis, xyz=xyz, rpy=rpy, viscous=fv, coulomb=fc,
        armature=arm, torque_limit=tl, velocity_limit=vl,
    )  # fmt: skip


def read_arm_toml(path: str | os.PathLike) -> ArmDescription:
    """The :class:`ArmDescription` of a TOML arm file (see the module's format)."""
    path = os.fspath(path)
    doc = _load(path)
    raw = doc.get("joint")
    if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
        raise ConfigError(f"{path}: an arm file needs at least one [[joint]] table")
    params = _parameters(path, doc)
    r = _Reader(path, params)
    r.keys("", doc, TOP_KEYS)
    name = safe_arm_name(f"{path}: name", doc.get("name", Path(path).stem))
    title = r.string("", "title", doc.get("title", ""))
    source = r.string("", "source", doc.get("source", ""))
    gravity = r.vec3("", "gravity", doc.get("gravity", [0.0, 0.0, -9.81]))
    model, eps = _friction(r, doc)
    specs: list[JointSpec] = []
    link_names: dict[str, str] = {}
    for i, t in enumerate(raw, start=1):
        specs.append(_joint(r, i, t, specs, link_names))
    unused = [k for k in params if k not in r.used]
    if unused:
        r.fail("[parameters]", f"{unused[0]} is defined but not used", ParameterError)
    try:
        desc = ArmDescription(
            name=name, joints=tuple(specs), gravity=gravity, parameters=params,
            coulomb_model=model, coulomb_eps=eps, title=title, source=source, path=path,
        )  # fmt: skip
    except ParameterError as e:
        msg = re.sub(rf"^arm {re.escape(name)}: ", "", str(e))
        raise ParameterError(f"{path}: {msg}") from None
    check_mass_matrix(desc, path)
    return desc


__all__ = ["ARM_NAME", "check_mass_matrix", "read_arm_toml", "safe_arm_name"]
