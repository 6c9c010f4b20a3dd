"""Arms by name: the :class:`Arm` object and :func:`load_arm`.

An :class:`Arm` is a model (:mod:`armsmc.models.planar`) together with parameter values.
It evaluates ``B(q)``, ``C(q, q̇)``, ``C(q, q̇) q̇ + G(q)`` and ``G(q)`` with NumPy at those
values, and hands out the CasADi functions behind them, which take the state
``x = (q1 … qn, dq1 … dqn)`` and the parameter vector in :attr:`Arm.param_names` order.

Names: ``paper`` (the paper's arm, which is ``planar-2``) and ``planar-N`` for N = 1 … 6
(the SymPy derivation of :mod:`armsmc.models.planar`); the shipped arms of
:data:`SHIPPED` (``ur5``, ``panda``, ``planar-rigid-2``); and arm files, ``*.toml``
(:mod:`armsmc.models.arm_file`) or ``*.urdf`` (:mod:`armsmc.models.urdf`). Shipped arms and
files are :class:`~armsmc.models.description.ArmDescription` objects, whose dynamics come
from recursive Newton–Euler and composite rigid bodies (:mod:`armsmc.models.chain`).

An arm is known everywhere by one string, its *key* (:func:`arm_key`): the name, or the
file's path with ``?tip=LINK`` (and ``&base=LINK``) when a URDF chain was chosen.
:func:`describe` turns a key back into its description (cached; re-read when the file
changes), so settings that carry only the key (:class:`armsmc.params.ArmParams`) work in
any process on the machine.
"""

from __future__ import annotations

import hashlib
import os
import re
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..errors import ParameterError, closest, shorten
from .description import ArmDescription, attach_payload
from .payload import Payload
from .planar import N_MAX, PlanarModel, derive_planar, param_names, state_names
from .planar_arm import DEFAULT_G, DEFAULT_LENGTH, DEFAULT_MASS, PlanarArm

#: Every arm name :func:`load_arm` accepts.
ARM_NAMES = ("paper", *(f"planar-{k}" for k in range(1, N_MAX + 1)))


_PLANAR = re.compile(r"planar-([1-9][0-9]*)")


def default_parameters(n: int) -> dict[str, float]:
    """``Mi = 1 kg``, ``Li = 1 m`` for every link and ``g = 9.81 m/s²`` (the paper's arm's
    defaults, which the paper does not give either, extended link by link)."""
    out = {}
    for name in param_names(n):
        out[name] = (
            DEFAULT_G if name == "g" else (DEFAULT_MASS if name[0] == "M" else DEFAULT_LENGTH)
        )
    return out


#: Arms shipped with the package (files in ``armsmc/arms/``), by name.
SHIPPED = {"ur5": "ur5.urdf", "panda": "panda.urdf", "planar-rigid-2": "planar-rigid-2.toml"}

#: What :func:`load_arm` accepts, for messages.
ALLOWED = "paper, planar-1 … planar-6, " + ", ".join(SHIPPED) + ", or an arm file (.toml, .urdf)"

_FILE_SUFFIXES = (".toml", ".urdf")


def _joint_count(name: object) -> int | None:
    """The joint count of an arm name of :data:`ARM_NAMES`, else ``None``."""
    if name == "paper":
        return 2
    match = _PLANAR.fullmatch(name) if isinstance(name, str) else None
    if match is None or not 1 <= int(match.group(1)) <= N_MAX:
        return None
    return int(match.group(1))


def arm_key(
    name_or_path: str | os.PathLike, tip: str | None = None, base: str | None = None,
    payload: Payload | None = None,
) -> str:  # fmt: skip
    """The one string that names an arm: a name as is; a file's path (as given, normalised)
    with ``?tip=LINK&base=LINK`` for the chosen URDF chain; and ``payload=…`` (its numbers,
    :meth:`~armsmc.models.payload.Payload.text`) for a described arm with a payload at its
    tip (:mod:`armsmc.models.payload`: another arm, with the parameter ``m_payload``).

    >>> arm_key("ur5")
    'ur5'
    >>> arm_key("robots/./arm.urdf", tip="tool0")
    'robots/arm.urdf?tip=tool0'
    >>> arm_key("ur5", payload=Payload(0.5, (0, 0, 0.05)))
    'ur5?payload=0.5,0.0,0.0,0.05,0.0,0.0,0.0,0.0,0.0,0.0'
    """
    if payload is not None:
        key = arm_key(name_or_path, tip, base)
        if _joint_count(key) is not None:
            raise ParameterError(
                f"a payload needs a described arm (a shipped arm, a URDF or an arm TOML file); "
                f"the point-mass arm {key} takes it as a larger tip mass M{_joint_count(key)}"
            )
        if "payload=" in key:
            raise ParameterError(f"arm {shorten(key)} has a payload already")
        return f"{key}{'&' if '?' in key else '?'}payload={payload.text()}"
    if isinstance(name_or_path, os.PathLike):
        name_or_path = os.fspath(name_or_path)
    if not isinstance(name_or_path, str) or not name_or_path:
        raise ParameterError(f"arm must be a name ({ALLOWED}); got {shorten(name_or_path)}")
    for what, v in (("tip", tip), ("base", base)):
        if v is not None and (not isinstance(v, str) or not v or any(c in v for c in "?&=")):
            raise ParameterError(f"{what} must be a link name; got {shorten(v)}")
    key = name_or_path
    if "?" not in key and key.lower().endswith(_FILE_SUFFIXES):
        key = os.path.normpath(key)
    opts = [f"{k}={v}" for k, v in (("tip", tip), ("base", base)) if v is not None]
    if opts:
        if (
            _joint_count(key) is not None
            or (key in SHIPPED and not SHIPPED[key].endswith(".urdf"))
            or key.lower().endswith(".toml")
        ):
            raise ParameterError(
                f"tip and base apply to URDF arms only; got {', '.join(opts)} for arm {key}"
            )
        key = f"{key}?{'&'.join(opts)}"
    return key


