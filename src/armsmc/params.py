"""Settings as frozen, validated dataclasses: the arm's parameters and the concerns of an
experiment that do not depend on the controller — the plant, the task and the numerics.

Each dataclass checks its fields in ``__post_init__`` and raises
:class:`armsmc.errors.ParameterError` naming the field, what is allowed and what was given.
The controller (family and gains) and the whole experiment, :class:`Scenario`, are
:mod:`armsmc.control.scenario`'s: they name controller families, which sit above the
settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import limits as _limits
from .errors import ParameterError, _real, finite, nonnegative, positive, shorten  # noqa: F401

#: Most joints of a ``planar-N`` arm.
PLANAR_MAX = 6

#: Arm models known by name: the paper's arm and the planar point-mass family.
ARM_MODELS = ("paper", *(f"planar-{n}" for n in range(1, PLANAR_MAX + 1)))


def _arm(model: object):
    """The description of the arm ``model`` (:func:`armsmc.models.arm.describe`: one
    interface for every arm), or one line naming the allowed arms."""
    from .errors import closest
    from .models.arm import ALLOWED, SHIPPED, describe

    if isinstance(model, str) and (model in ARM_MODELS or model.split("?")[0] in SHIPPED
                                   or "." in model):  # fmt: skip
        return describe(model)
    hint = closest(model, ARM_MODELS + tuple(SHIPPED)) if isinstance(model, str) else ""
    raise ParameterError(f"arm model {shorten(model)} is not known{hint}; allowed: {ALLOWED}")


def arm_joints(model: object) -> int:
    """Number of joints of the arm ``model``.

    >>> arm_joints("planar-3")
    3
    """
    return _arm(model).n


def arm_param_names(model: str) -> tuple[str, ...]:
    """Parameter names of ``model`` in the order of the compiled input: for the planar
    arms ``M1 … Mn, L1 … Ln, g`` (tip masses, link lengths, gravity); for a described arm
    its ``[parameters]`` (a URDF arm: ``m1 … mn, g``).

    >>> arm_param_names("paper")
    ('M1', 'M2', 'L1', 'L2', 'g')
    """
    return _arm(model).param_names


def arm_torque_limits(model: str) -> tuple[float, ...]:
    """The arm's own per-joint torque limits (``inf``: none; the planar arms have none)."""
    return _arm(model).torque_limits


def arm_has_friction(model: str) -> bool:
    """Whether the arm's plant has joint friction (never for the planar arms)."""
    return _arm(model).has_friction


def arm_source_note(arm: ArmParams) -> str:
    """Where the values of ``arm`` come from, for reports: the paper's and the planar arms'
    are assumed (the paper gives none); a described arm's are its file's, or the given
    ones where they differ (named).

    >>> arm_source_note(ArmParams("planar-3"))
    'the paper gives no arm parameters: these are assumed'
    """
    if arm.model in ARM_MODELS:
        return "the paper gives no arm parameters: these are assumed"
    from .models.arm import default_values, describe

    d = describe(arm.model)
    changed = [k for k, v in default_values(arm.model).items() if arm.as_dict()[k] != v]
    where = f"the values of the arm's description ({d.title or d.name})"
    return where + (f", except {', '.join(changed)} as given" if changed else "")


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
        desc = _arm(model)
        vals = desc.check_values({**desc.parameters, **values})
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


# --------------------------------------------------------------------------- plant

#: Most integration steps one rollout may take (:data:`armsmc.limits.MAX_STEPS`; a recorded
#: trajectory of the paper's arm takes about 180 bytes per step: 2·10⁶ steps ≈ 360 MB).
MAX_STEPS = _limits.MAX_STEPS
#: Integrators of the closed loop (``numerics.integrator``).
INTEGRATORS = ("rk4",)


def arm_table(arm: ArmParams) -> dict:
    """The ``[arm]`` table of ``arm`` (the model named unless it is the paper's, so the
    paper scenario's description and digest are those of earlier versions)."""
    d = arm.as_dict()
    return d if arm.model == "paper" else {"model": arm.model, **d}


