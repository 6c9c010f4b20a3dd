"""Settings as frozen, validated dataclasses.

Each dataclass checks its fields in ``__post_init__`` and raises
:class:`armsmc.errors.ParameterError` naming the field, what is allowed and what was given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import limits as _limits
from .errors import ParameterError, shorten


def _real(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a float, or raise naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{owner}.{name} must be a real number; got {shorten(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{owner}.{name} must be finite; got {shorten(value)}")
    return value


def positive(owner: str, name: str, value: object) -> float:
    """Validate a finite, strictly positive real number."""
    v = _real(owner, name, value)
    if v <= 0.0:
        raise ParameterError(f"{owner}.{name} must be > 0; got {shorten(value)}")
    return v


def nonnegative(owner: str, name: str, value: object) -> float:
    """Validate a finite real number >= 0."""
    v = _real(owner, name, value)
    if v < 0.0:
        raise ParameterError(f"{owner}.{name} must be >= 0; got {shorten(value)}")
    return v


def finite(owner: str, name: str, value: object) -> float:
    """Validate a finite real number."""
    return _real(owner, name, value)


#: Most joints of a ``planar-N`` arm.
PLANAR_MAX = 6

#: Arm models known by name: the paper's arm and the planar point-mass family.
ARM_MODELS = ("paper", *(f"planar-{n}" for n in range(1, PLANAR_MAX + 1)))


def arm_joints(model: object) -> int:
    """Number of joints of the arm model ``model`` (``paper``: 2, ``planar-N``: N; a shipped
    arm or an arm file: its joint count, :func:`armsmc.models.arm.describe`).

    >>> arm_joints("planar-3")
    3
    """
    from .errors import closest

    if isinstance(model, str) and model in ARM_MODELS:
        return 2 if model == "paper" else int(model.split("-")[1])
    from .models.arm import ALLOWED, SHIPPED, arm_size

    if isinstance(model, str) and (model.split("?")[0] in SHIPPED or "." in model):
        return arm_size(model)
    hint = closest(model, ARM_MODELS + tuple(SHIPPED)) if isinstance(model, str) else ""
    raise ParameterError(f"arm model {shorten(model)} is not known{hint}; allowed: {ALLOWED}")


def arm_param_names(model: str) -> tuple[str, ...]:
    """Parameter names of ``model`` in the order of the compiled input: for the planar
    arms ``M1 … Mn, L1 … Ln, g`` (tip masses, link lengths, gravity); for a described arm
    its ``[parameters]`` (a URDF arm: ``m1 … mn, g``).

    >>> arm_param_names("paper")
    ('M1', 'M2', 'L1', 'L2', 'g')
    """
    n = arm_joints(model)
    if model not in ARM_MODELS:
        from .models.arm import param_names_of

        return param_names_of(model)
    return (*(f"M{i}" for i in range(1, n + 1)), *(f"L{i}" for i in range(1, n + 1)), "g")


def arm_torque_limits(model: str) -> tuple[float, ...]:
    """The arm's own per-joint torque limits (``inf``: none; the planar arms have none)."""
    if model in ARM_MODELS:
        return (math.inf,) * arm_joints(model)
    from .models.arm import torque_limits

    return torque_limits(model)


def arm_has_friction(model: str) -> bool:
    """Whether the arm's plant has joint friction (never for the planar arms)."""
    if model in ARM_MODELS:
        return False
    from .models.arm import has_friction

    return has_friction(model)


#: Defaults of every arm parameter (the paper gives none: our assumption, in every report).
ARM_DEFAULTS = {"M": 1.0, "L": 1.0, "g": 9.81}


class _Named:
    """An immutable set of named numbers read as attributes (``arm.M2``, ``gains.kp1``),
    with one label (:attr:`_KIND`: the arm's model, the gains' controller); equal when the
    label and every value are."""

    __slots__ = ()
    _KIND = ""

    def _missing(self, name: str) -> str:  # pragma: no cover - every subclass says it
        return f"no {name!r}"

    def __getattr__(self, name: str) -> float:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(self._missing(name)) from None

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; use replace()")

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        label = self._KIND
        return getattr(self, label) == getattr(other, label) and self._values == other._values

    def __hash__(self) -> int:
        return hash((getattr(self, self._KIND), tuple(self._values.items())))

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self._values.items())
        return f"{type(self).__name__}({getattr(self, self._KIND)!r}, {body})"


def _arm_from(model: str, values: dict) -> ArmParams:
    return ArmParams(model, **values)


