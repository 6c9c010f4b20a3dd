"""Arm descriptions and their equations of motion (SymPy, and the translation to CasADi).

- :mod:`~armsmc.models.planar`: the ``planar-N`` family (point masses at the link tips, a
  vertical plane) derived by Euler–Lagrange for N = 1 … 6;
- :mod:`~armsmc.models.paper`: the paper's arm (``planar-2``), its Appendix A check and the
  export to ``symbolic/``;
- :mod:`~armsmc.models.arm`: :func:`load_arm`, an arm at parameter values with NumPy
  evaluations and the CasADi functions behind them;
- :mod:`~armsmc.models.symcas`: the SymPy → CasADi translation (no string evaluation).
"""

from .arm import ARM_NAMES, Arm, default_parameters, load_arm
from .planar import PlanarModel, derive_planar

__all__ = ["ARM_NAMES", "Arm", "PlanarModel", "default_parameters", "derive_planar", "load_arm"]
