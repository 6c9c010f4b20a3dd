"""``armsmc export``: a tuned controller as a standalone C99 library with golden vectors.

The pieces, from the bottom:

- :mod:`.emit` writes an SX function as plain C99 (``double`` or ``float``), operation by
  operation, and makes names into identifiers by a whitelist;
- :mod:`.law` takes the closed loop's own law (:func:`armsmc.control.laws.control`) as SX
  functions of a measured state and a reference (:class:`~.law.ExportLaw`);
- :mod:`.golden` evaluates the golden rows with the compiled closed loop;
- :mod:`.render`, :mod:`.testc` and :mod:`.readme` write the files;
- :mod:`.build` puts an export together (:func:`~.build.export`), measures it and writes
  its manifest; :mod:`.check` checks a folder (:func:`~.check.check_export`) with the
  compilers of :mod:`.toolchain`;
- :mod:`.loop` runs the exported law in the closed loop against the double plant
  (``armsmc simulate --controller-precision``).

Examples
--------
>>> from armsmc.control.scenario import PAPER
>>> from armsmc.sim.export import ExportInputs, export, check_export
>>> written, rendered, manifest = export(ExportInputs(PAPER, PAPER.gains), "runs/export/x")
...                                                    # doctest: +SKIP
>>> check_export("runs/export/x").passed                # doctest: +SKIP
True
"""

from __future__ import annotations

from .build import ExportInputs, default_prefix, export, render
from .check import CheckReport, check_export
from .emit import PRECISIONS
from .loop import LoopResult, simulate_exported

__all__ = [
    "PRECISIONS", "CheckReport", "ExportInputs", "LoopResult", "check_export",
    "default_prefix", "export", "render", "simulate_exported",
]  # fmt: skip
