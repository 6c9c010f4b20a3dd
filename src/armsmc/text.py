"""Number formatting shared by every page and every sentence armsmc writes (one place, so
reports, verdicts and progress lines agree); below every stage, so results can word their
own reasons without importing the renderers.

:func:`num` is the one formatter; the reports differ only in the digits they show and in
how they spell a missing or infinite value, which are its arguments.

>>> num(3.14159), num(None), num(float("inf")), num(float("-inf"), neg_inf="-∞")
('3.142', '—', '∞', '-∞')
>>> num(1234.5, spec=".3g"), num(float("nan"))
('1.23e+03', '—')
"""

from __future__ import annotations

import math
from typing import Any

#: How a missing value (None, NaN) is written.
MISSING = "—"


def num(
    x: Any,
    digits: int = 4,
    *,
    spec: str | None = None,
    nan: str = MISSING,
    inf: str = "∞",
    neg_inf: str = "−∞",
) -> str:
    """``x`` for a Markdown table: ``format(x, spec)`` (default ``.{digits}g``), ``—`` for
    None, ``nan`` for NaN, ``inf``/``neg_inf`` for ±∞; a string is returned unchanged."""
    if x is None:
        return MISSING
    if isinstance(x, str):
        return x
    v = float(x)
    if math.isnan(v):
        return nan
    if math.isinf(v):
        return inf if v > 0 else neg_inf
    return format(x if spec is not None else v, spec or f".{digits}g")


def finite_or_none(x: Any) -> float | None:
    """``float(x)``, or None when it is None or not finite (JSON has no inf/NaN)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None
