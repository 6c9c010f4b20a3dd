"""What a campaign runs: :class:`CampaignSpec`, its scenario :class:`Variant` s, the
Monte Carlo robustness sweep :class:`MonteCarlo`, and the tasks shipped to workers
(:class:`RunTask`, :class:`RobustnessTask`).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import __version__
from ..control.scenario import OVERRIDES, PAPER, Scenario, override_changes
from ..control.scenario_file import scenario_from_dict
from ..errors import ArmsmcError, ParameterError, check_choice
from ..params import ArmParams
from ..tuning.optimize import METHODS
from .records import ROBUSTNESS_FORMAT, RUN_FORMAT

#: Plant parameters the Monte Carlo sweep perturbs (gravity stays nominal).
PERTURBED = ("M1", "M2", "L1", "L2")


def perturbed(arm: ArmParams) -> tuple[str, ...]:
    """The parameters the robustness sweep perturbs: every mass and length of ``arm``
    (``M1 … Mn, L1 … Ln``; :data:`PERTURBED` for the paper's arm), not ``g``."""
    return tuple(k for k in arm.names() if k != "g")


_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")


_LABEL_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,39}$")


def _int(what: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{what} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _real(what: str, value: object, lo: float, hi: float = math.inf, hi_open: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise ParameterError(f"{what} must be a number; got {value!r}")
    v = float(value)
    bad = not math.isfinite(v) or v < lo or (v >= hi if hi_open else v > hi)
    if bad:
        allowed = f"[{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ParameterError(f"{what} must lie in {allowed}; got {value!r}")
    return v


#: Scenario fields a variant may change: user name -> (Scenario field, parser); the
#: overrides every channel shares (:data:`armsmc.control.scenario.OVERRIDES`).
VARIANT_FIELDS: dict[str, tuple[str, Callable[[str], Any]]] = OVERRIDES


@dataclass(frozen=True)
class Variant:
    """A scenario variant: the campaign's scenario with some fields changed.

    Attributes
    ----------
    label : str
        Its name in the results (letters, digits, ``._+-``).
    overrides : tuple of (str, value)
        Changes by the names of :data:`VARIANT_FIELDS` (``noise_seed`` is the scenario's
        disturbance seed; ``torque_limit`` applies to every joint).

    Examples
    --------
    >>> Variant.parse("noisy:noise_std=2,noise_seed=7").overrides
    (('noise_std', 2.0), ('noise_seed', 7))
    """

    label: str = "base"
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not _LABEL_RE.match(self.label):
            raise ParameterError(
                f"variant label must be 1-40 letters, digits or ._+- ; got {self.label!r}"
            )
        items = tuple((str(k), v) for k, v in dict(self.overrides).items())
        for k, _ in items:
            check_choice(f"variant {self.label}: field", k, VARIANT_FIELDS)
        object.__setattr__(self, "overrides", items)

    @classmethod
    def parse(cls, text: str) -> Variant:
        """``LABEL`` or ``LABEL:field=value,field=value`` (the ``--variant`` syntax)."""
        label, sep, rest = str(text).partition(":")
        label = label.strip()
        items: dict[str, Any] = {}
        if sep:
            for item in rest.split(","):
                item = item.strip()
                if not item:
                    continue
                k, eq, v = item.partition("=")
                k, v = k.strip(), v.strip()
                if not eq or not k or not v:
                    raise ParameterError(
                        f"--variant: expected LABEL:field=value,...; got {text!r} (fields: "
                        f"{', '.join(VARIANT_FIELDS)})"
                    )
                check_choice(f"--variant {label}: field", k, VARIANT_FIELDS)
                if k in items:
                    raise ParameterError(f"--variant {label}: {k} is given twice")
                try:
                    items[k] = VARIANT_FIELDS[k][1](v)
                except ValueError:
                    raise ParameterError(
                        f"--variant {label}: {k} needs a {VARIANT_FIELDS[k][1].__name__}; got {v!r}"
                    ) from None
        return cls(label, tuple(items.items()))

    def apply(self, base: Scenario) -> Scenario:
        """``base`` with the overrides (validated; errors name the variant)."""
        try:
            changes = override_changes(base, dict(self.overrides))
            return base.replace(**changes) if changes else base
        except ArmsmcError as exc:
            raise ParameterError(f"variant {self.label}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "overrides": dict(self.overrides)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Variant:
        return cls(d["label"], tuple(dict(d.get("overrides", {})).items()))


@dataclass(frozen=True)
class MonteCarlo:
    """The robustness sweep: every run's best gains over ``cases`` Monte Carlo cases.

    Case ``k`` draws, from ``numpy.random.default_rng([seed, k])``, a disturbance seed and a
    factor ``1 + u`` with ``u ~ U(-perturb/100, perturb/100)`` for each of the plant's
    ``M1, M2, L1, L2`` (``g`` stays nominal); the plant is the scenario's nominal arm times
    those factors while the controller keeps the nominal model, and the disturbance has
    ``σ = sigma``. Every run meets the same cases.

    Attributes
    ----------
    cases : int
        ``M`` >= 0 (0: no sweep).
    sigma : float
        σ of the disturbance of eq. 29 in every case (>= 0; the paper's 2).
    perturb : float
        Half-width of the plant perturbation in percent, in [0, 100).
    seed : int
        Seed of the cases.
    each : tuple of (str, float)
        Instead of ``perturb`` for every parameter: only these parameters, each by its own
        half-width in percent (``--mc-perturb m3=10%,m6=20%``); empty: all by ``perturb``.
    """

    cases: int = 100
    sigma: float = 2.0
    perturb: float = 10.0
    seed: int = 0
    each: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "cases", _int("mc (cases)", self.cases, 0))
        object.__setattr__(self, "sigma", _real("mc-sigma", self.sigma, 0.0))
        object.__setattr__(self, "perturb", _real("mc-perturb", self.perturb, 0.0, 100.0, True))
        object.__setattr__(self, "seed", _int("mc-seed", self.seed, 0))
        each = tuple(dict(self.each).items()) if not isinstance(self.each, tuple) else self.each
        checked = []
        for item in each:
            name, pct = item
            if not isinstance(name, str) or not name:
                raise ParameterError(f"mc-perturb: a parameter name is needed; got {name!r}")
            checked.append((name, _real(f"mc-perturb {name}", pct, 0.0, 100.0, True)))
        if len({n for n, _ in checked}) != len(checked):
            raise ParameterError("mc-perturb: each parameter at most once")
        object.__setattr__(self, "each", tuple(checked))

    def names(self, arm: ArmParams | None = None) -> tuple[str, ...]:
        """The parameters the cases perturb."""
        if self.each:
            known = arm.names() if arm is not None else (*PERTURBED, "g")
            for n, _ in self.each:
                if n not in known:
                    raise ParameterError(
                        f"mc-perturb: {n} is not a parameter of the arm; its parameters are "
                        f"{', '.join(known)}"
                    )
            return tuple(n for n, _ in self.each)
        return perturbed(arm) if arm is not None else PERTURBED

    def draw(self, arm: ArmParams | None = None) -> list[dict[str, Any]]:
        """The cases: ``{"case": k, "noise_seed": int, "factors": {M1: .., ...}}`` for the
        parameters :meth:`names` of ``arm`` (default the paper's)."""
        names = self.names(arm)
        half = (np.array([p for _, p in self.each]) if self.each
                else np.full(len(names), self.perturb)) / 100.0  # fmt: skip
        out = []
        for k in range(self.cases):
            rng = np.random.default_rng([self.seed, k])
            noise_seed = int(rng.integers(0, 2**31 - 1))
            u = rng.uniform(-1.0, 1.0, size=len(names)) * half
            factors = {n: float(1.0 + x) for n, x in zip(names, u, strict=True)}
            out.append({"case": k, "noise_seed": noise_seed, "factors": factors})
        return out

    def scenario(self, base: Scenario, case: Mapping[str, Any]) -> Scenario:
        """The scenario of one case (a plant that differs from the nominal model runs the
        general compiled closed loop automatically)."""
        plant = None
        if self.perturb > 0 or self.each:
            arm = base.arm.as_dict()
            plant = base.arm.replace(**{n: arm[n] * f for n, f in case["factors"].items()})
        return base.replace(noise_std=self.sigma, seed=int(case["noise_seed"]), plant=plant)

    def as_dict(self) -> dict[str, Any]:
        d = {
            "cases": self.cases,
            "sigma": self.sigma,
            "perturb": self.perturb,
            "seed": self.seed,
        }
        if self.each:  # only when given, so that earlier campaigns keep their digests
            d["each"] = [list(x) for x in self.each]
        return d

    def digest(self) -> str:
        """Hash of the sweep's settings (the ``mc`` key of ``robustness.jsonl``)."""
        return _hash({"format": ROBUSTNESS_FORMAT, "armsmc": __version__, **self.as_dict()})


def _hash(obj: object) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class RunTask:
    """One tuning run, as shipped to a worker (plain, picklable data)."""

    variant: str
    optimizer: str
    seed: int
    scenario: Scenario
    settings: Any  # a resolved armsmc.tuning.tune.TuneSettings
    settings_hash: str
    backend: str = "auto"

    @property
    def key(self) -> tuple[str, str, int, str]:
        return (self.variant, self.optimizer, self.seed, self.settings_hash)

    def key_dict(self) -> dict[str, Any]:
        return {
            "variant": self.variant,
            "optimizer": self.optimizer,
            "seed": self.seed,
            "settings": self.settings_hash,
        }


@dataclass(frozen=True)
class RobustnessTask:
    """One run's robustness sweep, as shipped to a worker."""

    run_key: tuple[str, str, int, str]
    scenario: Scenario
    gains: tuple[float, ...]
    mc: MonteCarlo
    backend: str = "auto"

    @property
    def key(self) -> tuple:
        return (*self.run_key, self.mc.digest())


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs (validated on construction).

    Attributes
    ----------
    name : str
        The folder under the output directory (letters, digits, ``._+-``).
    scenario : Scenario
        The tuning scenario (the paper's by default); variants change it.
    optimizers : tuple of str
        Names of :data:`armsmc.tuning.optimize.METHODS` (``gwo``, ``egwo``).
    seeds : tuple of int
        Optimizer seeds; a run per optimizer × seed × variant.
    wolves, iterations : int
        Per run (paper: 20 × 100).
    bounds : dict or None
        Search box overrides (name → (lo, hi)) over the scenario's bounds.
    variants : tuple of Variant
        At least one (default: the scenario itself, labelled ``base``).
    mc : MonteCarlo
        The robustness sweep.
    """

    name: str
    scenario: Scenario = PAPER
    optimizers: tuple[str, ...] = ("gwo", "egwo")
    seeds: tuple[int, ...] = tuple(range(30))
    wolves: int = 20
    iterations: int = 100
    bounds: Mapping[str, tuple[float, float]] | None = None
    variants: tuple[Variant, ...] = (Variant(),)
    mc: MonteCarlo = field(default_factory=MonteCarlo)

    def __post_init__(self) -> None:
        from ..tuning.tune import TuneSettings

        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ParameterError(
                f"name must be 1-80 letters, digits or ._+- (a folder name, no '/'); got "
                f"{self.name!r}"
            )
        if not isinstance(self.scenario, Scenario):
            raise ParameterError("scenario must be a Scenario")
        opts = tuple(self.optimizers)
        if not opts:
            raise ParameterError("optimizers: give at least one of " + ", ".join(METHODS))
        for o in opts:
            check_choice("optimizers", o, METHODS)
        if len(set(opts)) != len(opts):
            raise ParameterError(f"optimizers: each at most once; got {','.join(opts)}")
        object.__setattr__(self, "optimizers", opts)
        seeds = tuple(_int("seeds", s, 0) for s in self.seeds)
        if not seeds:
            raise ParameterError("seeds: give at least one seed (--runs N or --seeds)")
        if len(set(seeds)) != len(seeds):
            raise ParameterError("seeds: each seed at most once")
        object.__setattr__(self, "seeds", seeds)
        # TuneSettings validates wolves, iterations and bounds with the tuner's messages.
        TuneSettings(wolves=self.wolves, iterations=self.iterations, bounds=self.bounds)
        object.__setattr__(self, "wolves", int(self.wolves))
        object.__setattr__(self, "iterations", int(self.iterations))
        if self.bounds is not None:
            b = {str(k): (float(v[0]), float(v[1])) for k, v in dict(self.bounds).items()}
            object.__setattr__(self, "bounds", b)
        variants = tuple(self.variants)
        if not variants or not all(isinstance(v, Variant) for v in variants):
            raise ParameterError("variants: give at least one Variant")
        labels = [v.label for v in variants]
        if len(set(labels)) != len(labels):
            raise ParameterError(f"variants: labels must differ; got {', '.join(labels)}")
        object.__setattr__(self, "variants", variants)
        if not isinstance(self.mc, MonteCarlo):
            raise ParameterError("mc must be a MonteCarlo")
        for v in variants:
            v.apply(self.scenario)  # errors name the variant
        self.check_memory()

    def check_memory(self) -> float:
        """Refuse (one line, :class:`armsmc.limits.LimitError`) a campaign whose runs,
        Monte Carlo cases and one tuning run's population need more memory than is
        available, before any task is made; returns the estimate in bytes."""
        from .. import limits

        scn = self.scenario
        runs = len(self.seeds) * len(self.optimizers) * len(self.variants)
        need = (
            limits.runs_bytes(runs, self.iterations, self.mc.cases)
            + limits.population_bytes(self.wolves, len(scn.gain_names), scn.n, self.iterations)
            + limits.rollout_input_bytes(scn.n_steps, scn.n)
        )
        return limits.check_memory(
            f"a campaign of {runs} runs ({self.wolves} wolves x {self.iterations} iterations, "
            f"{self.mc.cases} Monte Carlo cases each)",
            need,
            reduce="fewer --runs/--seeds, --optimizers or --variant, a smaller --mc or --wolves",
        )

    # ----------------------------------------------------------------- derived
    def variant_scenario(self, label: str) -> Scenario:
        return next(v for v in self.variants if v.label == label).apply(self.scenario)

    def tune_settings(self, variant: str, optimizer: str, seed: int):
        """The resolved :class:`~armsmc.tuning.tune.TuneSettings` of one run."""
        from ..tuning.tune import TuneSettings

        scn = self.variant_scenario(variant)
        return TuneSettings(
            method=optimizer,
            wolves=self.wolves,
            iterations=self.iterations,
            seed=seed,
            bounds=self.bounds,
        ).resolve(scn)

    def settings_hash(self, variant: str) -> str:
        """Hash of what determines a run besides optimizer and seed (the ``settings`` key)."""
        s = self.tune_settings(variant, self.optimizers[0], 0)
        return _hash(
            {
                "format": RUN_FORMAT,
                "armsmc": __version__,
                "scenario": self.variant_scenario(variant).digest(),
                "wolves": s.wolves,
                "iterations": s.iterations,
                "bounds": s.as_dict()["bounds"],
            }
        )

    def run_tasks(self, backend: str = "auto") -> list[RunTask]:
        """Every run, in the order variant, optimizer, seed."""
        out = []
        for v in self.variants:
            scn, h = self.variant_scenario(v.label), self.settings_hash(v.label)
            for o in self.optimizers:
                for s in self.seeds:
                    out.append(
                        RunTask(v.label, o, s, scn, self.tune_settings(v.label, o, s), h, backend)
                    )
        return out

    def settings_dict(self) -> dict[str, Any]:
        """What must not change when a campaign is continued (``campaign.json``)."""
        return {
            "armsmc_version": __version__,
            "scenario": self.scenario.to_dict(),
            "wolves": self.wolves,
            "iterations": self.iterations,
            "bounds": None if self.bounds is None else {k: list(v) for k, v in self.bounds.items()},
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            **self.settings_dict(),
            "variants": [v.to_dict() for v in self.variants],
            "optimizers": list(self.optimizers),
            "seeds": list(self.seeds),
            "mc": self.mc.as_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CampaignSpec:
        """The inverse of :meth:`to_dict` (``armsmc_version`` is not used)."""
        bounds = d.get("bounds")
        return cls(
            name=d["name"],
            scenario=scenario_from_dict(d["scenario"]),
            optimizers=tuple(d["optimizers"]),
            seeds=tuple(d["seeds"]),
            wolves=d["wolves"],
            iterations=d["iterations"],
            bounds=None if bounds is None else {k: tuple(v) for k, v in bounds.items()},
            variants=tuple(Variant.from_dict(v) for v in d["variants"]),
            mc=MonteCarlo(**{**d["mc"], "each": tuple(map(tuple, d["mc"].get("each", ())))}),
        )
