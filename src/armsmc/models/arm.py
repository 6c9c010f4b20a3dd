"""Arms by name: the :class:`Arm` object and :func:`load_arm`.

An :class:`Arm` is a model (:mod:`armsmc.models.planar`) together with parameter values.
It evaluates ``B(q)``, ``C(q, q̇)``, ``C(q, q̇) q̇ + G(q)`` and ``G(q)`` with NumPy at those
values, and hands out the CasADi functions behind them, which take the state
``x = (q1 … qn, dq1 … dqn)`` and the parameter vector in :attr:`Arm.param_names` order.

Names: ``paper`` (the paper's arm, which is ``planar-2``) and ``planar-N`` for N = 1 … 6.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ..errors import ParameterError, closest, shorten
from .planar import N_MAX, PlanarModel, derive_planar, param_names, state_names
from .symcas import matrix_to_casadi

#: Every arm name :func:`load_arm` accepts.
ARM_NAMES = ("paper", *(f"planar-{k}" for k in range(1, N_MAX + 1)))

#: Default tip mass of every link [kg], length of every link [m] and gravity [m/s²].
DEFAULT_MASS, DEFAULT_LENGTH, DEFAULT_G = 1.0, 1.0, 9.81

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


def _check_value(arm: str, name: str, value: object) -> float:
    """A parameter value: finite real, ``> 0`` for masses and lengths, ``>= 0`` for ``g``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"arm {arm}: {name} must be a real number; got {shorten(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"arm {arm}: {name} must be finite; got {shorten(value)}")
    if name == "g":
        if v < 0.0:
            raise ParameterError(f"arm {arm}: g must be >= 0; got {shorten(value)}")
    elif v <= 0.0:
        raise ParameterError(f"arm {arm}: {name} must be > 0; got {shorten(value)}")
    return v


def _joint_count(name: object) -> int | None:
    """The joint count of an arm name of :data:`ARM_NAMES`, else ``None``."""
    if name == "paper":
        return 2
    match = _PLANAR.fullmatch(name) if isinstance(name, str) else None
    if match is None or not 1 <= int(match.group(1)) <= N_MAX:
        return None
    return int(match.group(1))


