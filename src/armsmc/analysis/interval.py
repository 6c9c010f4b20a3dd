"""Rigorous interval evaluation of a CasADi SX ``Function`` (its instruction list).

:class:`IntervalFunction` walks ``f.instruction_id(k)``, ``instruction_input(k)``,
``instruction_output(k)`` and ``instruction_constant(k)`` once per call and evaluates every
operation on intervals ``[lo, hi]`` held as NumPy arrays, so that one call bounds ``f`` over
a whole batch of boxes (one box per column). Each bound is rounded outward after every
operation:

- ``+ −`` and ``×``: bounds of the exact result from error-free transformations (Knuth's
  TwoSum, Dekker's TwoProduct), so an exact result (``μ − 1`` at ``μ = 1``) stays a point,
  an inexact one moves one ``nextafter`` step outward;
- ``÷``, ``sq``, ``sqrt`` (correctly rounded in IEEE 754): one ``nextafter`` step;
- ``sin``, ``cos``, ``tanh``, ``exp``, ``log``, ``pow``, ``atan``, ``sinh``, ``cosh`` (libm,
  a few ulp at worst): :data:`LIBM_ULPS` ``nextafter`` steps;
- ``neg``, ``fabs``, ``sign``, ``fmin``, ``fmax``, ``twice``, comparisons, logic,
  ``if_else_zero``, ``floor``, ``ceil``: exact.

Domain errors (``log``/``sqrt`` of a negative number, ``x / [.., 0, ..]``, ``pow`` of a
negative base with a non-integer exponent, ``inf − inf``) give ``[−inf, inf]``: a bound
that proves nothing, never a wrong one. ``sign(0) = 0`` as in CasADi, so ``sign`` of an
interval that touches 0 contains 0. An operation the evaluator does not know raises
:class:`~armsmc.errors.ParameterError` naming it (never a silent wrong enclosure).

Examples
--------
>>> import casadi as ca
>>> x = ca.SX.sym("x")
>>> F = IntervalFunction(ca.Function("f", [x], [ca.sin(x) * x]))
>>> (lo,), (hi,) = F([(0.0, 1.0)])[0]
>>> bool(lo <= 0.0 and hi >= 0.8414709848)
True
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import ParameterError

#: ``nextafter`` steps applied to each bound after a libm function.
LIBM_ULPS = 4

_INF = np.inf
_OPNAMES = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}


def _down(x, k: int = 1):
    for _ in range(k):
        x = np.nextafter(x, -_INF)
    return x


def _up(x, k: int = 1):
    for _ in range(k):
        x = np.nextafter(x, _INF)
    return x


def _clean(lo, hi):
    """NaN bounds (domain errors, ``inf − inf``) become ``[−inf, inf]``."""
    bad = np.isnan(lo) | np.isnan(hi)
    if np.any(bad):
        lo = np.where(bad, -_INF, lo)
        hi = np.where(bad, _INF, hi)
    return lo, hi


def _hull4(c1, c2, c3, c4):
    lo = np.minimum(np.minimum(c1, c2), np.minimum(c3, c4))
    hi = np.maximum(np.maximum(c1, c2), np.maximum(c3, c4))
    return lo, hi


_SPLIT = 134217729.0  # 2**27 + 1 (Veltkamp)
_SAFE = 1e290


def _two_sum(x, y):
    """``(s, err)`` with ``s = fl(x + y)`` and ``x + y = s + err`` exactly (Knuth)."""
    s = x + y
    bb = s - x
    err = (x - (s - bb)) + (y - bb)
    return s, err


def _two_prod(x, y):
    """``(p, err)`` with ``p = fl(x·y)`` and ``x·y = p + err`` exactly (Dekker), valid while
    nothing overflows or underflows (callers check)."""
    p = x * y
    cx = _SPLIT * x
    xh = cx - (cx - x)
    xl = x - xh
    cy = _SPLIT * y
    yh = cy - (cy - y)
    yl = y - yh
    err = ((xh * yh - p) + xh * yl + xl * yh) + xl * yl
    return p, err


def _bounds(v, err, ok):
    """Tight bounds of ``v + err`` where the error-free transformation is valid (``ok``),
    one ``nextafter`` step outward elsewhere."""
    lo = np.where(ok & (err >= 0), v, _down(v))
    hi = np.where(ok & (err <= 0), v, _up(v))
    return lo, hi


def _exact_ok(*xs):
    ok = True
    for x in xs:
        ok = ok & np.isfinite(x) & (np.abs(x) < _SAFE)
    return ok


def i_add(a, b):
    with np.errstate(invalid="ignore", over="ignore"):
        s1, e1 = _two_sum(a[0], b[0])
        s2, e2 = _two_sum(a[1], b[1])
        lo = _bounds(s1, e1, _exact_ok(a[0], b[0], s1))[0]
        hi = _bounds(s2, e2, _exact_ok(a[1], b[1], s2))[1]
        return _clean(lo, hi)


def i_sub(a, b):
    return i_add(a, (-b[1], -b[0]))


def _corner(x, y):
    """Bounds of the exact product ``x·y`` (``0·inf = 0`` at a corner)."""
    with np.errstate(invalid="ignore", over="ignore"):
        p, err = _two_prod(x, y)
        ok = _exact_ok(x, y, p) & ((p == 0) | (np.abs(p) > 1e-280))
        lo, hi = _bounds(p, np.where(ok, err, 0.0), ok)
    zero = (x == 0) | (y == 0)
    return np.where(zero, 0.0, lo), np.where(zero, 0.0, hi)


def i_mul(a, b):
    cs = [_corner(a[i], b[j]) for i in (0, 1) for j in (0, 1)]
    lo = np.minimum(np.minimum(cs[0][0], cs[1][0]), np.minimum(cs[2][0], cs[3][0]))
    hi = np.maximum(np.maximum(cs[0][1], cs[1][1]), np.maximum(cs[2][1], cs[3][1]))
    return _clean(lo, hi)


def i_div(a, b):
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        c = [a[i] / b[j] for i in (0, 1) for j in (0, 1)]
        lo, hi = _hull4(*c)
    zero = (b[0] <= 0) & (b[1] >= 0)
    lo = np.where(zero, -_INF, _down(lo))
    hi = np.where(zero, _INF, _up(hi))
    return _clean(lo, hi)


def i_neg(a):
    return -a[1], -a[0]


def i_twice(a):
    with np.errstate(over="ignore"):
        return 2.0 * a[0], 2.0 * a[1]


def i_fabs(a):
    lo, hi = a
    pos, neg = lo >= 0, hi <= 0
    out_lo = np.where(pos, lo, np.where(neg, -hi, 0.0))
    out_hi = np.where(pos, hi, np.where(neg, -lo, np.maximum(-lo, hi)))
    return out_lo, out_hi


def i_sq(a):
    lo, hi = i_fabs(a)
    with np.errstate(over="ignore"):
        return _down(lo * lo), _up(hi * hi)


def i_sqrt(a):
    with np.errstate(invalid="ignore"):
        lo = np.where(a[0] < 0, np.nan, _down(np.sqrt(np.maximum(a[0], 0.0))))
        hi = _up(np.sqrt(a[1]))
    return _clean(np.maximum(lo, 0.0), hi)


def i_sign(a):
    return np.sign(a[0]), np.sign(a[1])


def i_fmin(a, b):
    return np.minimum(a[0], b[0]), np.minimum(a[1], b[1])


def i_fmax(a, b):
    return np.maximum(a[0], b[0]), np.maximum(a[1], b[1])


def _monotone(fn, a, k=LIBM_ULPS, lo_clip=-_INF, hi_clip=_INF):
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lo, hi = _down(fn(a[0]), k), _up(fn(a[1]), k)
    return _clean(np.maximum(lo, lo_clip), np.minimum(hi, hi_clip))


def i_exp(a):
    return _monotone(np.exp, a, lo_clip=0.0)


def i_log(a):
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(a[0] < 0, np.nan, _down(np.log(a[0]), LIBM_ULPS))
        hi = np.where(a[1] < 0, np.nan, _up(np.log(a[1]), LIBM_ULPS))
    return _clean(lo, hi)


def i_tanh(a):
    return _monotone(np.tanh, a, lo_clip=-1.0, hi_clip=1.0)


def i_atan(a):
    return _monotone(np.arctan, a)


def i_sinh(a):
    return _monotone(np.sinh, a)


def i_cosh(a):
    lo, hi = i_fabs(a)
    with np.errstate(over="ignore"):
        return _clean(np.maximum(_down(np.cosh(lo), LIBM_ULPS), 1.0), _up(np.cosh(hi), LIBM_ULPS))


def i_floor(a):
    return np.floor(a[0]), np.floor(a[1])


def i_ceil(a):
    return np.ceil(a[0]), np.ceil(a[1])


def _contains_crit(lo, hi, offset):
    """Whether ``[lo, hi]`` may contain a point ``offset + 2kπ`` (conservative: a point
    within a relative 1e-12 of an end counts as inside)."""
    with np.errstate(invalid="ignore"):
        k = np.ceil((lo - offset) / (2 * math.pi) - 1e-12)
        x = offset + 2 * math.pi * k
        return x <= hi + 1e-12 * (1.0 + np.abs(hi))


def _trig(fn, a, max_at, min_at):
    lo, hi = a
    with np.errstate(invalid="ignore"):
        f1, f2 = fn(lo), fn(hi)
    out_lo = _down(np.minimum(f1, f2), LIBM_ULPS)
    out_hi = _up(np.maximum(f1, f2), LIBM_ULPS)
    wide = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi - lo >= 2 * math.pi)
    out_hi = np.where(wide | _contains_crit(lo, hi, max_at), 1.0, np.minimum(out_hi, 1.0))
    out_lo = np.where(wide | _contains_crit(lo, hi, min_at), -1.0, np.maximum(out_lo, -1.0))
    return out_lo, out_hi


def i_sin(a):
    return _trig(np.sin, a, math.pi / 2, -math.pi / 2)


def i_cos(a):
    return _trig(np.cos, a, 0.0, math.pi)


def i_pow(a, b):
    """``a ** b``: ``a >= 0`` any ``b``; ``a < 0`` only for a degenerate integer ``b``."""
    alo, ahi = a
    blo, bhi = b
    out_lo = np.full(np.broadcast(alo, blo).shape, -_INF)
    out_hi = np.full(out_lo.shape, _INF)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        nonneg = alo >= 0
        if np.any(nonneg):
            c = [np.power(x, y) for x in (alo, ahi) for y in (blo, bhi)]
            lo, hi = _hull4(*c)
            # 0 ** y for y in [blo, bhi]: 0 (y > 0), 1 (y = 0), inf (y < 0)
            z = nonneg & (alo == 0)
            zero_y = z & (blo <= 0) & (bhi >= 0) & (blo < bhi)  # y = 0 exactly: 0**0 = 1
            lo = np.where(zero_y, np.minimum(lo, 0.0), lo)
            hi = np.where(zero_y, np.maximum(hi, 1.0), hi)
            hi = np.where(z & (blo < 0), _INF, hi)
            y0 = (blo == 0) & (bhi == 0)  # x ** 0 = 1 exactly (also 0 ** 0 in C)
            out_lo = np.where(nonneg, np.where(y0, 1.0, _down(lo, LIBM_ULPS)), out_lo)
            out_hi = np.where(nonneg, np.where(y0, 1.0, _up(hi, LIBM_ULPS)), out_hi)
        neg = ~nonneg & (blo == bhi) & (np.floor(blo) == blo) & np.isfinite(blo)
        if np.any(neg):
            n = np.where(neg, blo, 0.0)
            even = np.mod(n, 2) == 0
            ab = i_fabs(a)
            c1, c2 = np.power(ab[0], n), np.power(ab[1], n)
            mlo, mhi = np.minimum(c1, c2), np.maximum(c1, c2)
            if np.any(neg & (ab[0] == 0) & (n < 0)):
                mhi = np.where(ab[0] == 0, np.where(n < 0, _INF, mhi), mhi)
            # odd powers keep the sign: monotone in a (increasing for n > 0)
            o1, o2 = np.power(alo, n), np.power(ahi, n)
            straddle = (alo < 0) & (ahi > 0)
            olo = np.where(straddle & (n < 0), -_INF, np.minimum(o1, o2))
            ohi = np.where(straddle & (n < 0), _INF, np.maximum(o1, o2))
            lo = np.where(even, mlo, olo)
            hi = np.where(even, mhi, ohi)
            out_lo = np.where(neg, _down(lo, LIBM_ULPS), out_lo)
            out_hi = np.where(neg, _up(hi, LIBM_ULPS), out_hi)
    return _clean(out_lo, out_hi)


def _truth(a):
    """``(certainly true, certainly false)`` of an interval read as a condition (≠ 0)."""
    return (a[0] > 0) | (a[1] < 0), (a[0] == 0) & (a[1] == 0)


def _bool(true, false):
    return np.where(true, 1.0, 0.0), np.where(false, 0.0, 1.0)


def i_lt(a, b):
    return _bool(a[1] < b[0], a[0] >= b[1])


def i_le(a, b):
    return _bool(a[1] <= b[0], a[0] > b[1])


def i_eq(a, b):
    true = (a[0] == a[1]) & (b[0] == b[1]) & (a[0] == b[0])
    return _bool(true, (a[1] < b[0]) | (b[1] < a[0]))


def i_ne(a, b):
    lo, hi = i_eq(a, b)
    return 1.0 - hi, 1.0 - lo


def i_not(a):
    t, f = _truth(a)
    return _bool(f, t)


def i_and(a, b):
    ta, fa = _truth(a)
    tb, fb = _truth(b)
    return _bool(ta & tb, fa | fb)


def i_or(a, b):
    ta, fa = _truth(a)
    tb, fb = _truth(b)
    return _bool(ta | tb, fa & fb)


def i_if_else_zero(c, x):
    t, f = _truth(c)
    lo = np.where(t, x[0], np.where(f, 0.0, np.minimum(x[0], 0.0)))
    hi = np.where(t, x[1], np.where(f, 0.0, np.maximum(x[1], 0.0)))
    return lo, hi


def i_inv(a):
    one = (np.ones_like(a[0]), np.ones_like(a[1]))
    return i_div(one, a)


UNARY = {
    ca.OP_NEG: i_neg,
    ca.OP_TWICE: i_twice,
    ca.OP_FABS: i_fabs,
    ca.OP_SQ: i_sq,
    ca.OP_SQRT: i_sqrt,
    ca.OP_SIGN: i_sign,
    ca.OP_EXP: i_exp,
    ca.OP_LOG: i_log,
    ca.OP_TANH: i_tanh,
    ca.OP_ATAN: i_atan,
    ca.OP_SINH: i_sinh,
    ca.OP_COSH: i_cosh,
    ca.OP_SIN: i_sin,
    ca.OP_COS: i_cos,
    ca.OP_FLOOR: i_floor,
    ca.OP_CEIL: i_ceil,
    ca.OP_NOT: i_not,
    ca.OP_INV: i_inv,
}
BINARY = {
    ca.OP_ADD: i_add,
    ca.OP_SUB: i_sub,
    ca.OP_MUL: i_mul,
    ca.OP_DIV: i_div,
    ca.OP_POW: i_pow,
    ca.OP_CONSTPOW: i_pow,
    ca.OP_FMIN: i_fmin,
    ca.OP_FMAX: i_fmax,
    ca.OP_LT: i_lt,
    ca.OP_LE: i_le,
    ca.OP_EQ: i_eq,
    ca.OP_NE: i_ne,
    ca.OP_AND: i_and,
    ca.OP_OR: i_or,
    ca.OP_IF_ELSE_ZERO: i_if_else_zero,
}


def op_name(op: int) -> str:
    """The CasADi name of an operation code (``OP_SIN`` → ``sin``)."""
    return _OPNAMES.get(op, f"#{op}")


class IntervalFunction:
    """Interval extension of an SX ``Function`` with dense inputs and outputs.

    Parameters
    ----------
    f : casadi.Function
        An SX function (``f.n_instructions()`` must exist); MX functions are expanded.

    Raises
    ------
    ParameterError
        If ``f`` contains an operation without an interval rule (the message names it).
    """

    def __init__(self, f: ca.Function) -> None:
        if not f.is_a("SXFunction"):
            f = f.expand()
        self.f = f
        prog = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins = list(f.instruction_input(k))
            outs = list(f.instruction_output(k))
            if op == ca.OP_CONST:
                prog.append((op, outs[0], float(f.instruction_constant(k))))
            elif op in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_ASSIGN):
                prog.append((op, outs, ins))
            elif op in UNARY:
                prog.append((op, outs[0], UNARY[op], ins[0]))
            elif op in BINARY:
                prog.append((op, outs[0], BINARY[op], ins[0], ins[1]))
            else:
                raise ParameterError(
                    f"interval evaluation: CasADi operation {op_name(op)!r} (OP code {op}) "
                    f"in function {f.name()!r} has no interval rule"
                )
        self.prog = prog
        self.n_in = [f.nnz_in(i) for i in range(f.n_in())]
        self.n_out = [f.nnz_out(i) for i in range(f.n_out())]
        for i in range(f.n_in()):
            if f.nnz_in(i) != f.numel_in(i):
                raise ParameterError(f"interval evaluation needs dense inputs; {f.name_in(i)!r}")

    def ops(self) -> set[str]:
        """Names of the operations in the instruction list."""
        return {op_name(p[0]) for p in self.prog}

    def __call__(self, inputs):
        """Bounds of every output over boxes.

        Parameters
        ----------
        inputs : sequence of (lo, hi)
            One pair per input of ``f``; ``lo``/``hi`` of shape ``(nnz,)`` or
            ``(nnz, N)`` for ``N`` boxes (broadcast against each other).

        Returns
        -------
        list of (lo, hi)
            One pair of arrays of shape ``(nnz_out, N)`` (or ``(nnz_out,)``) per output.
        """
        ins = []
        shape = ()
        for i, (lo, hi) in enumerate(inputs):
            lo, hi = np.asarray(lo, float), np.asarray(hi, float)
            if lo.shape[:1] != (self.n_in[i],) or hi.shape[:1] != (self.n_in[i],):
                raise ParameterError(
                    f"interval evaluation: input {i} needs {self.n_in[i]} rows; "
                    f"got {lo.shape} and {hi.shape}"
                )
            if np.any(lo > hi):
                raise ParameterError(f"interval evaluation: input {i} has lo > hi")
            shape = np.broadcast_shapes(shape, lo.shape[1:], hi.shape[1:])
            ins.append((lo, hi))
        if len(ins) != len(self.n_in):
            raise ParameterError(f"interval evaluation needs {len(self.n_in)} inputs")
        outs = [(np.full((n, *shape), np.nan), np.full((n, *shape), np.nan)) for n in self.n_out]
        w: dict[int, tuple] = {}
        full = np.zeros(shape)
        for instr in self.prog:
            op = instr[0]
            if op == ca.OP_CONST:
                c = instr[2] + full
                w[instr[1]] = (c, c)
            elif op == ca.OP_INPUT:
                i, nz = instr[2]
                lo, hi = ins[i]
                w[instr[1][0]] = (lo[nz] + full, hi[nz] + full)
            elif op == ca.OP_OUTPUT:
                i, nz = instr[1]
                a = w[instr[2][0]]
                outs[i][0][nz] = a[0]
                outs[i][1][nz] = a[1]
            elif op == ca.OP_ASSIGN:
                w[instr[1][0]] = w[instr[2][0]]
            elif len(instr) == 4:
                w[instr[1]] = instr[2](w[instr[3]])
            else:
                w[instr[1]] = instr[2](w[instr[3]], w[instr[4]])
        return outs