class ArmParams(_Named):
    """Physical parameters of an arm.

    ``model`` names the arm (:data:`ARM_MODELS`: ``paper`` is the seed paper's 2-DOF arm,
    ``planar-N`` its N-link point-mass generalisation; or a shipped arm or an arm file's
    key, :func:`armsmc.models.arm.arm_key`). Planar arms: ``M1 … Mn`` (tip masses, kg,
    > 0), ``L1 … Ln`` (link lengths, m, > 0) and ``g`` (m/s², >= 0); the paper gives no
    values, the defaults are our assumption (1 kg, 1 m, 9.81 m/s²) and every report says
    so. A described arm: its file's ``[parameters]`` (URDF: ``m1 … mn, g``), defaults the
    file's values, validated by building the arm (a mass < 0 or an inertia that is not
    physical is refused, naming the link). Immutable; parameters are read as attributes
    (``arm.M2``).

    Examples
    --------
    >>> ArmParams(M1=2.0).as_vector()
    [2.0, 1.0, 1.0, 1.0, 9.81]
    >>> ArmParams("planar-3", L3=0.5).n
    3
    """

    __slots__ = ("model", "_values")

    def __init__(self, model: str = "paper", **values: float) -> None:
        from .errors import closest

        names = arm_param_names(model)
        for k in values:
            if k not in names:
                raise ParameterError(
                    f"arm.{shorten(k)} is not a parameter of the {model} arm"
                    f"{closest(k, names)}; allowed: {', '.join(names)}"
                )
        vals = {}
        if model in ARM_MODELS:
            for nm in names:
                v = values.get(nm, ARM_DEFAULTS[nm[0]])
                vals[nm] = nonnegative("arm", nm, v) if nm == "g" else positive("arm", nm, v)
                kind = "gravity" if nm == "g" else ("mass" if nm[0] == "M" else "length")
                _limits.check_physical(kind, f"arm.{nm}", vals[nm])
        else:
            from .models.arm import check_values, default_values

            vals = check_values(model, {**default_values(model), **values})
            if "g" in vals:  # a gravity magnitude (URDF arms: gravity = (0, 0, -g))
                nonnegative("arm", "g", vals["g"])
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "_values", vals)

    _KIND = "model"

    def _missing(self, name: str) -> str:
        return f"the {self.model} arm has no parameter {name!r}"

    def __reduce__(self):
        return (_arm_from, (self.model, dict(self._values)))

    @property
    def n(self) -> int:
        """Number of joints."""
        return arm_joints(self.model)

    def names(self) -> tuple[str, ...]:
        """Parameter names in the order of :meth:`as_vector`."""
        return tuple(self._values)

    def as_vector(self) -> list[float]:
        """Values in the order ``M1 … Mn, L1 … Ln, g`` (the order of the compiled inputs)."""
        return list(self._values.values())

    def as_dict(self) -> dict[str, float]:
        """The parameters by name."""
        return dict(self._values)

    def replace(self, **changes: float) -> ArmParams:
        """A copy with parameters changed (validated again)."""
        return ArmParams(self.model, **{**self._values, **changes})


# --------------------------------------------------------------------------- gains


def gain_names(n: int) -> tuple[str, ...]:
    """Names of the gain vector of an ``n``-joint arm, in the order of the compiled input:
    ``kp1, kd1, …, kpn, kdn`` (per joint) then ``Ks, gamma, mu`` (shared by the joints).

    >>> gain_names(2)
    ('kp1', 'kd1', 'kp2', 'kd2', 'Ks', 'gamma', 'mu')
    """
    per = [f"{k}{i}" for i in range(1, n + 1) for k in ("kp", "kd")]
    return (*per, "Ks", "gamma", "mu")


def _joints_of_vector(size: int) -> int:
    n, rem = divmod(size - 3, 2)
    if size < 5 or rem:
        raise ParameterError(
            f"a gain vector has 2n + 3 entries for n joints (kp1, kd1, …, kpn, kdn, Ks, gamma, "
            f"mu); got {size}"
        )
    return n


#: The tuning vector of the paper, ``X = [kp1, kd1, kp2, kd2, K_s, γ, μ]``; for n joints
#: :func:`gain_names`. It is also the gain input of every compiled law (PD and computed
#: torque read the per-joint part).
GAIN_NAMES = gain_names(2)