@cache
def _functions(n: int) -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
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
class Arm:
    """An arm model at given parameter values (immutable; see :meth:`with_parameters`).

    Attributes
    ----------
    name : str
        ``"paper"`` or ``"planar-N"``.
    n : int
        Number of joints.
    values : tuple of float
        Parameter values in :attr:`param_names` order (use :attr:`parameters`).
    """

    name: str
    n: int
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if _joint_count(self.name) != self.n:
            raise ParameterError(f"not an arm name with {self.n} joints: {shorten(self.name)}")
        names = param_names(self.n)
        if not isinstance(self.values, tuple) or len(self.values) != len(names):
            raise ParameterError(
                f"arm {self.name} takes {len(names)} parameter values ({', '.join(names)}); "
                f"got {shorten(self.values)}"
            )
        vals = tuple(_check_value(self.name, k, v) for k, v in zip(names, self.values, strict=True))
        object.__setattr__(self, "values", vals)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``("q1", …, "qn")``."""
        return state_names(self.n)[: self.n]

    @property
    def state_names(self) -> tuple[str, ...]:
        """``("q1", …, "qn", "dq1", …, "dqn")``: the order of the CasADi ``x``."""
        return state_names(self.n)

    @property
    def param_names(self) -> tuple[str, ...]:
        """``("M1", …, "Mn", "L1", …, "Ln", "g")``: the order of the CasADi ``par``."""
        return param_names(self.n)

    @property
    def parameters(self) -> dict[str, float]:
        """Parameter name → value (a fresh dict)."""
        return dict(zip(self.param_names, self.values, strict=True))

    def param_vector(self) -> np.ndarray:
        """The parameter values as a float array in :attr:`param_names` order."""
        return np.array(self.values, dtype=float)

    def model(self) -> PlanarModel:
        """The SymPy equations of motion (:func:`armsmc.models.planar.derive_planar`)."""
        return derive_planar(self.n)

    def with_parameters(self, **changes: float) -> Arm:
        """A copy with some parameters changed.

        Raises
        ------
        ParameterError
            An unknown name (with the closest known one), a non-finite or non-real value,
            a mass or length ``<= 0`` or ``g < 0``.
        """
        vals = self.parameters
        for key, value in changes.items():
            if key not in vals:
                raise ParameterError(
                    f"arm {self.name} has no parameter {shorten(key)}; its parameters are "
                    f"{', '.join(self.param_names)}{closest(key, self.param_names)}"
                )
            vals[key] = _check_value(self.name, key, value)
        return Arm(self.name, self.n, tuple(vals[k] for k in self.param_names))

    def casadi_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """CasADi ``(B, Cq, G)``, each ``f(x, par)`` with ``x = (q, q̇)`` of length 2n and
        ``par`` in :attr:`param_names` order; ``Cq`` is ``C(q, q̇) q̇``. For the paper's arm
        these are the graphs of the paper module's derivation (the tests compare them)."""
        fB, fCq, fG, _ = _functions(self.n)
        return fB, fCq, fG

    def coriolis_function(self) -> ca.Function:
        """CasADi ``C(x, par)``: the n×n Christoffel matrix."""
        return _functions(self.n)[3]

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
        """``B(q)``, an n×n array."""
        return self._eval(_functions(self.n)[0], q, None)

    def coriolis(self, q: object, dq: object) -> np.ndarray:
        """``C(q, q̇)``, the n×n Christoffel matrix."""
        return self._eval(_functions(self.n)[3], q, dq)

    def gravity(self, q: object) -> np.ndarray:
        """``G(q)``, length n."""
        return self._eval(_functions(self.n)[2], q, None)[:, 0]

    def bias(self, q: object, dq: object) -> np.ndarray:
        """``C(q, q̇) q̇ + G(q)`` (no friction), length n."""
        fB, fCq, fG, _ = _functions(self.n)
        return self._eval(fCq, q, dq)[:, 0] + self._eval(fG, q, None)[:, 0]

    def friction(self, dq: object) -> np.ndarray:
        """Joint friction torques: zero for the point-mass planar arms (length n)."""
        return np.zeros_like(self._vec("dq", dq))


def load_arm(name_or_path: str | os.PathLike, tip: str | None = None) -> Arm:
    """An arm by name, at its default parameters.

    Names: ``"paper"`` (the paper's 2-link arm) and ``"planar-N"``, N = 1 … 6. Defaults:
    every tip mass ``Mi = 1 kg``, every length ``Li = 1 m``, ``g = 9.81 m/s²`` — the paper
    gives no values, these are the paper arm's assumed ones extended link by link, so that
    ``planar-2`` and ``paper`` are the same arm. Change them with
    :meth:`Arm.with_parameters`.

    Parameters
    ----------
    name_or_path : str or path
        An arm name (arm files come in a later version).
    tip : str, optional
        Reserved for URDF files (the last link); must be ``None`` for a named arm.

    Raises
    ------
    ParameterError
        An unknown name (one line listing the allowed names), a path to a file, or ``tip``
        given for a named arm.

    Examples
    --------
    >>> arm = load_arm("planar-3")
    >>> arm.n, arm.joint_names
    (3, ('q1', 'q2', 'q3'))
    """
    allowed = "paper, planar-1 … planar-6"
    if isinstance(name_or_path, os.PathLike) or (
        isinstance(name_or_path, str) and name_or_path not in ARM_NAMES
        and os.path.exists(name_or_path)
    ):  # fmt: skip
        raise ParameterError(
            f"arm files are not supported yet: {shorten(os.fspath(name_or_path))}; "
            f"allowed arms: {allowed}"
        )
    if not isinstance(name_or_path, str):
        raise ParameterError(f"arm must be a name ({allowed}); got {shorten(name_or_path)}")
    name = name_or_path
    n = _joint_count(name)
    if n is None:
        raise ParameterError(
            f"unknown arm {shorten(name)}; allowed: {allowed}{closest(name, ARM_NAMES)}"
        )
    if tip is not None:
        raise ParameterError(
            f"tip applies to URDF arm files only; got tip={shorten(tip)} for arm {name}"
        )
    return Arm(name, n, tuple(default_parameters(n).values()))


__all__ = ["ARM_NAMES", "Arm", "default_parameters", "load_arm"]
