"""SMC: ``s = ė + λ e`` on the sliding law (:mod:`.sliding`, ``kp = λ``, ``kd = 1``,
``γ = 0``, ``μ = 1``); per-joint ``lam_i`` and the shared ``Ks`` (section 6's preset:
λ 0.1, Ks 10)."""

from __future__ import annotations

from .family import Family, Param
from .nsmc import KS
from .pdsmc import _check_legacy
from .sliding import LAW

LAM = Param("lam", True, 0.1, (0.1, 50.0))


class SMC(Family):
    def law_vector(self, values, n: int) -> list[float]:
        per = [v for i in range(1, n + 1) for v in (values[f"lam{i}"], 1.0)]  # kp = λ, kd = 1
        return [*per, values["Ks"], 0.0, 1.0]

    def legacy(self, values, n: int) -> dict:
        _check_legacy(
            self.name, values, gamma=0.0, mu=1.0, **{f"kd{i}": 1.0 for i in range(1, n + 1)}
        )
        out = {f"lam{i}": values[f"kp{i}"] for i in range(1, n + 1) if f"kp{i}" in values}
        if "Ks" in values:
            out["Ks"] = values["Ks"]
        return out


FAMILY = SMC("smc", "SMC, s = ė + λ e", LAW, (LAM, KS))
