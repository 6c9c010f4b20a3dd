"""Integrators of the closed loop, as objects: what codegen's step, the region check's
sampled-data map and the reference run share.

:class:`RK4` is the fixed-step method of every compiled rollout (and of the region check's
one-step map); :class:`CVODES` the variable-step reference run
(:mod:`armsmc.sim.cvodes`). Each is named by :attr:`Integrator.name`, which is part of
the build key of a compiled library (:class:`armsmc.sim.codegen.BuildKey`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..errors import check_choice

#: A right-hand side of the integrator: ``f(y, t) -> [ẏ, *extra]`` (the extra outputs are
#: each stage's values the caller wants to check, e.g. the torque before the limit).
RHS = Callable[[ca.SX, ca.SX], list]


@dataclass(frozen=True)
class Integrator:
    """A one-step method."""

    name: str
    order: int
    summary: str

    def step(self, f: RHS, y: ca.SX, t: ca.SX, dt: ca.SX) -> tuple[ca.SX, list[list]]:
        """``(y(t + dt), the outputs of f at every stage)``."""
        raise NotImplementedError


@dataclass(frozen=True)
class RK4(Integrator):
    """Classic fourth-order Runge–Kutta, fixed step: ``y+ = y + dt/6 (k1 + 2k2 + 2k3 + k4)``,
    stages at ``t``, ``t + dt/2`` (twice) and ``t + dt``. Stable on the negative real axis
    for ``|λ dt| <= 2.785``."""

    name: str = "rk4"
    order: int = 4
    summary: str = "classic RK4, fixed step"
    #: Stability limit on the negative real axis.
    limit: float = 2.785

    def step(self, f: RHS, y: ca.SX, t: ca.SX, dt: ca.SX) -> tuple[ca.SX, list[list]]:
        k1 = f(y, t)
        k2 = f(y + dt / 2 * k1[0], t + dt / 2)
        k3 = f(y + dt / 2 * k2[0], t + dt / 2)
        k4 = f(y + dt * k3[0], t + dt)
        return y + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), [k1, k2, k3, k4]


@dataclass(frozen=True)
class CVODES(Integrator):
    """SUNDIALS' CVODES (BDF, variable step, through ``casadi.integrator``): the reference
    run of a stiff closed loop, between the fixed-step samples (:mod:`armsmc.sim.cvodes`)."""

    name: str = "cvodes"
    order: int = 5
    summary: str = "CVODES (BDF, variable step), the reference run"

    def step(self, f, y, t, dt):  # pragma: no cover - not a fixed-step method
        raise NotImplementedError("CVODES integrates between samples, it has no symbolic step")

    def interval(self, name: str, ode: dict, dt: float, options: dict) -> ca.Function:
        """``casadi.integrator`` over one interval of length ``dt`` for ``ode``
        (``x``, ``p``, ``ode`` and optionally ``t``)."""
        return ca.integrator(name, "cvodes", ode, 0.0, dt, options)


#: Every integrator by name; the fixed-step ones run in the compiled loop.
INTEGRATORS: dict[str, Integrator] = {"rk4": RK4(), "cvodes": CVODES()}
#: The fixed-step integrators (:attr:`armsmc.params.Numerics.integrator`).
FIXED_STEP = ("rk4",)


def integrator(name: str) -> Integrator:
    """The integrator called ``name``."""
    return INTEGRATORS[check_choice("integrator", name, list(INTEGRATORS))]