def _split_key(key: str) -> tuple[str, dict[str, str]]:
    path, _, query = key.partition("?")
    opts = {}
    for part in query.split("&") if query else ():
        k, _, v = part.partition("=")
        if k not in ("tip", "base", "payload") or not v or k in opts:
            raise ParameterError(f"arm {shorten(key)}: bad chain option {shorten(part)}")
        opts[k] = v
    return path, opts


_DESCRIPTIONS: dict[str, tuple[object, str | None, ArmDescription]] = {}


def _read(path: str, opts: dict[str, str], shipped: bool) -> ArmDescription:
    if path.lower().endswith(".urdf"):
        from .urdf import read_urdf

        return read_urdf(path, tip=opts.get("tip"), base=opts.get("base"))
    from .arm_file import read_arm_toml

    return read_arm_toml(path)


def describe(key: str) -> ArmDescription | PlanarArm:
    """The description of the arm ``key`` (:func:`arm_key`): a
    :class:`~armsmc.models.planar_arm.PlanarArm` for ``paper`` and ``planar-N``, an
    :class:`~armsmc.models.description.ArmDescription` for a shipped arm or a file (one
    interface: neither needs asking which it is). Files are read once per process and again
    when they change (modification time, size or inode; and the content, within 2 s of a
    modification).

    Raises
    ------
    ParameterError
        An unknown name, a missing or unreadable file, or a bad file (one line naming the
        element).
    """
    if not isinstance(key, str):
        raise ParameterError(f"arm must be a name ({ALLOWED}); got {shorten(key)}")
    n = _joint_count(key)
    if n is not None:
        return PlanarArm(key, n)
    path, opts = _split_key(key)
    shipped = path in SHIPPED
    if shipped:
        from importlib.resources import as_file, files

        with as_file(files("armsmc") / "arms" / SHIPPED[path]) as f:
            file = os.fspath(f)
    elif path.lower().endswith(_FILE_SUFFIXES):
        file = path
    else:
        raise ParameterError(
            f"unknown arm {shorten(key)}; allowed: {ALLOWED}"
            f"{closest(key, ARM_NAMES + tuple(SHIPPED))}"
        )
    try:
        st = os.stat(file)
    except OSError as exc:
        raise ParameterError(f"cannot read arm file {path}: {exc.strerror or exc}") from None
    stamp = (st.st_mtime_ns, st.st_size, st.st_ino)
    hit = _DESCRIPTIONS.get(key)
    # A file changed within the timestamp's resolution can keep its stamp (git's "racy
    # clean" case): within 2 s of its modification the content is compared too.
    racy = time.time_ns() - st.st_mtime_ns < 2_000_000_000
    if hit is not None and hit[0] == stamp and not racy:
        return hit[2]
    digest = None
    if not shipped:
        try:
            with open(file, "rb") as fh:
                digest = hashlib.sha256(fh.read()).hexdigest()
        except OSError as exc:
            raise ParameterError(f"cannot read arm file {path}: {exc.strerror or exc}") from None
        if hit is not None and hit[1] == digest:
            _DESCRIPTIONS[key] = (stamp, digest, hit[2])
            return hit[2]
    desc = _read(file, opts, shipped)
    if shipped:
        cited = f"armsmc/arms/{SHIPPED[path]} (its sources are cited in the file)"
        desc = replace(desc, name=path, path=None,
                       source=cited if desc.source in ("", file) else desc.source)  # fmt: skip
    if "payload" in opts:
        desc = attach_payload(desc, Payload.from_text(opts["payload"]))
    _DESCRIPTIONS[key] = (stamp, digest, desc)
    return desc


