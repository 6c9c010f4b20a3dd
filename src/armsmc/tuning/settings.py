"""The settings of one tuning run (:class:`TuneSettings`, validated on construction) and
the search box (``--bounds`` syntax, the scenario's bounds with overrides)."""

from __future__ import annotations

import math
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..control.registry import controller as controller_entry
from ..control.scenario import CONTROLLERS, Scenario, validate_bounds
from ..errors import ParameterError, check_choice, shorten
from .optimize import METHODS
from .peers import PEER_METHODS
from .polish import GRAD_COST

__all__ = ["OPTIMIZERS", "TuneSettings", "parse_bounds", "tuning_bounds"]

#: Every ``--optimizer``: the paper's two and the peers of :mod:`armsmc.tuning.peers`.
OPTIMIZERS = (*METHODS, *PEER_METHODS)
#: The controller whose gains are tuned.
TUNED_CONTROLLER = "nsmc"
#: Share of the budget that ``--polish`` gives the gradient polish (the rest: GWO/EGWO).
POLISH_SHARE = 0.2


def parse_bounds(text: str) -> dict[str, tuple[float, float]]:
    """Bounds from ``"kp1=1:500,mu=1:3"`` (names of :data:`~armsmc.params.GAIN_NAMES`).

    Only the syntax is checked here; :func:`tuning_bounds` checks names and values.

    Examples
    --------
    >>> parse_bounds("kp1=1:500, mu=1:2.5")
    {'kp1': (1.0, 500.0), 'mu': (1.0, 2.5)}
    """
    out: dict[str, tuple[float, float]] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, rng = item.partition("=")
        name = name.strip()
        lo, sep2, hi = rng.partition(":")
        if not sep or not sep2 or not name:
            raise ParameterError(
                f"--bounds: expected name=lo:hi (e.g. kp1=1:500); got {shorten(item)}"
            )
        try:
            pair = (float(lo), float(hi))
        except ValueError:
            raise ParameterError(
                f"--bounds: {shorten(name, quote=False)} needs two numbers lo:hi; got "
                f"{shorten(rng.strip())}"
            ) from None
        if name in out:
            raise ParameterError(f"--bounds: {shorten(name, quote=False)} is given twice")
        out[name] = pair
    if not out:
        raise ParameterError(f"--bounds: expected name=lo:hi pairs; got {shorten(text)}")
    return out


def tuning_bounds(
    scn: Scenario, overrides: Mapping[str, tuple[float, float]] | None = None
) -> dict[str, tuple[float, float]]:
    """The scenario's bounds with ``overrides`` applied, validated (lo < hi, mu >= 1, ...)."""
    b = scn.bounds_dict
    b.update(overrides or {})
    return validate_bounds(b, scn.n)


def _joints_named(names) -> int:
    """The joint count the gain names imply (the highest ``kp``/``kd`` index, at least 2:
    a box of the paper's names is the paper's arm)."""
    idx = [int(k[2:]) for k in names if k[:2] in ("kp", "kd") and k[2:].isdigit()]
    return max([2, *idx])