#: Controllers: the sliding family shares one compiled law (SMC and PDSMC are NSMC with
#: γ = 0), PD and the computed-torque/LQR baseline have their own.
CONTROLLERS = ("pd", "smc", "pdsmc", "nsmc", "ctlqr")
SLIDING = ("smc", "pdsmc", "nsmc")
REACHING = ("decoupled", "torque", "paper")
SWITCHING = ("sign", "sat", "tanh")


def gain_keys(controller: str, n: int) -> tuple[str, ...]:
    """The gain names ``controller`` accepts for an ``n``-joint arm (``--gains``,
    ``[gains]``): PD ``kp_i, kd_i``; SMC ``lam_i, Ks``; PDSMC ``kp_i, kd_i, Ks``; NSMC
    :func:`gain_names`; CT/LQR the LQR weights ``qe, qv, r`` (shared by the joints)."""
    per = gain_names(n)[: 2 * n]
    return {
        "pd": per,
        "smc": (*(f"lam{i}" for i in range(1, n + 1)), "Ks"),
        "pdsmc": (*per, "Ks"),
        "nsmc": gain_names(n),
        "ctlqr": ("qe", "qv", "r"),
    }[controller]


#: Names each controller accepts in ``--gains`` / ``[gains]`` on the paper's arm.
GAIN_KEYS = {c: gain_keys(c, 2) for c in CONTROLLERS}

#: Default value of each gain name without its joint index.
_GAIN_DEFAULTS = {"kp": 200.0, "kd": 30.0, "Ks": 10.0, "gamma": 800.0, "mu": 5.0}


def _gains_from(controller: str, values: dict) -> Gains:
    return Gains(controller, n=_joints_of_vector(len(values)), **values)


