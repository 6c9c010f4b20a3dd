"""SymPy → CasADi translation by walking the expression tree (no string ``eval``).

Every node type that can occur in the derived model (and in a few simple extensions) has an
entry in a lookup table; anything else is rejected with an error naming the node, so a new
kind of term can never be translated silently wrong.
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import sympy as sp

from ..errors import ParameterError

_FUNCS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.tanh: ca.tanh,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
}


def to_casadi(expr: sp.Expr, env: Mapping[sp.Symbol | str, ca.SX]) -> ca.SX:
    """Translate a SymPy expression into a CasADi SX expression.

    Parameters
    ----------
    expr : sympy.Expr
        Expression built from numbers, symbols, ``+``, ``*``, ``**`` and the functions
        ``sin cos tan asin acos atan sinh cosh tanh exp log Abs sign``.
    env : mapping
        Symbol (or symbol name) → CasADi expression.

    Returns
    -------
    casadi.SX

    Examples
    --------
    >>> import casadi as ca, sympy as sp
    >>> x = sp.Symbol("x"); X = ca.SX.sym("x")
    >>> str(to_casadi(sp.sin(x) ** 2 + 1, {x: X}))
    '(1+sq(sin(x)))'
    """
    by_name = {(k if isinstance(k, str) else k.name): v for k, v in env.items()}
    cache: dict[sp.Basic, ca.SX] = {}

    def walk(e: sp.Basic) -> ca.SX:
        if e in cache:
            return cache[e]
        if e.is_Symbol:
            if e.name not in by_name:
                raise ParameterError(f"symbol {e.name!r} has no CasADi value")
            out = by_name[e.name]
        elif e.is_Integer or e.is_Rational or e.is_Float:
            out = ca.SX(float(e))
        elif e is sp.pi:
            out = ca.SX(float(sp.pi))
        elif e is sp.E:
            out = ca.SX(float(sp.E))
        elif e.is_Add:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif e.is_Mul:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
        elif e.is_Pow:
            base, ex = e.args
            b = walk(base)
            if ex.is_Integer:
                n = int(ex)
                if n == 2:
                    out = b * b
                elif n == -1:
                    out = 1.0 / b
                else:
                    out = ca.constpow(b, float(n))
            elif ex == sp.Rational(1, 2):
                out = ca.sqrt(b)
            else:
                out = b ** walk(ex)
        elif e.func in _FUNCS:
            (arg,) = e.args
            out = _FUNCS[e.func](walk(arg))
        else:
            raise ParameterError(
                f"cannot translate SymPy node {type(e).__name__} ({e}) to CasADi; "
                f"allowed functions: {', '.join(f.__name__ for f in _FUNCS)}"
            )
        cache[e] = out
        return out

    return walk(sp.sympify(expr))


def matrix_to_casadi(M: sp.MatrixBase, env: Mapping) -> ca.SX:
    """Translate a SymPy matrix entry by entry into a dense CasADi SX matrix."""
    rows, cols = M.shape
    out = ca.SX.zeros(rows, cols)
    for i in range(rows):
        for j in range(cols):
            out[i, j] = to_casadi(M[i, j], env)
    return out
