"""Settings as frozen, validated dataclasses.

Each dataclass checks its fields in ``__post_init__`` and raises
:class:`armsmc.errors.ParameterError` naming the field, what is allowed and what was given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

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


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the 2-DOF arm (point masses at the link tips).

    The paper gives no values; the defaults are our assumption (M1 = M2 = 1 kg,
    L1 = L2 = 1 m, g = 9.81 m/s²) and every report says so.

    Attributes
    ----------
    M1, M2 : float
        Tip masses of link 1 and link 2 in kg, > 0.
    L1, L2 : float
        Link lengths in m, > 0.
    g : float
        Gravitational acceleration in m/s², >= 0.

    Examples
    --------
    >>> ArmParams(M1=2.0).as_vector()
    [2.0, 1.0, 1.0, 1.0, 9.81]
    """

    M1: float = 1.0
    M2: float = 1.0
    L1: float = 1.0
    L2: float = 1.0
    g: float = 9.81

    def __post_init__(self) -> None:
        for name in ("M1", "M2", "L1", "L2"):
            object.__setattr__(self, name, positive("arm", name, getattr(self, name)))
        object.__setattr__(self, "g", nonnegative("arm", "g", self.g))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Field names in the order of :meth:`as_vector`."""
        return tuple(f.name for f in fields(cls))

    def as_vector(self) -> list[float]:
        """Values in the order ``M1, M2, L1, L2, g`` (the order of the compiled inputs)."""
        return [getattr(self, n) for n in self.names()]

    def as_dict(self) -> dict[str, float]:
        """Plain dict of the fields."""
        return asdict(self)


# --------------------------------------------------------------------------- gains

#: The tuning vector of the paper, ``X = [kp1, kd1, kp2, kd2, K_s, γ, μ]``; it is also the
#: gain input of every compiled law (PD and computed torque read the first four).
GAIN_NAMES = ("kp1", "kd1", "kp2", "kd2", "Ks", "gamma", "mu")

#: Controllers: the sliding family shares one compiled law (SMC and PDSMC are NSMC with
#: γ = 0), PD and the computed-torque/LQR baseline have their own.
CONTROLLERS = ("pd", "smc", "pdsmc", "nsmc", "ctlqr")
SLIDING = ("smc", "pdsmc", "nsmc")
REACHING = ("decoupled", "torque", "paper")
SWITCHING = ("sign", "sat", "tanh")

#: Names each controller accepts in ``--gains`` / ``[gains]`` (besides the defaults).
GAIN_KEYS = {
    "pd": ("kp1", "kd1", "kp2", "kd2"),
    "smc": ("lam1", "lam2", "Ks"),
    "pdsmc": ("kp1", "kd1", "kp2", "kd2", "Ks"),
    "nsmc": GAIN_NAMES,
    "ctlqr": ("qe", "qv", "r"),
}


@dataclass(frozen=True)
class Gains:
    """Gains of one controller, as the 7-vector the compiled laws take.

    For SMC, ``s = ė + λ e`` is stored as ``kp = λ, kd = 1``; for PDSMC, ``γ = 0, μ = 1``;
    PD uses ``kp, kd`` as ``τ = −kp e − kd ė``; the computed-torque/LQR baseline stores the
    LQR gains of the error double integrator in ``kp, kd``.

    Attributes
    ----------
    controller : str
        One of :data:`CONTROLLERS`.
    kp1, kd1, kp2, kd2 : float
        Per-joint surface (or PD) gains; ``kd > 0`` and ``kp > 0``.
    Ks : float
        Reaching gain, > 0 for the sliding family.
    gamma : float
        NSMC gain of ``sig(e)^μ``, >= 0.
    mu : float
        NSMC exponent, >= 1 (for μ < 1 the equivalent control is singular at e = 0).
    """

    controller: str = "nsmc"
    kp1: float = 200.0
    kd1: float = 30.0
    kp2: float = 200.0
    kd2: float = 30.0
    Ks: float = 10.0
    gamma: float = 800.0
    mu: float = 5.0

    def __post_init__(self) -> None:
        from .errors import check_choice

        check_choice("controller", self.controller, CONTROLLERS)
        for n in ("kp1", "kd1", "kp2", "kd2"):
            object.__setattr__(self, n, positive("gains", n, getattr(self, n)))
        if self.controller in SLIDING:
            object.__setattr__(self, "Ks", positive("gains", "Ks", self.Ks))
            object.__setattr__(self, "gamma", nonnegative("gains", "gamma", self.gamma))
            mu = finite("gains", "mu", self.mu)
            if mu < 1.0:
                raise ParameterError(
                    f"gains.mu must be >= 1 (for mu < 1 the equivalent control is singular "
                    f"at e = 0); got {self.mu!r}"
                )
            object.__setattr__(self, "mu", mu)
        else:
            for n in ("Ks", "gamma", "mu"):
                object.__setattr__(self, n, finite("gains", n, getattr(self, n)))

    def as_vector(self) -> list[float]:
        """The 7-vector ``[kp1, kd1, kp2, kd2, Ks, gamma, mu]``."""
        return [getattr(self, n) for n in GAIN_NAMES]

    def as_dict(self) -> dict[str, float]:
        """The gains by name (the tuning-vector names)."""
        return {n: getattr(self, n) for n in GAIN_NAMES}

    @classmethod
    def from_vector(cls, controller: str, x) -> Gains:
        """Gains from a tuning vector in the order of :data:`GAIN_NAMES`."""
        vals = [float(v) for v in x]
        if len(vals) != len(GAIN_NAMES):
            raise ParameterError(
                f"gain vector must have {len(GAIN_NAMES)} entries ({', '.join(GAIN_NAMES)}); "
                f"got {len(vals)}"
            )
        return cls(controller, **dict(zip(GAIN_NAMES, vals, strict=True)))

    @classmethod
    def from_user(cls, controller: str, values: dict[str, float], base: Gains | None = None):
        """Gains from user-given names (the keys of :data:`GAIN_KEYS`), over ``base``."""
        from .errors import check_choice

        check_choice("controller", controller, CONTROLLERS)
        allowed = GAIN_KEYS[controller]
        for k in values:
            if k not in allowed:
                raise ParameterError(
                    f"gain {shorten(k)} is not a gain of {controller}{_hint(k, allowed)}; "
                    f"allowed: {', '.join(allowed)}"
                )
        start = base.as_dict() if base is not None and base.controller == controller else {}
        if not start:
            start = PRESETS[_DEFAULT_PRESET[controller]].as_dict()
        vals = dict(start)
        if controller == "smc":
            for i in (1, 2):
                if f"lam{i}" in values:
                    vals[f"kp{i}"] = values[f"lam{i}"]
            if "Ks" in values:
                vals["Ks"] = values["Ks"]
            vals.update(kd1=1.0, kd2=1.0, gamma=0.0, mu=1.0)
        elif controller == "ctlqr":
            weights = {"qe": 1.0e4, "qv": 1.0, "r": 1.0}
            weights.update(values)
            return lqr_gains(**weights)
        else:
            vals.update(values)
            if controller == "pdsmc":
                vals.update(gamma=0.0, mu=1.0)
        return cls(controller, **vals)


def _hint(name: str, allowed) -> str:
    from .errors import closest

    return closest(name, allowed)


def lqr_gains(qe: float = 1.0e4, qv: float = 1.0, r: float = 1.0) -> Gains:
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
    return Gains("ctlqr", kp1=kp, kd1=kd, kp2=kp, kd2=kd, Ks=0.0, gamma=0.0, mu=1.0)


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


def preset(name: str) -> Gains:
    """The gains of a named preset (``pd``, ``smc``, ``pdsmc``, ``nsmc``, ``nsmc-gwo``,
    ``nsmc-egwo``, ``ctlqr``)."""
    from .errors import check_choice

    check_choice("preset", name, [*PRESETS, "ctlqr"])
    return lqr_gains() if name == "ctlqr" else PRESETS[name]


# --------------------------------------------------------------------------- bounds

#: Default tuning bounds (our assumption; they contain Table 1).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "kp1": (1.0, 500.0),
    "kd1": (1.0, 50.0),
    "kp2": (1.0, 500.0),
    "kd2": (1.0, 50.0),
    "Ks": (0.1, 50.0),
    "gamma": (0.0, 1000.0),
    "mu": (1.0, 5.0),
}


def validate_bounds(bounds: dict) -> dict[str, tuple[float, float]]:
    """Check a name → (lo, hi) mapping over :data:`GAIN_NAMES`; missing names default."""
    out = dict(DEFAULT_BOUNDS)
    for k, v in bounds.items():
        if k not in GAIN_NAMES:
            raise ParameterError(
                f"bounds: {shorten(k)} is not a tuning parameter{_hint(k, GAIN_NAMES)}; "
                f"allowed: {', '.join(GAIN_NAMES)}"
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
    for k in ("kp1", "kd1", "kp2", "kd2", "Ks"):
        if out[k][0] <= 0:
            raise ParameterError(f"bounds.{k} must be > 0 (the law needs it positive)")
    if out["gamma"][0] < 0:
        raise ParameterError("bounds.gamma must be >= 0")
    return out


# --------------------------------------------------------------------------- scenario

#: Most integration steps one rollout may take (a recorded trajectory, its signals and the
#: disturbance input take about 130 bytes per step: 2·10⁶ steps ≈ 260 MB).
MAX_STEPS = 2_000_000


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
    reference: tuple[str, str] = ("sin(4.17*t)", "1.2*sin(5.11*t)")
    q0: tuple[float, float] = (math.pi, -math.pi)
    dq0: tuple[float, float] = (0.0, 0.0)
    horizon: float = 10.0
    dt: float = 1e-3
    controller: str = "nsmc"
    gains: Gains = PRESETS["nsmc-egwo"]
    reaching: str = "decoupled"
    switching: str = "sign"
    phi: float = 0.05
    noise_std: float = 0.0
    seed: int = 0
    torque_limit: tuple[float, float] | None = None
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
        if len(self.reference) != 2:
            raise ParameterError(f"scenario.reference needs 2 expressions; got {self.reference}")
        import casadi as ca

        tsym = ca.SX.sym("t")
        for i, text in enumerate(self.reference):
            parse(text, tsym, what=f"reference.qd{i + 1}")
        object.__setattr__(self, "reference", tuple(self.reference))
        for fld in ("q0", "dq0"):
            vals = getattr(self, fld)
            v = tuple(finite("scenario", f"{fld}[{i}]", x) for i, x in enumerate(vals))
            if len(v) != 2:
                raise ParameterError(f"scenario.{fld} needs 2 values; got {len(v)}")
            object.__setattr__(self, fld, v)
        object.__setattr__(self, "horizon", positive("scenario", "horizon", self.horizon))
        object.__setattr__(self, "dt", positive("scenario", "dt", self.dt))
        n = self.horizon / self.dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise ParameterError(
                f"scenario.horizon/dt must be a whole number of steps; got "
                f"{self.horizon:g}/{self.dt:g} = {n:g}"
            )
        if round(n) > MAX_STEPS:
            raise ParameterError(
                f"scenario.horizon/dt = {round(n)} steps is more than the {MAX_STEPS} allowed "
                "(memory); use a larger dt or a shorter horizon"
            )
        check_choice("scenario.controller", self.controller, CONTROLLERS)
        check_choice("scenario.reaching", self.reaching, REACHING)
        check_choice("scenario.switching", self.switching, SWITCHING)
        if not isinstance(self.gains, Gains):
            raise ParameterError("scenario.gains must be Gains")
        object.__setattr__(self, "phi", positive("scenario", "phi", self.phi))
        object.__setattr__(self, "noise_std", nonnegative("scenario", "noise_std", self.noise_std))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"scenario.seed must be an integer >= 0; got {self.seed!r}")
        if self.torque_limit is not None:
            lim = tuple(
                positive("scenario", f"torque_limit[{i}]", x)
                for i, x in enumerate(self.torque_limit)
            )
            if len(lim) != 2:
                raise ParameterError("scenario.torque_limit needs 2 values (one per joint)")
            object.__setattr__(self, "torque_limit", lim)
        bound = positive("scenario", "divergence_bound", self.divergence_bound)
        object.__setattr__(self, "divergence_bound", bound)
        b = dict(self.bounds) if not isinstance(self.bounds, dict) else self.bounds
        object.__setattr__(self, "bounds", tuple(validate_bounds(b).items()))

    # ----------------------------------------------------------------- derived values
    @property
    def n_steps(self) -> int:
        """Number of RK4 steps, ``round(horizon/dt)``."""
        return int(round(self.horizon / self.dt))

    @property
    def plant_params(self) -> ArmParams:
        """The simulated arm (the nominal one unless a plant was given)."""
        return self.plant if self.plant is not None else self.arm

    @property
    def bounds_dict(self) -> dict[str, tuple[float, float]]:
        return dict(self.bounds)

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed (validated again)."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    def disturbance(self, seed: int | None = None) -> np.ndarray:
        """The per-step disturbance, shape (n_steps, 2): ``σ N(0, 1)`` from a seeded
        ``numpy.random.Generator`` (zeros when σ = 0)."""
        n = self.n_steps
        if self.noise_std == 0.0:
            return np.zeros((n, 2))
        rng = np.random.default_rng(self.seed if seed is None else seed)
        return self.noise_std * rng.standard_normal((n, 2))

    def to_dict(self) -> dict:
        """Plain, TOML-compatible description (the inverse of :func:`scenario_from_dict`)."""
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
            "arm": self.arm.as_dict(),
            "reference": {"qd1": self.reference[0], "qd2": self.reference[1]},
            "initial": {"q": list(self.q0), "dq": list(self.dq0)},
            "gains": self.gains.as_dict(),
            "bounds": {k: list(v) for k, v in self.bounds},
        }
        if self.plant is not None:
            d["plant"] = self.plant.as_dict()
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


_TOP_KEYS = (
    "name", "controller", "horizon", "dt", "reaching", "switching", "phi", "noise_std",
    "seed", "divergence_bound", "torque_limit", "arm", "plant", "reference", "initial",
    "gains", "bounds", "preset",
)  # fmt: skip


def _check_keys(where: str, table: object, allowed) -> dict:
    from .errors import ConfigError, closest

    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table; got {type(table).__name__}")
    for k in table:
        if k not in allowed:
            raise ConfigError(
                f"unknown key {where + '.' if where else ''}{k}{closest(k, allowed)}; "
                f"allowed: {', '.join(allowed)}"
            )
    return table


def _constant(where: str, value: object) -> float:
    """A number, or a constant expression such as ``"pi"`` or ``"-pi/2"``."""
    if isinstance(value, str):
        import casadi as ca

        from .expr import parse

        t = ca.SX.sym("t")
        ex = parse(value, t, what=where)
        if ca.depends_on(ex, t):
            raise ParameterError(f"{where} must be a constant; got {shorten(value)} (depends on t)")
        return float(ca.evalf(ex))
    return finite("scenario", where, value)


def scenario_from_dict(data: dict, base: Scenario | None = None) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML table (unknown keys are rejected)."""
    from .errors import ConfigError

    base = base or Scenario()
    data = _check_keys("", data, _TOP_KEYS)
    kw: dict = {}
    for k in ("name", "controller", "reaching", "switching"):
        if k in data:
            kw[k] = data[k]
    for k in ("horizon", "dt", "phi", "noise_std", "divergence_bound"):
        if k in data:
            kw[k] = data[k]
    if "seed" in data:
        kw["seed"] = data["seed"]
    if "torque_limit" in data:
        tl = data["torque_limit"]
        kw["torque_limit"] = (tl, tl) if isinstance(tl, (int, float)) else tuple(tl)
    for k in ("arm", "plant"):
        if k in data:
            tab = _check_keys(k, data[k], ArmParams.names())
            try:
                kw[k] = ArmParams(**{**base.arm.as_dict(), **tab})
            except ParameterError as exc:
                raise ParameterError(str(exc).replace("arm.", f"{k}.", 1)) from None
    if "reference" in data:
        tab = _check_keys("reference", data["reference"], ("qd1", "qd2"))
        kw["reference"] = (tab.get("qd1", base.reference[0]), tab.get("qd2", base.reference[1]))
    if "initial" in data:
        tab = _check_keys("initial", data["initial"], ("q", "dq"))
        for key, fld in (("q", "q0"), ("dq", "dq0")):
            if key in tab:
                vals = tab[key]
                if not isinstance(vals, list) or len(vals) != 2:
                    raise ConfigError(
                        f"initial.{key} must be a list of 2 values; got {shorten(vals)}"
                    )
                kw[fld] = tuple(_constant(f"initial.{key}[{i}]", v) for i, v in enumerate(vals))
    from .errors import check_choice

    controller = check_choice("controller", kw.get("controller", base.controller), CONTROLLERS)
    if "preset" in data:
        g = preset(data["preset"])
        controller = g.controller
        kw["controller"] = controller
        kw["gains"] = g
    if "gains" in data:
        tab = _check_keys("gains", data["gains"], GAIN_KEYS[controller])
        kw["gains"] = Gains.from_user(controller, tab, kw.get("gains", base.gains))
    elif "controller" in kw and "gains" not in kw and kw["controller"] != base.gains.controller:
        kw["gains"] = (
            preset(_DEFAULT_PRESET[kw["controller"]])
            if kw["controller"] != "ctlqr"
            else lqr_gains()
        )
    if "bounds" in data:
        tab = _check_keys("bounds", data["bounds"], GAIN_NAMES)
        kw["bounds"] = tuple(validate_bounds(tab).items())
    return base.replace(**kw)