class Gains(_Named):
    """Gains of one controller, as the vector the compiled laws take.

    The vector is ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu`` (:func:`gain_names`): per-joint
    surface (or PD) gains and the shared reaching gain and NSMC term. For SMC, ``s = ė + λ e``
    is stored as ``kp = λ, kd = 1``; for PDSMC, ``γ = 0, μ = 1``; PD uses ``kp, kd`` as
    ``τ = −kp e − kd ė``; the computed-torque/LQR baseline stores the LQR gains of the error
    double integrator in ``kp, kd``. Gains are read as attributes (``g.kp1``, ``g.Ks``).

    Parameters
    ----------
    controller : str
        One of :data:`CONTROLLERS`.
    *values : float
        The whole vector, positionally (its length gives the joint count).
    n : int, optional
        Joint count; by default from the values given, else 2 (the paper's arm).
    **named : float
        Gains by name; names not given take defaults (kp 200, kd 30, Ks 10, γ 800, μ 5).

    ``kp, kd > 0``; for the sliding family ``Ks > 0``, ``γ >= 0`` and ``μ >= 1`` (for
    μ < 1 the equivalent control is singular at e = 0).
    """

    __slots__ = ("controller", "_values")

    def __init__(self, controller: str = "nsmc", *values: float, n: int | None = None,
                 **named: float) -> None:  # fmt: skip
        from .errors import check_choice, closest

        check_choice("controller", controller, CONTROLLERS)
        if values:
            nv = _joints_of_vector(len(values))
            if n is not None and n != nv:
                raise ParameterError(f"gains: {len(values)} values are not a {n}-joint vector")
            n = nv
        elif n is None:
            idx = [int(k[2:]) for k in named if k[:2] in ("kp", "kd") and k[2:].isdigit()]
            n = max([2, *idx])
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"gains: the joint count must be an integer >= 1; got {n!r}")
        names = gain_names(n)
        vals = dict(zip(names, values, strict=False))
        for k, v in named.items():
            if k not in names:
                raise ParameterError(
                    f"gains.{shorten(k)} is not a gain of an {n}-joint arm{closest(k, names)}; "
                    f"allowed: {', '.join(names)}"
                )
            if k in vals:
                raise ParameterError(f"gains.{k} given twice")
            vals[k] = v
        out = {}
        for k in names:
            v = vals.get(k, _GAIN_DEFAULTS[k.rstrip("0123456789")])
            out[k] = positive("gains", k, v) if k[:2] in ("kp", "kd") else v
        if controller in SLIDING:
            out["Ks"] = positive("gains", "Ks", out["Ks"])
            out["gamma"] = nonnegative("gains", "gamma", out["gamma"])
            mu = finite("gains", "mu", out["mu"])
            if mu < 1.0:
                raise ParameterError(
                    f"gains.mu must be >= 1 (for mu < 1 the equivalent control is singular "
                    f"at e = 0); got {out['mu']!r}"
                )
            out["mu"] = mu
        else:
            for k in ("Ks", "gamma", "mu"):
                out[k] = finite("gains", k, out[k])
        object.__setattr__(self, "controller", controller)
        object.__setattr__(self, "_values", out)

    _KIND = "controller"

    def _missing(self, name: str) -> str:
        return f"gains of {self.n} joints have no {name!r}"

    def __reduce__(self):
        return (_gains_from, (self.controller, dict(self._values)))

    @property
    def n(self) -> int:
        """Number of joints."""
        return (len(self._values) - 3) // 2

    @property
    def names(self) -> tuple[str, ...]:
        """The names of :meth:`as_vector`, in order (:func:`gain_names`)."""
        return tuple(self._values)

    @property
    def kp(self) -> np.ndarray:
        """``kp1 … kpn`` as an array."""
        return np.array([self._values[f"kp{i}"] for i in range(1, self.n + 1)])

    @property
    def kd(self) -> np.ndarray:
        """``kd1 … kdn`` as an array."""
        return np.array([self._values[f"kd{i}"] for i in range(1, self.n + 1)])

    def as_vector(self) -> list[float]:
        """The vector ``[kp1, kd1, …, kpn, kdn, Ks, gamma, mu]``."""
        return list(self._values.values())

    def as_dict(self) -> dict[str, float]:
        """The gains by name (the tuning-vector names)."""
        return dict(self._values)

    def replace(self, **changes: float) -> Gains:
        """A copy with gains changed (validated again)."""
        return Gains(self.controller, n=self.n, **{**self._values, **changes})

    @classmethod
    def from_vector(cls, controller: str, x) -> Gains:
        """Gains from a vector in the order of :func:`gain_names` (2n + 3 entries)."""
        vals = [float(v) for v in x]
        return cls(controller, *vals, n=_joints_of_vector(len(vals)))

    @classmethod
    def from_user(
        cls, controller: str, values: dict[str, float], base: Gains | None = None,
        n: int | None = None,
    ) -> Gains:  # fmt: skip
        """Gains from user-given names (:func:`gain_keys`) over ``base``, for ``n`` joints
        (default: ``base``'s, else 2)."""
        from .errors import check_choice

        check_choice("controller", controller, CONTROLLERS)
        n = n if n is not None else (base.n if base is not None else 2)
        allowed = gain_keys(controller, n)
        for k in values:
            if k not in allowed:
                raise ParameterError(
                    f"gain {shorten(k)} is not a gain of {controller}{_hint(k, allowed)}; "
                    f"allowed: {', '.join(allowed)}"
                )
        usable = base is not None and base.controller == controller and base.n == n
        start = base.as_dict() if usable else default_gains(controller, n).as_dict()
        vals = dict(start)
        if controller == "smc":
            for i in range(1, n + 1):
                if f"lam{i}" in values:
                    vals[f"kp{i}"] = values[f"lam{i}"]
            if "Ks" in values:
                vals["Ks"] = values["Ks"]
            vals.update({f"kd{i}": 1.0 for i in range(1, n + 1)}, gamma=0.0, mu=1.0)
        elif controller == "ctlqr":
            weights = {"qe": 1.0e4, "qv": 1.0, "r": 1.0}
            weights.update(values)
            return lqr_gains(**weights, n=n)
        else:
            vals.update(values)
            if controller == "pdsmc":
                vals.update(gamma=0.0, mu=1.0)
        return cls(controller, n=n, **vals)


def _hint(name: str, allowed) -> str:
    from .errors import closest

    return closest(name, allowed)


def lqr_gains(qe: float = 1.0e4, qv: float = 1.0, r: float = 1.0, n: int = 2) -> Gains:
    """Computed-torque outer-loop gains from LQR on the error double integrator.

    With ``τ = B(q̈_d − kp e − kd ė) + C q̇ + G`` each joint's error obeys ``ë = v``; the
    LQR gain of ``(e, ė)`` for ``Q = diag(qe, qv)``, ``R = r`` (python-control
    ``control.lqr``) gives ``v = −kp e − kd ė``.
    """
    import control

    qe = positive("gains", "qe", qe)
    qv = nonnegative("gains", "qv", qv)
    r = positive("gains", "r", r)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    Bm = np.array([[0.0], [1.0]])
    try:
        K, _, _ = control.lqr(A, Bm, np.diag([qe, qv]), np.array([[r]]))
        kp, kd = float(K[0, 0]), float(K[0, 1])
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        kp = kd = math.nan
    # Exactly kp = sqrt(qe/r), kd = sqrt((qv + 2 sqrt(qe r))/r); extreme weights break the
    # solver (no solution, or a wrong sign): one line, not a traceback.
    if not (math.isfinite(kp) and math.isfinite(kd) and kp > 0 and kd > 0):
        raise ParameterError(
            f"gains qe={qe:g}, qv={qv:g}, r={r:g}: the LQR solver finds no stabilising gains "
            "for weights this extreme; use less extreme ratios qe/r and qv/r"
        )
    per = {k: (kp if k.startswith("kp") else kd) for k in gain_names(n)[: 2 * n]}
    return Gains("ctlqr", n=n, **per, Ks=0.0, gamma=0.0, mu=1.0)