@dataclass(frozen=True)
class Plant:
    """The arm of an experiment: the controller's nominal model and the simulated arm.

    Attributes
    ----------
    arm : ArmParams
        The controller's nominal model (the paper gives no values: ours are assumed).
    plant : ArmParams or None
        The simulated arm's parameters; ``None`` means equal to ``arm`` (no mismatch). The
        simulated arm adds the arm's own friction and torque limits.
    torque_limit : tuple of float or None
        A per-joint ``|τ| <= limit`` of the experiment, over the arm's own limits.
    """

    arm: ArmParams = ArmParams()
    plant: ArmParams | None = None
    torque_limit: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.arm, ArmParams):
            raise ParameterError(f"scenario.arm must be ArmParams; got {type(self.arm).__name__}")
        if self.plant is not None and not isinstance(self.plant, ArmParams):
            raise ParameterError("scenario.plant must be ArmParams or None")
        if self.plant is not None and self.plant.model != self.arm.model:
            raise ParameterError(
                f"scenario.plant must be the same arm model as scenario.arm ({self.arm.model}); "
                f"got {self.plant.model}"
            )
        n = self.arm.n
        if self.torque_limit is not None:
            if isinstance(self.torque_limit, (str, bytes)):
                raise ParameterError("scenario.torque_limit must be numbers, one per joint")
            lim = tuple(
                positive("scenario", f"torque_limit[{i}]", x)
                for i, x in enumerate(self.torque_limit)
            )
            if len(lim) != n:
                raise ParameterError(f"scenario.torque_limit needs {n} values (one per joint)")
            object.__setattr__(self, "torque_limit", lim)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.arm.n

    @property
    def params(self) -> ArmParams:
        """The simulated arm's parameters (the nominal ones unless a plant was given)."""
        return self.plant if self.plant is not None else self.arm

    @property
    def effective_torque_limit(self) -> tuple[float, ...] | None:
        """The limit the plant applies per joint: the smaller of :attr:`torque_limit` and
        the arm's own (a URDF ``effort``); ``None`` when neither limits any joint."""
        own = arm_torque_limits(self.arm.model)
        user = self.torque_limit or (math.inf,) * self.n
        lim = tuple(min(a, b) for a, b in zip(own, user, strict=True))
        return None if all(math.isinf(v) for v in lim) else lim

    @property
    def nominal(self) -> bool:
        """Whether the simulated arm is the nominal model, without limit or friction."""
        return (
            self.effective_torque_limit is None
            and self.params.as_vector() == self.arm.as_vector()
            and not arm_has_friction(self.arm.model)
        )

    def to_dict(self) -> dict:
        """The ``arm``, ``plant`` and ``torque_limit`` entries of a scenario's table."""
        d = {"arm": arm_table(self.arm)}
        if self.plant is not None:
            d["plant"] = arm_table(self.plant)
        if self.torque_limit is not None:
            d["torque_limit"] = list(self.torque_limit)
        return d


# --------------------------------------------------------------------------- task


@dataclass(frozen=True)
class Task:
    """What the arm is asked to do: follow a reference from a start, for a time, under a
    disturbance.

    Attributes
    ----------
    reference : tuple of str
        ``q_d(t)`` per joint, expressions in ``t`` (whitelisted, :mod:`armsmc.expr`); kept as
        their canonical text (:func:`armsmc.expr.canonical`). Or the columns of one table
        (:meth:`armsmc.reftable.Table.columns`, a CSV file's spline), which must cover
        ``[0, horizon]``.
    q0, dq0 : tuple of float
        The initial joint positions and velocities.
    horizon : float
        T in s, > 0 (the paper is silent: 10 s assumed).
    noise_std : float
        σ of the disturbance ``d_k ~ σ N(0, 1)`` per joint and step (eq. 29 uses 2), >= 0.
    seed : int
        Seed of the disturbance generator, >= 0.
    """

    reference: tuple[str, ...] = ("sin(4.17*t)", "1.2*sin(5.11*t)")
    q0: tuple[float, ...] = (math.pi, -math.pi)
    dq0: tuple[float, ...] = (0.0, 0.0)
    horizon: float = 10.0
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        from .expr import canonical, note_non_smooth

        if isinstance(self.reference, str) or not isinstance(self.reference, (tuple, list)):
            raise ParameterError(
                f"scenario.reference needs one expression per joint; got {shorten(self.reference)}"
            )
        # The canonical text of each expression, never the user's string (expr.canonical).
        ref = tuple(canonical(x, what=f"reference.qd{i + 1}") for i, x in enumerate(self.reference))
        object.__setattr__(self, "reference", ref)
        note_non_smooth(ref)  # once per expression: the law needs q̈_d
        for fld in ("q0", "dq0"):
            vals = getattr(self, fld)
            if isinstance(vals, (str, bytes)):
                raise ParameterError(f"scenario.{fld} needs numbers, one per joint")
            v = tuple(finite("scenario", f"{fld}[{i}]", x) for i, x in enumerate(vals))
            object.__setattr__(self, fld, v)
        object.__setattr__(self, "horizon", positive("scenario", "horizon", self.horizon))
        object.__setattr__(self, "noise_std", nonnegative("scenario", "noise_std", self.noise_std))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"scenario.seed must be an integer >= 0; got {self.seed!r}")
        self._check_table()

    def _check_table(self) -> None:
        """A table's columns: all of one table, in joint order, covering the horizon."""
        from .reftable import TableColumn, is_table

        if not is_table(self.reference):
            return
        table = getattr(self.reference[0], "table", None)
        if not all(isinstance(r, TableColumn) and r.table is table and r.joint == i
                   for i, r in enumerate(self.reference)):  # fmt: skip
            raise ParameterError(
                "scenario.reference: a table's columns give every joint's reference, in "
                "order (no mix of a file and expressions)"
            )
        lo, hi = table.span
        if lo > 0 or hi < self.horizon:
            raise ParameterError(
                f"scenario.reference: the reference file {table.path or ''} covers t in "
                f"[{lo:g}, {hi:g}] s; it must cover [0, {self.horizon:g}] s (the horizon)"
            )

    def check_joints(self, n: int, arm: str) -> None:
        """One value per joint of an ``n``-joint arm (one line naming the field)."""
        if len(self.reference) != n:
            raise ParameterError(
                f"scenario.reference needs {n} expressions (one per joint of the {arm} arm); "
                f"got {shorten(self.reference)}"
            )
        for fld in ("q0", "dq0"):
            got = len(getattr(self, fld))
            if got != n:
                raise ParameterError(f"scenario.{fld} needs {n} values (one per joint); got {got}")

    def _reference_table(self) -> dict:
        """``[reference]``: the expressions, or a table's file and digest (only then, so the
        digests of scenarios without a table stay as they were)."""
        table = getattr(self.reference[0], "table", None)
        if table is not None:
            return table.record()
        return {f"qd{i + 1}": r for i, r in enumerate(self.reference)}

    def to_dict(self) -> dict:
        return {
            "horizon": self.horizon,
            "noise_std": self.noise_std,
            "seed": self.seed,
            "reference": self._reference_table(),
            "initial": {"q": list(self.q0), "dq": list(self.dq0)},
        }


