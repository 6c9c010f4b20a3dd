"""Settings as frozen, validated dataclasses.

Each dataclass checks its fields in ``__post_init__`` and raises
:class:`armsmc.errors.ParameterError` naming the field, what is allowed and what was given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from .errors import ParameterError


def _real(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a float, or raise naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{owner}.{name} must be a real number; got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{owner}.{name} must be finite; got {value!r}")
    return value


def positive(owner: str, name: str, value: object) -> float:
    """Validate a finite, strictly positive real number."""
    v = _real(owner, name, value)
    if v <= 0.0:
        raise ParameterError(f"{owner}.{name} must be > 0; got {value!r}")
    return v


def nonnegative(owner: str, name: str, value: object) -> float:
    """Validate a finite real number >= 0."""
    v = _real(owner, name, value)
    if v < 0.0:
        raise ParameterError(f"{owner}.{name} must be >= 0; got {value!r}")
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
