"""Reference trajectories from a table: a CSV file ``t,q1,…,qn`` interpolated by a spline.

``[reference] file = "traj.csv"`` in a scenario file (a path relative to the scenario file,
as ``[arm] model`` is) reads the table with :func:`read_table`: a header ``t,q1,…,qn``, one
row per time, the times strictly increasing, every number finite. The positions are
interpolated joint by joint with :func:`scipy.interpolate.make_interp_spline`
(``interpolation = "cubic"``, the default, or ``"quintic"``; not-a-knot end conditions),
whose pieces are polynomials: ``q_d`` is twice (cubic) or four times (quintic)
continuously differentiable, and its derivatives ``q̇_d``, ``q̈_d`` are those of the
polynomials, exact, taken by CasADi like those of an expression.

The spline goes into the compiled step as a constant table: :meth:`Table.sx` picks the
coefficients of the piece that holds ``t`` from the table's numbers (``Σ_i [t in piece i]
c_i``, exact) and evaluates that one polynomial by Horner's rule; before the first break
and after the last the end pieces continue.
No text of the file reaches generated C: a reference from a table is known by
:class:`TableColumn`, whose text is ``table:<digest>:q<j>`` — the SHA-256 of the table's
numbers and interpolation names it, in the library's header and in the scenario's
identity — and the recorded scenario stores the file's path and that digest
(:meth:`Table.record`), so a replay reads the file again and refuses it if it changed.

Every piece costs a few instructions of the step, per joint and evaluation (a table of
``m`` rows makes the step ``O(m)`` longer, and its compilation with it): at most
:data:`MAX_ROWS` rows (resample a longer trajectory).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from .errors import ConfigError

#: Interpolations of a table and the degree of their pieces.
INTERPOLATIONS = {"cubic": 3, "quintic": 5}
#: Most rows of a table (each piece adds instructions to the compiled step).
MAX_ROWS = 1000
#: Largest table file read [bytes].
MAX_BYTES = 4_000_000


@dataclass(frozen=True, eq=False)
class Table:
    """A reference table: sample times ``t`` (strictly increasing), the positions ``q``
    (one tuple per joint) and the interpolation (:data:`INTERPOLATIONS`); ``path`` is the
    file it was read from (recorded, not part of :attr:`digest`)."""

    t: tuple[float, ...]
    q: tuple[tuple[float, ...], ...]
    interpolation: str = "cubic"
    path: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        where = f"reference file {self.path}" if self.path else "reference table"
        try:
            object.__setattr__(self, "t", tuple(float(v) for v in self.t))
            object.__setattr__(self, "q", tuple(tuple(float(v) for v in c) for c in self.q))
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: times and positions must be numbers") from None
        if self.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f"reference.interpolation must be one of {', '.join(INTERPOLATIONS)}; "
                f"got {self.interpolation!r}"
            )
        k = INTERPOLATIONS[self.interpolation]
        t = np.asarray(self.t, float)
        if len(t) < k + 1:
            raise ConfigError(
                f"{where} has {len(t)} rows; {self.interpolation} interpolation needs at least "
                f"{k + 1}"
            )
        if len(t) > MAX_ROWS:
            raise ConfigError(
                f"{where} has {len(t)} rows; at most {MAX_ROWS} (each row adds to the compiled "
                "step: resample the trajectory)"
            )
        if not np.all(np.diff(t) > 0):
            i = int(np.argmax(~(np.diff(t) > 0)))
            a, b = float(t[i]), float(t[i + 1])
            raise ConfigError(f"{where}: the times must increase strictly; t = {b!r} follows {a!r}")
        if not self.q or any(len(c) != len(t) for c in self.q):
            raise ConfigError(f"{where}: every joint needs one position per row")
        if not all(math.isfinite(v) for v in (*self.t, *(v for c in self.q for v in c))):
            raise ConfigError(f"{where}: times and positions must be finite")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.q)

    @property
    def span(self) -> tuple[float, float]:
        """The first and last time of the table [s]."""
        return self.t[0], self.t[-1]

    @cached_property
    def digest(self) -> str:
        """SHA-256 (hex) of the numbers and the interpolation (the table's identity)."""
        blob = json.dumps({"t": list(self.t), "q": [list(c) for c in self.q],
                           "interpolation": self.interpolation})  # fmt: skip
        return hashlib.sha256(blob.encode()).hexdigest()

    def columns(self) -> tuple[TableColumn, ...]:
        """One reference per joint (:class:`TableColumn`)."""
        return tuple(TableColumn(self, j) for j in range(self.n))

    def record(self) -> dict:
        """The ``[reference]`` table of a recorded scenario (file, digest, interpolation)."""
        return {"file": self.path, "sha256": self.digest, "interpolation": self.interpolation}

    @cached_property
    def pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """``(breaks, coefficients)`` of the spline: ``breaks`` (m + 1,), ``coefficients``
        (degree + 1, m, joints), highest power first (:class:`scipy.interpolate.PPoly`)."""
        from scipy.interpolate import PPoly, make_interp_spline

        k = INTERPOLATIONS[self.interpolation]
        t = np.asarray(self.t)
        pps = [PPoly.from_spline(make_interp_spline(t, np.asarray(c), k=k)) for c in self.q]
        x = pps[0].x  # the knots, the same for every joint (the same times and degree)
        keep = np.flatnonzero(np.diff(x) > 0)  # from_spline repeats the end knots
        breaks = np.concatenate([x[keep], x[keep[-1] + 1 : keep[-1] + 2]])
        return breaks, np.stack([pp.c[:, keep] for pp in pps], axis=-1)

    def sx(self, t: ca.SX) -> list[ca.SX]:
        """``q_d`` of every joint as SX in ``t``: the coefficients and the break of the
        piece that holds ``t`` picked by comparisons (``Σ_i [t in piece i] c_i``: exact, the
        other pieces add zeros), then one polynomial in ``t − t_i`` per joint, evaluated by
        Horner's rule. Its derivatives (CasADi's, through the polynomial: the selection
        does not move with ``t``) are the piece's."""
        x, c = self.pieces
        m = len(x) - 1
        ge = [None, *(float(x[i]) <= t for i in range(1, m))]  # t at or past break i
        sel = []
        for i in range(m):
            lo = ge[i]
            hi = None if i == m - 1 else t < float(x[i + 1])
            sel.append(lo if hi is None else hi if lo is None else ca.logic_and(lo, hi))

        def pick(values) -> ca.SX:
            if m == 1:
                return ca.SX(float(values[0]))
            out = ca.SX(0)
            for i, v in enumerate(values):
                out = out + ca.if_else(sel[i], float(v), 0.0)
            return out

        u = t - pick(x[:-1])
        out = []
        for j in range(self.n):
            p = pick(c[0, :, j])
            for row in c[1:, :, j]:
                p = p * u + pick(row)
            out.append(p)
        return out

    def evaluate(self, times, nu: int = 0) -> np.ndarray:
        """The spline's ``nu``-th derivative at ``times``, shape (len(times), joints) — the
        values :meth:`sx` gives (SciPy's evaluation, for tests and reports)."""
        from scipy.interpolate import PPoly

        x, c = self.pieces
        return PPoly(c, x, extrapolate=True).derivative(nu)(np.asarray(times, float))


class TableColumn(str):
    """Joint ``joint`` of a :class:`Table` as a reference: a string (its text
    ``table:<first 16 hex digits of the digest>:q<joint + 1>``, what is stored, hashed and
    printed where an expression's canonical text would be) that carries the table."""

    table: Table
    joint: int

    def __new__(cls, table: Table, joint: int) -> TableColumn:
        obj = super().__new__(cls, f"table:{table.digest[:16]}:q{joint + 1}")
        obj.table, obj.joint = table, joint
        return obj

    def __reduce__(self):
        return (TableColumn, (self.table, self.joint))


def is_table(reference) -> bool:
    """Whether ``reference`` (a tuple of references) comes from a table."""
    return any(isinstance(r, TableColumn) for r in reference)


def read_table(path: str | os.PathLike, n: int, interpolation: str = "cubic") -> Table:
    """The table of a CSV file with the header ``t,q1,…,qn`` (``n`` joints); every error one
    line naming the file, the row and what is wrong (:class:`armsmc.errors.ConfigError`)."""
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
        if size > MAX_BYTES:
            raise ConfigError(f"reference file {path} is {size} bytes; at most {MAX_BYTES}")
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ConfigError(f"cannot read reference file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"reference file {path} is not UTF-8 text ({exc.reason})") from None
    lines = [ln.strip() for ln in text.splitlines()]
    rows = [(k + 1, ln) for k, ln in enumerate(lines) if ln and not ln.startswith("#")]
    want = ["t", *(f"q{i}" for i in range(1, n + 1))]
    if not rows or [h.strip() for h in rows[0][1].split(",")] != want:
        got = rows[0][1][:80] if rows else "nothing"
        raise ConfigError(
            f"reference file {path} needs the header {','.join(want)} (one column per joint "
            f"of the arm); got {got!r}"
        )
    data = []
    for lineno, ln in rows[1:]:
        cells = [c.strip() for c in ln.split(",")]
        if len(cells) != n + 1:
            raise ConfigError(
                f"reference file {path}, line {lineno}: {len(cells)} values, the header {n + 1}"
            )
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise ConfigError(
                f"reference file {path}, line {lineno}: not a number among {ln[:80]!r}"
            ) from None
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"reference file {path}, line {lineno}: values must be finite")
        data.append(vals)
    arr = np.array(data, float).reshape(-1, n + 1)
    return Table(tuple(arr[:, 0]), tuple(tuple(arr[:, j]) for j in range(1, n + 1)),
                 interpolation, path)  # fmt: skip


__all__ = ["INTERPOLATIONS", "MAX_ROWS", "Table", "TableColumn", "is_table", "read_table"]
