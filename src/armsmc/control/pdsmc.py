"""PDSMC (eq. 6): the PD sliding surface ``s = k_p e + k_d ė`` on the sliding law
(:mod:`.sliding`, ``γ = 0``, ``μ = 1``); per-joint ``kp_i, kd_i`` and the shared ``Ks``
(section 6's preset: 200, 30, Ks 10)."""

from __future__ import annotations

from .family import Family
from .nsmc import KD, KP, KS
from .sliding import LAW


class PDSMC(Family):
    def law_vector(self, values, n: int) -> list[float]:
        return [*(values[k] for k in self.gain_names(n)), 0.0, 1.0]  # γ = 0, μ = 1

    def legacy(self, values, n: int) -> dict:
        _check_legacy(self.name, values, gamma=0.0, mu=1.0)
        return super().legacy(values, n)


def _check_legacy(name: str, values, **fixed) -> None:
    """A 0.1 record of a sliding family holds the compiled vector: its fixed entries must
    be the family's."""
    from ..errors import ParameterError

    for k, v in fixed.items():
        if k in values and float(values[k]) != v:
            raise ParameterError(f"{name} gains have {k} = {v:g}; the record has {values[k]!r}")


FAMILY = PDSMC("pdsmc", "PD sliding surface, s = kp e + kd ė (eq. 6)", LAW, (KP, KD, KS))
