"""The ``planar-N`` family (and the paper's arm, ``planar-2``) as an arm description, beside
:class:`~armsmc.models.description.ArmDescription`: one interface for every arm.

Both answer the same questions — joints and their names, the parameters by name with
their defaults and their checks, the arm's own torque and velocity limits, friction, a
digest, a C tag, and the CasADi functions ``B``, ``C q̇``, ``G``, ``C`` of ``(x, par)`` —
so no code needs to ask which kind of arm it holds. A planar arm is point masses ``M_i``
at the tips of links ``L_i`` in a vertical plane; its equations are the SymPy closed form
of :mod:`armsmc.models.planar` (:attr:`PlanarArm.closed_form`: the laws add ``C q̇ + G``
as the paper's generated code always has, rather than one Newton–Euler pass).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca

from ..errors import nonnegative, positive
from ..limits import check_physical
from .planar import derive_planar, param_names, state_names
from .symcas import matrix_to_casadi

#: Default tip mass of every link [kg], length of every link [m] and gravity [m/s²] (the
#: paper gives none: our assumption, in every report).
DEFAULT_MASS, DEFAULT_LENGTH, DEFAULT_G = 1.0, 1.0, 9.81


@cache
def planar_functions(n: int) -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
    """CasADi ``B``, ``Cq`` (``C q̇``), ``G`` and ``C`` of the n-link model, each of
    ``(x, par)``; built as :mod:`armsmc.models.paper` builds the paper's."""
    m = derive_planar(n)
    names = state_names(n) + param_names(n)
    X = {k: ca.SX.sym(k) for k in names}
    env = {m.syms[k]: X[k] for k in names}
    args = [ca.vertcat(*(X[k] for k in state_names(n))),
            ca.vertcat(*(X[k] for k in param_names(n)))]  # fmt: skip
    fB = ca.Function("B", args, [matrix_to_casadi(m.B, env)])
    fCq = ca.Function("Cq", args, [matrix_to_casadi(m.Cqdot, env)])
    fG = ca.Function("G", args, [matrix_to_casadi(m.G, env)])
    fC = ca.Function("C", args, [matrix_to_casadi(m.C, env)])
    return fB, fCq, fG, fC


@dataclass(frozen=True)
class PlanarArm:
    """The ``planar-N`` arm (``name`` ``paper`` for the paper's ``planar-2``)."""

    name: str
    n: int

    #: Its equations are a closed form (the laws use ``B``, ``C q̇``, ``G`` directly).
    closed_form = True
    has_friction = False
    coulomb_model = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        return state_names(self.n)[: self.n]

    @property
    def param_names(self) -> tuple[str, ...]:
        """``M1 … Mn, L1 … Ln, g``."""
        return param_names(self.n)

    @property
    def parameters(self) -> dict[str, float]:
        """The defaults: ``Mi = 1 kg``, ``Li = 1 m``, ``g = 9.81 m/s²``."""
        return {
            k: DEFAULT_G if k == "g" else (DEFAULT_MASS if k[0] == "M" else DEFAULT_LENGTH)
            for k in self.param_names
        }

    @property
    def torque_limits(self) -> tuple[float, ...]:
        return (math.inf,) * self.n

    @property
    def velocity_limits(self) -> tuple[float, ...]:
        return (math.inf,) * self.n

    @property
    def joints(self) -> tuple:
        """No joint specifications: a planar arm has no position limits."""
        return ()

    @property
    def digest(self) -> str:
        return self.name

    @property
    def c_tag(self) -> str:
        """A C-identifier-safe tag (empty for the paper's arm: the names it always had)."""
        return "" if self.name == "paper" else self.name.replace("-", "")

    def check_values(self, values, owner: str = "arm") -> dict[str, float]:
        """A full set of values, checked: masses and lengths ``> 0``, ``g >= 0``, each in its
        physical range; in :attr:`param_names` order."""
        out = {}
        for k in self.param_names:
            v = values[k]
            out[k] = nonnegative(owner, k, v) if k == "g" else positive(owner, k, v)
            kind = "gravity" if k == "g" else ("mass" if k[0] == "M" else "length")
            check_physical(kind, f"{owner}.{k}", out[k])
        return out

    def check_positions(self, *args, **kwargs) -> list[str]:
        """No position limits: nothing to report."""
        return []

    def casadi_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        return planar_functions(self.n)[:3]

    def coriolis_function(self) -> ca.Function:
        return planar_functions(self.n)[3]

    def friction_function(self) -> None:
        return None
