"""Control laws as CasADi expressions, one module per controller family (stage 2).

Importing the package registers every family (:mod:`.registry`), so a family is found by
its name wherever :mod:`armsmc.control` is used.
"""

from . import registry  # noqa: F401  (registers the families)