#: Fields that do not make a scenario "modified": its label, its default gains, and the
#: law's reaching and switching options (report names carry those).
_NOT_MODIFYING = ("name", "controller", "gains", "reaching", "switching")


_MODIFIED_RE = r"(.*) \(modified: (.*)\)"


def unmarked_name(name: str) -> str:
    """``name`` without the ``" (modified: ...)"`` of :func:`mark_modified`.

    >>> unmarked_name("paper (modified: horizon)")
    'paper'
    """
    import re

    m = re.fullmatch(_MODIFIED_RE, name)
    return m.group(1) if m else name


def mark_modified(scn: Scenario, base: Scenario) -> Scenario:
    """``scn``, renamed ``"<name> (modified: horizon, arm)"`` when it still carries the name
    of ``base`` but differs from it in a field the digest covers (other than reaching and
    switching), so that no output calls a changed scenario by the unchanged one's name.

    An unmodified scenario is returned as it is (its name, :meth:`Scenario.to_dict` and
    :meth:`Scenario.digest` unchanged); the digest ignores the added label, so a scenario
    has the same digest whether it was changed by options or built in Python.

    >>> mark_modified(PAPER.replace(horizon=2.0), PAPER).name
    'paper (modified: horizon)'
    """
    import re

    if scn.name != base.name:
        return scn
    now, before = scn.to_dict(), base.to_dict()
    changed = [k for k in (*now, *(k for k in before if k not in now))
               if k not in _NOT_MODIFYING and now.get(k) != before.get(k)]  # fmt: skip
    if not changed:
        return scn
    root, earlier = base.name, []
    m = re.fullmatch(_MODIFIED_RE, base.name)
    if m:
        root, earlier = m.group(1), m.group(2).split(", ")
    names = [*earlier, *(k for k in changed if k not in earlier)]
    return scn.replace(name=f"{root} (modified: {', '.join(names)})")


def load_scenario(path) -> Scenario:
    """Read a scenario TOML file (see ``examples/paper.toml``)."""
    import tomllib
    from pathlib import Path

    from .errors import ConfigError

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"config {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{exc.start})"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {path} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"config {path} is too deeply nested to be a scenario") from None
    return mark_modified(scenario_from_dict(data), Scenario())


#: The paper scenario (docs/assumptions.md, "The paper scenario").
PAPER = Scenario()
