"""The experiment: one object per concern, and one function that packs them into the
compiled loop's inputs.

A :class:`Scenario` is a name and five frozen concerns, each validated on its own:

- :class:`~armsmc.params.Plant` (:attr:`Scenario.system`) — the arm (the controller's
  nominal model, the simulated parameters, the torque limits);
- :class:`ControllerSettings` — the controller family, its gains, and the options of the
  sliding law (reaching term, switching function, boundary layer);
- :class:`~armsmc.params.Task` — the reference, the start, the horizon, the disturbance;
- :class:`~armsmc.params.Numerics` — the integrator, its step, the control period;
- the tuning box (:attr:`Scenario.bounds`).

Every field is also named by one *flat* key (``dt``, ``gains``, ``reference``, …):
:data:`FIELDS` maps each key to its concern, and the same keys are the options of the
command line, the tables of a scenario file and the fields a campaign variant overrides
(:meth:`Scenario.replace`). :meth:`Scenario.inputs` packs a scenario and gains into the
named inputs of the compiled loop — the one place that does.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError, check_choice, positive, shorten
from ..params import (
    ARM_MODELS,
    ArmParams,
    Numerics,
    Plant,
    Task,
    arm_joints,
    unmarked_name,
)
from .computed_torque import lqr_gains
from .family import Gains, family
from .nsmc import TABLE1
from .registry import CONTROLLERS, FAMILIES
from .sliding import REACHING, SWITCHING

# --------------------------------------------------------------------------- controller


@dataclass(frozen=True)
class ControllerSettings:
    """The controller of an experiment.

    Attributes
    ----------
    controller : str
        The family (:data:`armsmc.control.registry.CONTROLLERS`).
    gains : Gains
        Its gains (the family's own names).
    reaching, switching : str
        The sliding law's reaching term (``decoupled``, ``torque``, ``paper``) and
        switching function (``sign``, ``sat``, ``tanh``); other laws ignore them.
    phi : float
        The boundary layer of ``sat``/``tanh``, > 0.
    """

    controller: str = "nsmc"
    gains: Gains | None = None
    reaching: str = "decoupled"
    switching: str = "sign"
    phi: float = 0.05

    def __post_init__(self) -> None:
        check_choice("scenario.controller", self.controller, CONTROLLERS)
        check_choice("scenario.reaching", self.reaching, REACHING)
        check_choice("scenario.switching", self.switching, SWITCHING)
        if self.gains is None:
            object.__setattr__(self, "gains", Gains("nsmc", **TABLE1["nsmc-egwo"]))
        if not isinstance(self.gains, Gains):
            raise ParameterError("scenario.gains must be Gains")
        object.__setattr__(self, "phi", positive("scenario", "phi", self.phi))

    def to_dict(self) -> dict:
        return {
            "controller": self.controller,
            "reaching": self.reaching,
            "switching": self.switching,
            "phi": self.phi,
            "gains": self.gains.as_dict(),
        }


# --------------------------------------------------------------------------- the box


def default_bounds(n: int = 2) -> dict[str, tuple[float, float]]:
    """The default tuning box of an ``n``-joint arm (the NSMC vector's): ``kp_i ∈ [1, 500]``,
    ``kd_i ∈ [1, 50]``, ``Ks ∈ [0.1, 50]``, ``γ ∈ [0, 1000]``, ``μ ∈ [1, 5]``."""
    return FAMILIES["nsmc"].default_box(n)


def validate_bounds(bounds: dict, n: int = 2) -> dict[str, tuple[float, float]]:
    """A name → (lo, hi) mapping over the NSMC vector's names, checked; missing names
    default (:func:`default_bounds`)."""
    return FAMILIES["nsmc"].box(n, bounds)


#: The paper's arm's default box.
DEFAULT_BOUNDS = default_bounds(2)


def gain_names(n: int = 2) -> tuple[str, ...]:
    """The names of the default controller's (NSMC's) gains for ``n`` joints:
    ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu`` (:meth:`Family.gain_names`).

    >>> gain_names(2)
    ('kp1', 'kd1', 'kp2', 'kd2', 'Ks', 'gamma', 'mu')
    """
    return FAMILIES["nsmc"].gain_names(n)


#: The paper's tuning vector, ``X = [kp1, kd1, kp2, kd2, K_s, γ, μ]``.
GAIN_NAMES = gain_names(2)

# --------------------------------------------------------------------------- scenario

#: The concern of every flat key (the one override schema: options, file tables, variants).
FIELDS: dict[str, str] = {
    "arm": "system",
    "plant": "system",
    "torque_limit": "system",
    "controller": "control",
    "gains": "control",
    "reaching": "control",
    "switching": "control",
    "phi": "control",
    "reference": "task",
    "q0": "task",
    "dq0": "task",
    "horizon": "task",
    "noise_std": "task",
    "seed": "task",
    "dt": "numerics",
    "integrator": "numerics",
    "control_period": "numerics",
    "divergence_bound": "numerics",
}


def _joint_values(value) -> tuple[float, ...] | float:
    """A number (every joint) or one per joint."""
    if isinstance(value, (list, tuple)):
        return tuple(float(v) for v in value)
    return float(value)


#: The simple overrides every channel shares — an option of the command line (``--name``
#: with ``-``), a top-level key of a scenario file, a field of a campaign variant — by their
#: name: ``name -> (flat key, parser)``. ``torque_limit`` takes one number for every joint
#: or one per joint.
OVERRIDES: dict[str, tuple[str, object]] = {
    "reaching": ("reaching", str),
    "switching": ("switching", str),
    "phi": ("phi", float),
    "noise_std": ("noise_std", float),
    "noise_seed": ("seed", int),
    "dt": ("dt", float),
    "horizon": ("horizon", float),
    "control_period": ("control_period", float),
    "torque_limit": ("torque_limit", _joint_values),
}


def override_changes(scn: Scenario, items: dict) -> dict:
    """The flat changes (:data:`FIELDS`) of ``items`` (names of :data:`OVERRIDES` →
    values) over ``scn``: a single torque limit for every joint of its arm."""
    out = {}
    for name, value in items.items():
        key, _ = OVERRIDES[check_choice("override", name, list(OVERRIDES))]
        if key == "torque_limit" and not isinstance(value, (list, tuple)):
            value = (value,) * scn.n
        out[key] = value
    return out


class Inputs(NamedTuple):
    """The inputs of the compiled loop, by name (:meth:`Scenario.inputs`): the start
    ``x0 = (q, q̇)``, the law's vector ``p``, the nominal and simulated arm parameters, the
    configuration ``cfg = (phi, tau_lim1 … tau_limn)``, the step's scalars ``sc = (dt,
    bound[, steps per control period])`` and ``U`` (one column per step: ``t_k``, the held
    disturbance ``d_k``)."""

    x0: np.ndarray
    p: np.ndarray
    arm: np.ndarray
    plant: np.ndarray
    cfg: np.ndarray
    sc: np.ndarray
    U: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """Everything that defines one closed-loop experiment (see the module docstring).

    Read a field through its concern (``scn.numerics.dt``, ``scn.system.arm``) or by its
    flat key (``scn.dt``, ``scn.arm``, ``scn.plant`` — the simulated parameters or None);
    :meth:`replace` takes flat keys (``scn.replace(horizon=2.0,
    switching="tanh")``) and validates the result.
    """

    name: str = "paper"
    system: Plant = Plant()
    control: ControllerSettings = ControllerSettings()
    task: Task = Task()
    numerics: Numerics = Numerics()
    bounds: tuple = tuple(DEFAULT_BOUNDS.items())

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ParameterError(f"scenario.name must be a non-empty string; got {self.name!r}")
        for fld, kind in (("system", Plant), ("control", ControllerSettings), ("task", Task),
                          ("numerics", Numerics)):  # fmt: skip
            if not isinstance(getattr(self, fld), kind):
                raise ParameterError(f"scenario.{fld} must be {kind.__name__}")
        n = self.system.n
        self.task.check_joints(n, self.system.arm.model)
        if self.control.gains.n != n:
            raise ParameterError(
                f"scenario.gains are for {self.control.gains.n} joints; the "
                f"{self.system.arm.model} arm has {n}"
            )
        self.numerics.steps(self.task.horizon)
        b = dict(self.bounds) if not isinstance(self.bounds, dict) else self.bounds
        object.__setattr__(self, "bounds", tuple(validate_bounds(b, n).items()))

    @classmethod
    def of(cls, name: str = "paper", bounds=None, **flat) -> Scenario:
        """A scenario from flat keys (:data:`FIELDS`) over the paper's."""
        out = PAPER if bounds is None else PAPER.replace(bounds=bounds)
        return out.replace(name=name, **flat)

    # ----------------------------------------------------------------- flat keys
    def __getattr__(self, name: str):
        concern = FIELDS.get(name)
        if concern is None or name.startswith("_"):
            raise AttributeError(name)
        return getattr(object.__getattribute__(self, concern), name)

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed by their flat keys (``plant=`` takes ArmParams, the
        simulated parameters), validated again."""
        top = {k: changes.pop(k) for k in ("name", "bounds") if k in changes}
        per: dict[str, dict] = {}
        for k, v in changes.items():
            concern = FIELDS.get(k)
            if concern is None:
                raise ParameterError(
                    f"scenario has no field {shorten(k)}; allowed: name, bounds, "
                    f"{', '.join(FIELDS)}"
                )
            per.setdefault(concern, {})[k] = v
        new = {c: dataclasses.replace(getattr(self, c), **kv) for c, kv in per.items()}
        return dataclasses.replace(self, **top, **new)

    # ----------------------------------------------------------------- derived values
    @property
    def n(self) -> int:
        """Number of joints of the arm."""
        return self.system.n

    @property
    def gain_names(self) -> tuple[str, ...]:
        """Names of the scenario controller's gains."""
        return self.control.gains.names

    @property
    def n_steps(self) -> int:
        """Number of integration steps, ``round(horizon/dt)``."""
        return self.numerics.steps(self.task.horizon)

    @property
    def plant_params(self) -> ArmParams:
        """The simulated arm (the nominal one unless a plant was given)."""
        return self.system.params

    @property
    def effective_torque_limit(self) -> tuple[float, ...] | None:
        """The torque limit the plant applies per joint (:attr:`Plant.effective_torque_limit`)."""
        return self.system.effective_torque_limit

    @property
    def bounds_dict(self) -> dict[str, tuple[float, float]]:
        return dict(self.bounds)

    def disturbance(self, seed: int | None = None) -> np.ndarray:
        """The per-step disturbance, shape (n_steps, n joints): ``σ N(0, 1)`` from a seeded
        ``numpy.random.Generator`` (zeros when σ = 0)."""
        shape = (self.n_steps, self.n)
        if self.task.noise_std == 0.0:
            return np.zeros(shape)
        rng = np.random.default_rng(self.task.seed if seed is None else seed)
        return self.task.noise_std * rng.standard_normal(shape)

    def inputs(self, gains: Gains | None = None, disturbance: np.ndarray | None = None,
               steps: int | None = None) -> Inputs:  # fmt: skip
        """The compiled loop's inputs for ``gains`` (default the scenario's) and
        ``disturbance`` (default :meth:`disturbance`) over ``steps`` (default the
        horizon's)."""
        gains = self.control.gains if gains is None else gains
        if gains.n != self.n:
            raise ParameterError(f"gains are for {gains.n} joints; the scenario's arm has {self.n}")
        n = self.n_steps if steps is None else int(steps)
        lim = self.system.effective_torque_limit or (math.inf,) * self.n
        sc = [self.numerics.dt, self.numerics.divergence_bound]
        if self.numerics.hold_steps:
            sc.append(float(self.numerics.hold_steps))
        if disturbance is None:  # the scenario's, over its horizon; none over another count
            d = self.disturbance() if n == self.n_steps else np.zeros((n, self.n))
        else:
            d = np.asarray(disturbance, float)
        if d.shape != (n, self.n):
            raise ParameterError(f"disturbance must have shape ({n}, {self.n}); got {d.shape}")
        # (1 + joints, n) with column-major memory, the order the compiled functions read.
        U = np.column_stack([np.arange(n) * self.numerics.dt, d]).T
        return Inputs(
            x0=np.array([*self.task.q0, *self.task.dq0], float),
            p=np.array(gains.law_vector(), float),
            arm=np.array(self.system.arm.as_vector(), float),
            plant=np.array(self.system.params.as_vector(), float),
            cfg=np.array([self.control.phi, *lim], float),
            sc=np.array(sc, float),
            U=U,
        )

    # ----------------------------------------------------------------- records
    def to_dict(self) -> dict:
        """Plain, TOML-compatible description (the inverse of
        :func:`armsmc.control.scenario_file.scenario_from_dict`); the same keys as armsmc
        0.1's, with ``integrator`` and ``control_period`` only when they are set."""
        c, t, nm = self.control.to_dict(), self.task.to_dict(), self.numerics.to_dict()
        d = {
            "name": self.name,
            "controller": c["controller"],
            "horizon": t["horizon"],
            "dt": nm["dt"],
            "reaching": c["reaching"],
            "switching": c["switching"],
            "phi": c["phi"],
            "noise_std": t["noise_std"],
            "seed": t["seed"],
            "divergence_bound": nm["divergence_bound"],
            "arm": self.system.to_dict()["arm"],
            "reference": t["reference"],
            "initial": t["initial"],
            "gains": c["gains"],
            "bounds": {k: list(v) for k, v in self.bounds},
        }
        d.update({k: v for k, v in self.system.to_dict().items() if k != "arm"})
        d.update({k: v for k, v in nm.items() if k not in d})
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