def arm_size(key: str) -> int:
    """Number of joints of the arm ``key``."""
    return describe(key).n


def param_names_of(key: str) -> tuple[str, ...]:
    """Parameter names of the arm ``key``, in the order of the compiled input."""
    return describe(key).param_names


def default_values(key: str) -> dict[str, float]:
    """Nominal parameter values of the arm ``key``."""
    return dict(describe(key).parameters)


def check_values(key: str, values: dict[str, object]) -> dict[str, float]:
    """Validate a full set of parameter values of the arm ``key`` (in its order)."""
    return describe(key).check_values(values)


def torque_limits(key: str) -> tuple[float, ...]:
    """The arm's own torque limits per joint (``inf``: none; the planar arms have none)."""
    return describe(key).torque_limits


def has_friction(key: str) -> bool:
    return describe(key).has_friction


def c_tag(key: str) -> str:
    """A C-identifier-safe tag of the arm (empty for the paper's arm): ``planar3``, or the
    arm's name and the first 10 hex digits of its description's digest."""
    return describe(key).c_tag


def _arm_functions(key: str) -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
    d = describe(key)
    return (*d.casadi_functions(), d.coriolis_function())


@dataclass(frozen=True)
class Arm:
    """An arm model at given parameter values (immutable; see :meth:`with_parameters`).

    Attributes
    ----------
    name : str
        The arm's key (:func:`arm_key`): ``"paper"``, ``"planar-N"``, a shipped arm's name
        or a file's path (with ``?tip=…`` for a URDF chain).
    n : int
        Number of joints.
    values : tuple of float
        Parameter values in :attr:`param_names` order (use :attr:`parameters`).
    """

    name: str
    n: int
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        try:
            size = arm_size(self.name)
        except ParameterError:
            size = None
        if size != self.n:
            raise ParameterError(f"not an arm name with {self.n} joints: {shorten(self.name)}")
        names = param_names_of(self.name)
        if not isinstance(self.values, tuple) or len(self.values) != len(names):
            raise ParameterError(
                f"arm {self.name} takes {len(names)} parameter values ({', '.join(names)}); "
                f"got {shorten(self.values)}"
            )
        vals = check_values(self.name, dict(zip(names, self.values, strict=True)))
        object.__setattr__(self, "values", tuple(vals.values()))

    @property
    def description(self) -> ArmDescription | PlanarArm:
        """The arm's description (:func:`describe`: a
        :class:`~armsmc.models.planar_arm.PlanarArm` for ``paper`` and ``planar-N``)."""
        return describe(self.name)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``("q1", …, "qn")`` for the planar arms; the file's joint names otherwise."""
        d = self.description
        return d.joint_names

    @property
    def state_names(self) -> tuple[str, ...]:
        """``("q1", …, "qn", "dq1", …, "dqn")``: the order of the CasADi ``x``."""
        return state_names(self.n)

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("M1", …, "Mn", "L1", …, "Ln", "g")`` for the planar arms, the file's
        parameters otherwise: the order of the CasADi ``par``."""
        return param_names_of(self.name)

    @property
    def parameters(self) -> dict[str, float]:
        """Parameter name → value (a fresh dict)."""
        return dict(zip(self.param_names, self.values, strict=True))

    @property
    def torque_limits(self) -> tuple[float, ...]:
        """Per joint (``inf``: none)."""
        return torque_limits(self.name)

    @property
    def velocity_limits(self) -> tuple[float, ...]:
        d = self.description
        return d.velocity_limits

    def param_vector(self) -> np.ndarray:
        """The parameter values as a float array in :attr:`param_names` order."""
        return np.array(self.values, dtype=float)

    def model(self) -> PlanarModel:
        """The SymPy equations of motion (:func:`armsmc.models.planar.derive_planar`) of a
        planar arm; for a described arm see :mod:`armsmc.models.rigid`."""
        if not self.description.closed_form:
            raise ParameterError(f"arm {self.name}: model() is for the planar arms")
        return derive_planar(self.n)

    def with_parameters(self, **changes: float) -> Arm:
        """A copy with some parameters changed.

        Raises
        ------
        ParameterError
            An unknown name (with the closest known one), a non-finite or non-real value,
            or a value the arm cannot have (a mass or length ``<= 0``, ``g < 0``, an
            inertia that is not physical, …).
        """
        vals = self.parameters
        for key, value in changes.items():
            if key not in vals:
                raise ParameterError(
                    f"arm {self.name} has no parameter {shorten(key)}; its parameters are "
                    f"{', '.join(self.param_names)}{closest(key, self.param_names)}"
                )
            vals[key] = value
        return Arm(self.name, self.n, tuple(vals[k] for k in self.param_names))

    def casadi_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """CasADi ``(B, Cq, G)``, each ``f(x, par)`` with ``x = (q, q̇)`` of length 2n and
        ``par`` in :attr:`param_names` order; ``Cq`` is ``C(q, q̇) q̇``. For the paper's arm
        these are the graphs of the paper module's derivation (the tests compare them); for
        a described arm, RNEA and CRBA (with the armature in ``B``)."""
        return _arm_functions(self.name)[:3]

    def coriolis_function(self) -> ca.Function:
        """CasADi ``C(x, par)``: the n×n Christoffel matrix."""
        return _arm_functions(self.name)[3]

    def friction_function(self) -> ca.Function | None:
        """CasADi ``F(x, par)``, the plant's friction torques; ``None`` without friction."""
        d = self.description
        return d.friction_function() if d.has_friction else None

    # ------------------------------------------------------------------ NumPy evaluations

    def _vec(self, what: str, value: object) -> np.ndarray:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"arm {self.name}: {what} must be {self.n} real numbers; got {shorten(value)}"
            ) from None
        if a.shape != (self.n,) and not (self.n == 1 and a.shape == ()):
            raise ParameterError(
                f"arm {self.name}: {what} must have {self.n} entries "
                f"({', '.join(self.joint_names)}); got shape {a.shape}"
            )
        a = a.reshape(self.n)
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"arm {self.name}: {what} must be finite; got {a.tolist()}")
        return a

    def _eval(self, f: ca.Function, q: object, dq: object | None) -> np.ndarray:
        qv = self._vec("q", q)
        dqv = np.zeros(self.n) if dq is None else self._vec("dq", dq)
        return np.array(f(np.concatenate([qv, dqv]), self.param_vector()), dtype=float)

    def mass_matrix(self, q: object) -> np.ndarray:
        """``B(q)``, an n×n array (with the armature on the diagonal)."""
        return self._eval(_arm_functions(self.name)[0], q, None)

    def coriolis(self, q: object, dq: object) -> np.ndarray:
        """``C(q, q̇)``, the n×n Christoffel matrix."""
        return self._eval(_arm_functions(self.name)[3], q, dq)

    def gravity(self, q: object) -> np.ndarray:
        """``G(q)``, length n."""
        return self._eval(_arm_functions(self.name)[2], q, None)[:, 0]

    def bias(self, q: object, dq: object) -> np.ndarray:
        """``C(q, q̇) q̇ + G(q)`` (no friction), length n."""
        fB, fCq, fG, _ = _arm_functions(self.name)
        return self._eval(fCq, q, dq)[:, 0] + self._eval(fG, q, None)[:, 0]

    def friction(self, dq: object) -> np.ndarray:
        """Joint friction torques ``f_v q̇ + f_c w(q̇)`` (zero for the point-mass planar
        arms), length n."""
        dqv = self._vec("dq", dq)
        f = self.friction_function()
        if f is None:
            return np.zeros_like(dqv)
        x = np.concatenate([np.zeros(self.n), dqv])
        return np.array(f(x, self.param_vector()), dtype=float)[:, 0]