@dataclass(frozen=True)
class TuneSettings:
    """Settings of one tuning run (validated on construction).

    Attributes
    ----------
    method : {"egwo", "gwo"}
        The paper's extended GWO (default) or Mirjalili's GWO.
    wolves : int
        Population size, >= 3 (paper: 20).
    iterations : int
        Iterations, >= 1 (paper: 100); a run costs ``wolves * (iterations + 1)`` rollouts.
    seed : int or None
        Seed of the optimizer's generator; None draws a fresh one (recorded in the result).
    emphasis : (float, float, float) or None
        EGWO's ``(alpha_F, beta_F, delta_F)``; None for the method's default.
    bounds : dict or None
        Name → ``(lo, hi)`` for some of :data:`~armsmc.params.GAIN_NAMES`, over the
        scenario's bounds; None for the scenario's.
    polish : bool
        Follow the GWO/EGWO run by bounded L-BFGS-B on the exact gradient
        (:mod:`armsmc.tuning.polish`), from the best wolf. Off: today's run, bit for bit.
    budget : int or None
        Rollout equivalents of the whole run (a gradient costs
        :data:`armsmc.tuning.polish.GRAD_COST`); default ``wolves * (iterations + 1)``, the cost of
        the plain run. With ``polish`` the optimizer gets ``1 − POLISH_SHARE`` of it (its
        iterations are cut to fit) and the polish the rest; without, the budget fixes the
        iterations (``budget // wolves − 1``).
    effort_weight, chattering_weight : float
        Optional terms of the objective (>= 0, default 0): the tuned quantity becomes
        ``J + effort_weight · Σ_j ∫τ_j² dt + chattering_weight · Σ_j TV(τ_j)/T`` (effort in
        N² m² s, chattering the total variation of τ per second, as ``armsmc simulate``
        prints them). Each candidate is then simulated with its torque (one trajectory per
        row, serially), so a run is slower; the exact-gradient polish does not apply.
    max_saturation : float or None
        With a torque limit in the scenario: a candidate whose torque sits on the limit at
        more than this fraction of the samples (any joint) is rejected (its objective is
        ``inf``). None: no constraint.
    controller : str
        The controller whose own gains are tuned (:mod:`armsmc.control.registry`: pd, smc,
        pdsmc, nsmc, ctlqr; default the paper's NSMC). ``bounds`` then name its tuning
        vector; NSMC's box is the scenario's, the others' their registry default.
    """

    method: str = "egwo"
    wolves: int = 20
    iterations: int = 100
    seed: int | None = None
    emphasis: tuple[float, float, float] | None = None
    bounds: Mapping[str, tuple[float, float]] | None = None
    polish: bool = False
    budget: int | None = None
    effort_weight: float = 0.0
    chattering_weight: float = 0.0
    max_saturation: float | None = None
    controller: str = TUNED_CONTROLLER

    def __post_init__(self) -> None:
        check_choice("method", self.method, OPTIMIZERS)
        check_choice("controller", self.controller, CONTROLLERS)
        if self.polish and self.controller != TUNED_CONTROLLER:
            raise ParameterError(
                f"polish needs the exact gradient, which armsmc generates for the NSMC gain "
                f"vector only; got controller {self.controller}"
            )
        if self.method in PEER_METHODS and (self.polish or self.emphasis is not None):
            raise ParameterError(
                f"polish and emphasis are options of gwo/egwo, not of {self.method}"
                + (" (de-polish is DE with its own polish)" if self.polish else "")
            )
        for name, minimum in (("wolves", 3), ("iterations", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
                raise ParameterError(f"{name} must be an integer >= {minimum}; got {v!r}")
            object.__setattr__(self, name, int(v))
        s = self.seed
        if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0):
            raise ParameterError(f"seed must be an integer >= 0 or None; got {s!r}")
        if s is not None:
            object.__setattr__(self, "seed", int(s))
        if self.emphasis is not None:
            try:
                e = tuple(float(v) for v in self.emphasis)
            except (TypeError, ValueError):
                e = ()
            if len(e) != 3 or not all(math.isfinite(v) for v in e):
                raise ParameterError(
                    f"emphasis must be three finite numbers alpha_F,beta_F,delta_F; got "
                    f"{self.emphasis!r}"
                )
            if self.method == "gwo" and e != METHODS["gwo"]:
                raise ParameterError(
                    f"emphasis must be 1,1,1 (or not given) with method gwo; got {self.emphasis!r}"
                )
            object.__setattr__(self, "emphasis", e)
        if self.bounds is not None:
            b = {str(k): (float(v[0]), float(v[1])) for k, v in dict(self.bounds).items()}
            reg = controller_entry(self.controller)
            if self.controller == TUNED_CONTROLLER:
                validate_bounds(b, _joints_named(b))  # names and values; the scenario the rest
            else:
                n = reg.joints_of(b)
                reg.box(n or 1, {k: v for k, v in b.items() if reg.joints_of([k]) is None})
                if n:
                    reg.box(n, b)
            object.__setattr__(self, "bounds", b)
        if not isinstance(self.polish, bool):
            raise ParameterError(f"polish must be True or False; got {self.polish!r}")
        for name in ("effort_weight", "chattering_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < math.inf:
                raise ParameterError(f"{name} must be a finite number >= 0; got {v!r}")
            object.__setattr__(self, name, float(v))
        m = self.max_saturation
        if m is not None:
            if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0 <= m <= 1:
                raise ParameterError(f"max_saturation must be a fraction in [0, 1]; got {m!r}")
            object.__setattr__(self, "max_saturation", float(m))
        if self.polish and self.has_costs:
            raise ParameterError(
                "polish needs the exact gradient of J, which the effort, chattering and "
                "saturation terms do not have; drop --polish or the cost terms"
            )
        if self.budget is not None:
            b = self.budget
            least = 2 * self.wolves + (math.ceil(GRAD_COST) if self.polish else 0)
            if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or b < least:
                raise ParameterError(
                    f"budget must be an integer >= {least} (two populations of {self.wolves}"
                    f"{' and one gradient' if self.polish else ''}); got {b!r}"
                )
            object.__setattr__(self, "budget", int(b))

    @property
    def has_costs(self) -> bool:
        """Whether the objective has terms beyond the tracking J (see the attributes)."""
        return bool(self.effort_weight or self.chattering_weight) or (
            self.max_saturation is not None
        )

    @property
    def total_budget(self) -> int:
        """Rollout equivalents of the whole run."""
        return self.budget if self.budget is not None else self.wolves * (self.iterations + 1)

    @property
    def optimizer_iterations(self) -> int:
        """Iterations of GWO/EGWO under the budget (see ``budget``)."""
        if self.budget is None and not self.polish:
            return self.iterations
        B = self.total_budget
        share = B - max(POLISH_SHARE * B, math.ceil(GRAD_COST)) if self.polish else B
        return max(1, int(share // self.wolves) - 1)

    @property
    def polish_budget(self) -> float:
        """Rollout equivalents left for the polish (0 without it)."""
        if not self.polish:
            return 0.0
        return float(self.total_budget - self.wolves * (self.optimizer_iterations + 1))

    def check_memory(self, scn: Scenario) -> float:
        """Refuse (one line, :class:`armsmc.limits.LimitError`) a run whose population,
        iterations and rollout inputs need more memory than is available
        (:func:`armsmc.limits.population_bytes`, :func:`~armsmc.limits.rollout_input_bytes`),
        before the population is drawn; returns the estimate in bytes."""
        from .. import limits

        names = (
            scn.gain_names
            if self.controller == TUNED_CONTROLLER
            else controller_entry(self.controller).tuning_names(scn.n)
        )
        need = limits.population_bytes(
            self.wolves, len(names), scn.n, self.optimizer_iterations
        ) + limits.rollout_input_bytes(scn.n_steps, scn.n)
        return limits.check_memory(
            f"tuning {self.wolves} wolves x {self.optimizer_iterations} iterations of "
            f"{scn.n_steps} steps",
            need,
            reduce="a smaller --wolves, --iterations or --budget",
        )

    def resolve(self, scn: Scenario) -> TuneSettings:
        """A copy with the seed drawn (if None), the default emphasis and the bounds of
        every gain (2n + 3 for n joints)."""
        if self.controller == TUNED_CONTROLLER:
            box = tuning_bounds(scn, self.bounds)
        else:
            box = controller_entry(self.controller).box(scn.n, self.bounds)
        return replace(
            self,
            seed=secrets.randbelow(2**32) if self.seed is None else self.seed,
            emphasis=self.emphasis or METHODS.get(self.method),
            bounds=box,
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (``bounds`` as name → ``[lo, hi]``); ``polish`` and ``budget`` only
        when used (so a plain run's settings, and their hash, are today's)."""
        d = {
            "method": self.method,
            "wolves": self.wolves,
            "iterations": self.iterations,
            "seed": self.seed,
            "emphasis": None if self.emphasis is None else list(self.emphasis),
            "bounds": None
            if self.bounds is None
            else {k: [float(v[0]), float(v[1])] for k, v in self.bounds.items()},
        }
        if self.polish:
            d["polish"] = True
        if self.budget is not None:
            d["budget"] = self.budget
        if self.controller != TUNED_CONTROLLER:
            d["controller"] = self.controller
        if self.has_costs:
            d["costs"] = {
                "effort_weight": self.effort_weight,
                "chattering_weight": self.chattering_weight,
                "max_saturation": self.max_saturation,
            }
        return d

    @property
    def bounds_array(self) -> list[tuple[float, float]]:
        """The bounds in the order of the tuning vector (after :meth:`resolve`)."""
        names = self.tuning_names
        if self.bounds is None or set(self.bounds) != set(names):
            raise ParameterError("bounds are not resolved: call TuneSettings.resolve(scn)")
        return [tuple(self.bounds[n]) for n in names]  # type: ignore[misc]

    @property
    def joints(self) -> int:
        """The joint count of the resolved box (1 for CT/LQR's shared weights)."""
        if self.bounds is None:
            raise ParameterError("bounds are not resolved: call TuneSettings.resolve(scn)")
        return controller_entry(self.controller).joints_of(self.bounds) or 1

    @property
    def tuning_names(self) -> tuple[str, ...]:
        """The names of the tuned vector, in order (after :meth:`resolve`)."""
        return controller_entry(self.controller).tuning_names(self.joints)
