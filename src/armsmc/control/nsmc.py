"""The paper's NSMC (eq. 14): ``s = K_e e + K_v ė + γ sig(e)^μ`` on the sliding law
(:mod:`.sliding`), per-joint ``kp_i, kd_i`` and the shared ``Ks, γ, μ``.

The default gains are section 6's (kp 200, kd 30, Ks 10, γ 800, μ 5, per joint), the
presets ``nsmc-gwo`` and ``nsmc-egwo`` Table 1's; the default box (our assumption) contains
Table 1: ``kp ∈ [1, 500]``, ``kd ∈ [1, 50]``, ``Ks ∈ [0.1, 50]``, ``γ ∈ [0, 1000]``,
``μ ∈ [1, 5]``. ``μ >= 1``: for ``μ < 1`` the equivalent control is singular at ``e = 0``.
"""

from __future__ import annotations

from .family import Family, Param
from .sliding import LAW

KP = Param("kp", True, 200.0, (1.0, 500.0))
KD = Param("kd", True, 30.0, (1.0, 50.0))
KS = Param("Ks", False, 10.0, (0.1, 50.0))
GAMMA = Param("gamma", False, 800.0, (0.0, 1000.0), rule="nonnegative")
MU = Param(
    "mu", False, 5.0, (1.0, 5.0), rule="atleast1",
    why="for mu < 1 the equivalent control is singular at e = 0",
)  # fmt: skip

#: Table 1 of the paper (GWO and EGWO rows).
TABLE1 = {
    "nsmc-gwo": dict(kp1=325.4975, kd1=11.7131, kp2=323.9779, kd2=18.4774, Ks=5.3635,
                     gamma=876.8679, mu=1.0410),
    "nsmc-egwo": dict(kp1=345.1600, kd1=10.0639, kp2=353.9430, kd2=10.7992, Ks=5.1602,
                      gamma=821.2728, mu=1.0031),
}  # fmt: skip

FAMILY = Family(
    "nsmc",
    "the paper's NSMC, s = kp e + kd ė + γ sig(e)^μ",
    LAW,
    (KP, KD, KS, GAMMA, MU),
    presets_n2=TABLE1,
)