#: Gain presets: section 6 and Table 1 of the paper (and the LQR baseline beyond it).
PRESETS: dict[str, Gains] = {
    "pd": Gains("pd", 200.0, 30.0, 200.0, 30.0, 0.0, 0.0, 1.0),
    "smc": Gains("smc", 0.1, 1.0, 0.1, 1.0, 10.0, 0.0, 1.0),
    "pdsmc": Gains("pdsmc", 200.0, 30.0, 200.0, 30.0, 10.0, 0.0, 1.0),
    "nsmc": Gains("nsmc", 200.0, 30.0, 200.0, 30.0, 10.0, 800.0, 5.0),
    "nsmc-gwo": Gains("nsmc", 325.4975, 11.7131, 323.9779, 18.4774, 5.3635, 876.8679, 1.0410),
    "nsmc-egwo": Gains("nsmc", 345.1600, 10.0639, 353.9430, 10.7992, 5.1602, 821.2728, 1.0031),
}
_DEFAULT_PRESET = {"pd": "pd", "smc": "smc", "pdsmc": "pdsmc", "nsmc": "nsmc", "ctlqr": "pd"}


def default_gains(controller: str, n: int = 2) -> Gains:
    """The default gains of ``controller`` for ``n`` joints: each joint takes the paper's
    default preset's joint values (PD ``kp = 200, kd = 30``; SMC ``λ = 0.1, Ks = 10``; PDSMC
    ``200, 30, Ks = 10``; NSMC ``200, 30, Ks = 10, γ = 800, μ = 5``), CT/LQR the LQR gains of
    ``qe = 1e4, qv = 1, r = 1``. For ``n = 2`` these are the presets ``pd``, ``smc``, ….
    """
    from .errors import check_choice

    check_choice("controller", controller, CONTROLLERS)
    if controller == "ctlqr":
        return lqr_gains(n=n)
    base = PRESETS[_DEFAULT_PRESET[controller]].as_dict()
    per = {f"{k}{i}": base[f"{k}1"] for i in range(1, n + 1) for k in ("kp", "kd")}
    return Gains(controller, n=n, **per, Ks=base["Ks"], gamma=base["gamma"], mu=base["mu"])


def preset(name: str, n: int = 2) -> Gains:
    """The gains of a named preset (``pd``, ``smc``, ``pdsmc``, ``nsmc``, ``nsmc-gwo``,
    ``nsmc-egwo``, ``ctlqr``). For an ``n``-joint arm the controller presets are
    :func:`default_gains`; the paper's tuned presets exist for its 2-joint arm only."""
    from .errors import check_choice

    check_choice("preset", name, [*PRESETS, "ctlqr"])
    if n != 2 and name in CONTROLLERS:
        return default_gains(name, n)
    if n != 2:
        raise ParameterError(
            f"preset {name} holds the paper's gains for its 2-joint arm; an arm of {n} joints "
            f"takes one of {', '.join(CONTROLLERS)}"
        )
    return lqr_gains() if name == "ctlqr" else PRESETS[name]


# --------------------------------------------------------------------------- bounds

#: Default tuning bounds (our assumption; they contain Table 1). Every joint of an n-joint
#: arm takes the same per-joint box (:func:`default_bounds`).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "kp1": (1.0, 500.0),
    "kd1": (1.0, 50.0),
    "kp2": (1.0, 500.0),
    "kd2": (1.0, 50.0),
    "Ks": (0.1, 50.0),
    "gamma": (0.0, 1000.0),
    "mu": (1.0, 5.0),
}


def default_bounds(n: int = 2) -> dict[str, tuple[float, float]]:
    """The default tuning box of an ``n``-joint arm: ``kp_i ∈ [1, 500]``, ``kd_i ∈ [1, 50]``,
    ``Ks ∈ [0.1, 50]``, ``γ ∈ [0, 1000]``, ``μ ∈ [1, 5]``."""
    per = {"kp": DEFAULT_BOUNDS["kp1"], "kd": DEFAULT_BOUNDS["kd1"]}
    out = {k: per[k[:2]] for k in gain_names(n)[: 2 * n]}
    out.update({k: DEFAULT_BOUNDS[k] for k in ("Ks", "gamma", "mu")})
    return out