# --------------------------------------------------------------------------- numerics


@dataclass(frozen=True)
class Numerics:
    """How the closed loop is integrated.

    Attributes
    ----------
    dt : float
        The integrator's step in s, > 0 (the paper is silent: 1 ms assumed).
    integrator : str
        ``rk4`` (classic fourth-order Runge–Kutta, fixed step; :data:`INTEGRATORS`).
    control_period : float or None
        ``None``: the law is evaluated at every stage of the integrator (a continuous-time
        controller). A period ``T`` (a whole multiple of ``dt``): the law is evaluated from
        the state at ``t_k = kT`` and its torque held until ``t_{k+1}`` (a sampled-data
        controller; every stage inside uses the held torque).
    divergence_bound : float
        A rollout with ``|q|`` or ``|q̇|`` above this (or a non-finite value) has diverged.
    """

    dt: float = 1e-3
    integrator: str = "rk4"
    control_period: float | None = None
    divergence_bound: float = 1e6

    def __post_init__(self) -> None:
        from .errors import check_choice

        object.__setattr__(self, "dt", positive("scenario", "dt", self.dt))
        check_choice("scenario.integrator", self.integrator, INTEGRATORS)
        if self.control_period is not None:
            T = positive("scenario", "control_period", self.control_period)
            m = T / self.dt
            if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
                raise ParameterError(
                    f"scenario.control_period must be a whole multiple of dt = {self.dt:g} s; "
                    f"got {T:g} s ({m:g} steps)"
                )
            object.__setattr__(self, "control_period", T)
        bound = positive("scenario", "divergence_bound", self.divergence_bound)
        object.__setattr__(self, "divergence_bound", bound)

    @property
    def hold_steps(self) -> int:
        """Steps per control period (0: a continuous-time controller)."""
        if self.control_period is None:
            return 0
        return int(round(self.control_period / self.dt))

    def steps(self, horizon: float) -> int:
        """The number of steps of ``horizon``, which must be whole and at most
        :data:`MAX_STEPS` (one line otherwise)."""
        steps = horizon / self.dt
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ParameterError(
                f"scenario.horizon/dt must be a whole number of steps; got "
                f"{horizon:g}/{self.dt:g} = {steps:g}"
            )
        if round(steps) < 1:
            raise ParameterError(
                f"scenario.horizon must be at least one step dt; got horizon {horizon:g} s with "
                f"dt {self.dt:g} s ({steps:.3g} steps)"
            )
        if round(steps) > MAX_STEPS:
            raise ParameterError(
                f"scenario.horizon/dt = {round(steps)} steps is more than the {MAX_STEPS} allowed "
                "(memory); use a larger dt or a shorter horizon"
            )
        return int(round(steps))

    def to_dict(self) -> dict:
        """``dt`` and ``divergence_bound``, and the integrator and control period when they
        are not the defaults (so a scenario's description and digest stay those of 0.1)."""
        d = {"dt": self.dt, "divergence_bound": self.divergence_bound}
        if self.integrator != "rk4":
            d["integrator"] = self.integrator
        if self.control_period is not None:
            d["control_period"] = self.control_period
        return d


_MODIFIED_RE = r"(.*) \(modified: (.*)\)"


def unmarked_name(name: str) -> str:
    """``name`` without the ``" (modified: ...)"`` of a changed scenario's label.

    >>> unmarked_name("paper (modified: horizon)")
    'paper'
    """
    import re

    m = re.fullmatch(_MODIFIED_RE, name)
    return m.group(1) if m else name