# --------------------------------------------------------------------------- presets


def default_gains(controller: str, n: int = 2) -> Gains:
    """The default gains of ``controller`` for ``n`` joints (its family's defaults: PD
    ``kp = 200, kd = 30``; SMC ``λ = 0.1, Ks = 10``; PDSMC ``200, 30, Ks = 10``; NSMC
    ``200, 30, Ks = 10, γ = 800, μ = 5``, per joint; CT/LQR the LQR gains of
    ``qe = 1e4, qv = 1, r = 1``)."""
    return family(controller).default_gains(n)


def presets(n: int = 2) -> dict[str, Gains]:
    """Every named gain set for ``n`` joints (each family's default, and on the paper's arm
    Table 1's ``nsmc-gwo`` and ``nsmc-egwo``)."""
    out: dict[str, Gains] = {}
    for f in FAMILIES.values():
        out.update(f.presets(n))
    return out


#: The paper's presets (section 6 and Table 1; and the LQR baseline beyond it).
PRESETS = {k: v for k, v in presets(2).items()}


def preset(name: str, n: int = 2) -> Gains:
    """The gains of a named preset (``pd``, ``smc``, ``pdsmc``, ``nsmc``, ``nsmc-gwo``,
    ``nsmc-egwo``, ``ctlqr``); the paper's tuned presets exist for its 2-joint arm only."""
    check_choice("preset", name, list(PRESETS))
    out = presets(n)
    if name not in out:
        raise ParameterError(
            f"preset {name} holds the paper's gains for its 2-joint arm; an arm of {n} joints "
            f"takes one of {', '.join(out)}"
        )
    return out[name]


#: The paper scenario (docs/assumptions.md, "The paper scenario").
PAPER = Scenario()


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
    arm = ArmParams(model)
    if model in ARM_MODELS:
        name = model
    else:
        from ..models.arm import describe

        name = describe(model).name
    return Scenario(
        name=name,
        system=Plant(arm),
        control=ControllerSettings(gains=default_gains("nsmc", n)),
        task=Task(
            reference=tuple(f"0.5*sin({i + 1}*t)" for i in range(1, n + 1)),
            q0=(0.0,) * n,
            dq0=(0.0,) * n,
        ),
        bounds=tuple(default_bounds(n).items()),
    )


__all__ = [
    "CONTROLLERS", "DEFAULT_BOUNDS", "FIELDS", "GAIN_NAMES", "PAPER", "PRESETS",
    "ControllerSettings", "Gains", "Inputs", "Scenario", "default_bounds", "default_gains",
    "default_scenario", "gain_names", "lqr_gains", "preset", "presets", "validate_bounds",
]  # fmt: skip