def validate_bounds(bounds: dict, n: int = 2) -> dict[str, tuple[float, float]]:
    """Check a name → (lo, hi) mapping over :func:`gain_names` of ``n`` joints; missing
    names default (:func:`default_bounds`)."""
    names = gain_names(n)
    out = default_bounds(n)
    for k, v in bounds.items():
        if k not in names:
            raise ParameterError(
                f"bounds: {shorten(k)} is not a tuning parameter{_hint(k, names)}; "
                f"allowed: {', '.join(names)}"
            )
        try:
            lo, hi = v
        except (TypeError, ValueError):
            raise ParameterError(f"bounds.{k} must be a pair [lo, hi]; got {shorten(v)}") from None
        lo, hi = finite("bounds", f"{k}[0]", lo), finite("bounds", f"{k}[1]", hi)
        if lo >= hi:
            raise ParameterError(f"bounds.{k} needs lo < hi; got [{lo:g}, {hi:g}]")
        out[k] = (lo, hi)
    if out["mu"][0] < 1.0:
        raise ParameterError(f"bounds.mu must lie in [1, inf) (mu >= 1); got {out['mu']}")
    for k in (*names[: 2 * n], "Ks"):
        if out[k][0] <= 0:
            raise ParameterError(f"bounds.{k} must be > 0 (the law needs it positive)")
    if out["gamma"][0] < 0:
        raise ParameterError("bounds.gamma must be >= 0")
    return out


# --------------------------------------------------------------------------- scenario

#: Most integration steps one rollout may take (:data:`armsmc.limits.MAX_STEPS`; a recorded
#: trajectory of the paper's arm takes about 180 bytes per step: 2·10⁶ steps ≈ 360 MB).
MAX_STEPS = _limits.MAX_STEPS


