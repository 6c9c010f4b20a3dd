"""A payload attached to the tip of a described arm: a rigid body with its own mass, centre
of mass and inertia, its mass the parameter ``m_payload``.

``[payload]`` in a scenario file (``mass``, ``com``, ``inertia``, ``applies_to``) or
``arm_key(..., payload=Payload(...))`` makes another arm: the description of
:func:`attach` carries the payload, whose mass is a parameter (:data:`PARAM`, default the
given mass) like every other, so it can differ between the controller's model and the plant
(``--plant-param m_payload=…``), be perturbed by a Monte Carlo sweep or bounded in a region
file. ``com`` and ``inertia`` (about the payload's centre of mass) are given in the tip's
frame — a URDF's ``tip`` link (``tool0`` of the UR5), an arm file's last link — and are
moved into the last moving link's frame; the inertia scales with ``m_payload`` (the shape is
fixed: ``m_payload = 0`` is no payload at all).

The last link and the payload are one rigid body (:func:`combine`, exact: masses and first
moments add, inertias add about the common centre of mass by the parallel-axis theorem), so
every derivation of :mod:`armsmc.models.chain` takes it as it takes any link; the SymPy closed
form (:mod:`armsmc.models.rigid`) adds the payload's energies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ParameterError, shorten
from ..limits import check_physical
from .chain import Link

#: The payload's mass parameter.
PARAM = "m_payload"
#: Where a ``[payload]`` acts: the controller's model and the plant, the plant only (an
#: unknown payload), the model only.
APPLIES_TO = ("both", "plant", "model")


def _floats(where: str, v, n: int) -> tuple[float, ...]:
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ParameterError(f"{where} must be {n} numbers; got {shorten(v)}") from None
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise ParameterError(f"{where} must be {n} finite numbers; got {shorten(v)}")
    return out


@dataclass(frozen=True)
class Payload:
    """A payload as given: ``mass`` [kg, > 0], ``com`` [m] and ``inertia`` [kg m², 3×3
    about the centre of mass, at ``mass``], both in the tip's frame."""

    mass: float
    com: tuple = (0.0, 0.0, 0.0)
    inertia: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        (m,) = _floats("payload.mass", [self.mass], 1)
        if not m > 0:
            raise ParameterError(f"payload.mass must be > 0 kg; got {m:g}")
        check_physical("mass", "payload.mass", m)
        com = _floats("payload.com", self.com, 3)
        rows = list(self.inertia) if isinstance(self.inertia, (list, tuple)) else []
        if len(rows) != 3:
            raise ParameterError(
                f"payload.inertia must be 3 rows of 3; got {shorten(self.inertia)}"
            )
        inertia = tuple(_floats(f"payload.inertia[{i}]", r, 3) for i, r in enumerate(rows))
        try:
            Link(m, com, inertia, name="payload")  # symmetric, positive, triangle inequality
        except ParameterError as exc:
            raise ParameterError(str(exc).replace("payload:", "payload.inertia:", 1)) from None
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)

    def text(self) -> str:
        """Its numbers as the arm key writes them: ``mass,cx,cy,cz,ixx,ixy,ixz,iyy,iyz,izz``."""
        I = self.inertia  # noqa: E741
        vals = (self.mass, *self.com, I[0][0], I[0][1], I[0][2], I[1][1], I[1][2], I[2][2])
        return ",".join(repr(float(v)) for v in vals)

    @classmethod
    def from_text(cls, text: str) -> Payload:
        """The inverse of :meth:`text`."""
        v = _floats("payload", text.split(","), 10)
        inertia = ((v[4], v[5], v[6]), (v[5], v[7], v[8]), (v[6], v[8], v[9]))
        return cls(v[0], v[1:4], inertia)

    def in_link(self, tip_frame) -> tuple[tuple[float, ...], tuple[tuple[float, ...], ...]]:
        """``(com, inertia per kg)`` in the last moving link's frame, the tip's pose there
        being ``tip_frame`` (a 4×4 transform; ``None``: the link's own frame)."""
        T = np.eye(4) if tip_frame is None else np.asarray(tip_frame, float)
        R, p = T[:3, :3], T[:3, 3]
        com = R @ np.asarray(self.com) + p
        J = R @ (np.asarray(self.inertia) / self.mass) @ R.T
        J = 0.5 * (J + J.T)
        return tuple(float(x) for x in com), tuple(tuple(float(x) for x in r) for r in J)


def _safe(m):
    """``m``, or 1 where it is not positive (a massless body has no centre of mass)."""
    if isinstance(m, (ca.SX, ca.MX)):
        return ca.if_else(m > 0, m, 1.0)
    return m if m > 0 else 1.0


def combine(m_l, c_l, I_l, m_p, c_p, J_p):
    """The rigid body of a link ``(m_l, c_l, I_l)`` and a payload of mass ``m_p`` at ``c_p``
    with inertia ``m_p J_p`` (about its centre of mass), all in the link's frame; numbers or
    SX. Returns ``(mass, com, inertia about the com)``."""
    m = m_l + m_p
    c = [(m_l * c_l[k] + m_p * c_p[k]) / _safe(m) for k in range(3)]
    dl = [c_l[k] - c[k] for k in range(3)]
    dp = [c_p[k] - c[k] for k in range(3)]
    nl, np_ = sum(x * x for x in dl), sum(x * x for x in dp)
    inertia = tuple(
        tuple(
            I_l[a][b] + m_p * J_p[a][b]
            + m_l * ((nl if a == b else 0.0) - dl[a] * dl[b])
            + m_p * ((np_ if a == b else 0.0) - dp[a] * dp[b])
            for b in range(3)
        )
        for a in range(3)
    )  # fmt: skip
    return m, tuple(c), inertia


__all__ = ["APPLIES_TO", "PARAM", "Payload", "combine"]