def load_arm(
    name_or_path: str | os.PathLike, tip: str | None = None, base: str | None = None
) -> Arm:
    """An arm by name or file, at its nominal parameters.

    Names: ``"paper"`` (the paper's 2-link arm), ``"planar-N"``, N = 1 … 6 (defaults
    ``Mi = 1 kg``, ``Li = 1 m``, ``g = 9.81 m/s²`` — the paper gives no values; these are the
    paper arm's assumed ones extended link by link, so that ``planar-2`` and ``paper`` are
    the same arm), the shipped arms of :data:`SHIPPED`; files: an arm TOML file or a URDF
    file. Change parameters with :meth:`Arm.with_parameters`.

    Parameters
    ----------
    name_or_path : str or path
        An arm name or a ``.toml``/``.urdf`` file.
    tip, base : str, optional
        URDF only: the chain's last link (needed when the tree has several leaves) and its
        first (default: the root link).

    Raises
    ------
    ParameterError
        An unknown name (one line listing the allowed names), a bad file (one line naming
        the element), or ``tip``/``base`` given for an arm that is not URDF.

    Examples
    --------
    >>> arm = load_arm("planar-3")
    >>> arm.n, arm.joint_names
    (3, ('q1', 'q2', 'q3'))
    """
    key = arm_key(name_or_path, tip, base)
    n = arm_size(key)
    return Arm(key, n, tuple(default_values(key).values()))


__all__ = [
    "ALLOWED", "ARM_NAMES", "Arm", "SHIPPED", "arm_key", "arm_size", "default_parameters",
    "describe", "load_arm",
]  # fmt: skip