@dataclass(frozen=True)
class Scenario:
    """Everything that defines one closed-loop experiment except the gains being tuned.

    Fields marked * are our assumptions where the paper is silent (docs/assumptions.md).

    Attributes
    ----------
    name : str
        Label used in reports.
    arm : ArmParams
        The controller's nominal model (*).
    plant : ArmParams or None
        The simulated arm; ``None`` means equal to ``arm`` (no model mismatch).
    reference : tuple of str
        ``q_d(t)`` per joint, expressions in ``t`` (whitelisted, see :mod:`armsmc.expr`).
    q0, dq0 : tuple of float
        Initial joint angles and velocities.
    horizon : float
        T in s, > 0 (*: 10 s).
    dt : float
        RK4 step in s, > 0 (*: 1 ms); ``horizon/dt`` must be (close to) an integer.
    controller : str
        Default controller of the scenario.
    gains : Gains
        Default gains of the scenario.
    reaching, switching : str
        Reaching term (``decoupled``, ``torque``, ``paper``) and switching function
        (``sign``, ``sat``, ``tanh``).
    phi : float
        Boundary layer of ``sat``/``tanh``, > 0.
    noise_std : float
        σ of the disturbance ``d_k ~ σ N(0, 1)`` per joint and step (eq. 29 uses 2), >= 0.
    seed : int
        Seed of the disturbance generator.
    torque_limit : tuple of float or None
        Per-joint ``|τ| <= limit``, or no limit.
    divergence_bound : float
        A rollout with ``|q|`` or ``|q̇|`` above this (or non-finite) has diverged.
    bounds : dict
        Tuning bounds per name of :data:`GAIN_NAMES`.
    """

    name: str = "paper"
    arm: ArmParams = ArmParams()
    plant: ArmParams | None = None
    reference: tuple[str, ...] = ("sin(4.17*t)", "1.2*sin(5.11*t)")
    q0: tuple[float, ...] = (math.pi, -math.pi)
    dq0: tuple[float, ...] = (0.0, 0.0)
    horizon: float = 10.0
    dt: float = 1e-3
    controller: str = "nsmc"
    gains: Gains = PRESETS["nsmc-egwo"]
    reaching: str = "decoupled"
    switching: str = "sign"
    phi: float = 0.05
    noise_std: float = 0.0
    seed: int = 0
    torque_limit: tuple[float, ...] | None = None
    divergence_bound: float = 1e6
    bounds: tuple = tuple(DEFAULT_BOUNDS.items())

    def __post_init__(self) -> None:
        from .errors import check_choice
        from .expr import parse

        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError(f"scenario.name must be a non-empty string; got {self.name!r}")
        if not isinstance(self.arm, ArmParams):
            raise ParameterError(f"scenario.arm must be ArmParams; got {type(self.arm).__name__}")
        if self.plant is not None and not isinstance(self.plant, ArmParams):
            raise ParameterError("scenario.plant must be ArmParams or None")
        n = self.arm.n
        if self.plant is not None and self.plant.model != self.arm.model:
            raise ParameterError(
                f"scenario.plant must be the same arm model as scenario.arm ({self.arm.model}); "
                f"got {self.plant.model}"
            )
        if isinstance(self.reference, str) or len(self.reference) != n:
            raise ParameterError(
                f"scenario.reference needs {n} expressions (one per joint of the "
                f"{self.arm.model} arm); got {shorten(self.reference)}"
            )
        import casadi as ca

        tsym = ca.SX.sym("t")
        for i, text in enumerate(self.reference):
            parse(text, tsym, what=f"reference.qd{i + 1}")
        object.__setattr__(self, "reference", tuple(self.reference))
        for fld in ("q0", "dq0"):
            vals = getattr(self, fld)
            v = tuple(finite("scenario", f"{fld}[{i}]", x) for i, x in enumerate(vals))
            if len(v) != n:
                raise ParameterError(
                    f"scenario.{fld} needs {n} values (one per joint); got {len(v)}"
                )
            object.__setattr__(self, fld, v)
        object.__setattr__(self, "horizon", positive("scenario", "horizon", self.horizon))
        object.__setattr__(self, "dt", positive("scenario", "dt", self.dt))
        steps = self.horizon / self.dt
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ParameterError(
                f"scenario.horizon/dt must be a whole number of steps; got "
                f"{self.horizon:g}/{self.dt:g} = {steps:g}"
            )
        if round(steps) < 1:
            raise ParameterError(
                f"scenario.horizon must be at least one step dt; got horizon {self.horizon:g} s "
                f"with dt {self.dt:g} s ({steps:.3g} steps)"
            )
        if round(steps) > MAX_STEPS:
            raise ParameterError(
                f"scenario.horizon/dt = {round(steps)} steps is more than the {MAX_STEPS} allowed "
                "(memory); use a larger dt or a shorter horizon"
            )
        check_choice("scenario.controller", self.controller, CONTROLLERS)
        check_choice("scenario.reaching", self.reaching, REACHING)
        check_choice("scenario.switching", self.switching, SWITCHING)
        if not isinstance(self.gains, Gains):
            raise ParameterError("scenario.gains must be Gains")
        if self.gains.n != n:
            raise ParameterError(
                f"scenario.gains are for {self.gains.n} joints; the {self.arm.model} arm has {n}"
            )
        object.__setattr__(self, "phi", positive("scenario", "phi", self.phi))
        object.__setattr__(self, "noise_std", nonnegative("scenario", "noise_std", self.noise_std))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"scenario.seed must be an integer >= 0; got {self.seed!r}")
        if self.torque_limit is not None:
            lim = tuple(
                positive("scenario", f"torque_limit[{i}]", x)
                for i, x in enumerate(self.torque_limit)
            )
            if len(lim) != n:
                raise ParameterError(f"scenario.torque_limit needs {n} values (one per joint)")
            object.__setattr__(self, "torque_limit", lim)
        bound = positive("scenario", "divergence_bound", self.divergence_bound)
        object.__setattr__(self, "divergence_bound", bound)
        b = dict(self.bounds) if not isinstance(self.bounds, dict) else self.bounds
        object.__setattr__(self, "bounds", tuple(validate_bounds(b, n).items()))

    # ----------------------------------------------------------------- derived values
    @property
    def n(self) -> int:
        """Number of joints of the arm."""
        return self.arm.n

    @property
    def gain_names(self) -> tuple[str, ...]:
        """Names of the gain vector (:func:`gain_names` of the arm's joint count)."""
        return gain_names(self.n)

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps, ``round(horizon/dt)``."""
        return int(round(self.horizon / self.dt))

    @property
    def plant_params(self) -> ArmParams:
        """The simulated arm (the nominal one unless a plant was given)."""
        return self.plant if self.plant is not None else self.arm

    @property
    def effective_torque_limit(self) -> tuple[float, ...] | None:
        """The torque limit the plant applies per joint: the smaller of
        :attr:`torque_limit` and the arm's own limits (a URDF ``effort``); ``None`` when
        neither limits any joint."""
        own = arm_torque_limits(self.arm.model)
        user = self.torque_limit or (math.inf,) * self.n
        lim = tuple(min(a, b) for a, b in zip(own, user, strict=True))
        return None if all(math.isinf(v) for v in lim) else lim

    @property
    def bounds_dict(self) -> dict[str, tuple[float, float]]:
        return dict(self.bounds)

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed (validated again)."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    def disturbance(self, seed: int | None = None) -> np.ndarray:
        """The per-step disturbance, shape (n_steps, n joints): ``σ N(0, 1)`` from a seeded
        ``numpy.random.Generator`` (zeros when σ = 0)."""
        shape = (self.n_steps, self.n)
        if self.noise_std == 0.0:
            return np.zeros(shape)
        rng = np.random.default_rng(self.seed if seed is None else seed)
        return self.noise_std * rng.standard_normal(shape)

    def to_dict(self) -> dict:
        """Plain, TOML-compatible description (the inverse of
        :func:`armsmc.scenario_file.scenario_from_dict`)."""
        d = {
            "name": self.name,
            "controller": self.controller,
            "horizon": self.horizon,
            "dt": self.dt,
            "reaching": self.reaching,
            "switching": self.switching,
            "phi": self.phi,
            "noise_std": self.noise_std,
            "seed": self.seed,
            "divergence_bound": self.divergence_bound,
            "arm": _arm_table(self.arm),
            "reference": {f"qd{i + 1}": r for i, r in enumerate(self.reference)},
            "initial": {"q": list(self.q0), "dq": list(self.dq0)},
            "gains": self.gains.as_dict(),
            "bounds": {k: list(v) for k, v in self.bounds},
        }
        if self.plant is not None:
            d["plant"] = _arm_table(self.plant)
        if self.torque_limit is not None:
            d["torque_limit"] = list(self.torque_limit)
        return d

    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of the scenario's canonical JSON, without its default
        controller and gains (so tuned gains can be matched to the experiment they were
        tuned on, whatever gains the scenario file carries)."""
        import hashlib
        import json

        d = self.to_dict()
        d.pop("gains")
        d.pop("controller")
        d["name"] = unmarked_name(self.name)  # "(modified: ...)" labels, it does not define
        text = json.dumps(d, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _arm_table(arm: ArmParams) -> dict:
    """The ``[arm]`` table of ``arm`` (the model named unless it is the paper's, so the
    paper scenario's description and digest are those of earlier versions)."""
    d = arm.as_dict()
    return d if arm.model == "paper" else {"model": arm.model, **d}


def default_scenario(model: str = "paper") -> Scenario:
    """The scenario an arm model runs on when nothing else is given.

    ``paper``: :data:`PAPER`. ``planar-N`` (our choice, README "Arms"): the arm's default
    parameters (1 kg, 1 m, g = 9.81), the reference ``q_di = 0.5 sin((i + 1) t)`` rad, the
    initial state at rest in the upright configuration (``q = q̇ = 0``), NSMC with
    :func:`default_gains` and :func:`default_bounds` per joint, and otherwise the paper's
    settings (T = 10 s, dt = 1 ms, decoupled reaching, ``sign`` switching). A described arm
    (a shipped arm or a file) the same, at its file's parameters, named after the arm, with
    its own torque limits applied in the plant (:attr:`Scenario.effective_torque_limit`).
    """
    n = arm_joints(model)
    if model == "paper":
        return PAPER
    name = model
    if model not in ARM_MODELS:
        from .models.arm import describe

        name = describe(model).name
    return Scenario(
        name=name,
        arm=ArmParams(model),
        reference=tuple(f"0.5*sin({i + 1}*t)" for i in range(1, n + 1)),
        q0=(0.0,) * n,
        dq0=(0.0,) * n,
        gains=default_gains("nsmc", n),
        bounds=tuple(default_bounds(n).items()),
    )


_MODIFIED_RE = r"(.*) \(modified: (.*)\)"


def unmarked_name(name: str) -> str:
    """``name`` without the ``" (modified: ...)"`` of :func:`mark_modified`.

    >>> unmarked_name("paper (modified: horizon)")
    'paper'
    """
    import re

    m = re.fullmatch(_MODIFIED_RE, name)
    return m.group(1) if m else name


#: The paper scenario (docs/assumptions.md, "The paper scenario").
PAPER = Scenario()
