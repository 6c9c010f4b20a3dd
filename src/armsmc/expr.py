"""Reference-trajectory expressions in ``t``: a whitelist parser, never ``eval``.

User text such as ``"1.2*sin(5.11*t)"`` is parsed with :mod:`ast` and only these nodes are
accepted: numbers, the name ``t``, the constants ``pi`` and ``e``, unary ``+``/``-``, binary
``+ - * / **`` and calls of ``sin cos tan exp log sqrt tanh sinh cosh atan abs`` with one
argument. Anything else — attribute access, other names, keywords, lambdas, comprehensions,
subscripts — is rejected with :class:`armsmc.errors.ExpressionError`. Length, nesting depth
and constant exponents are bounded so that hostile input is rejected quickly.

The parsed tree is turned into a CasADi SX expression (through a table of constructors);
derivatives are taken symbolically with CasADi. What armsmc stores, hashes and prints is
never the user's string but :func:`canonical`, the text of the whitelisted tree (no
spaces, no comments, the fewest parentheses that give the same tree): anything Python's
parser drops, such as a ``# comment``, is gone from it.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable

import casadi as ca

from .errors import ExpressionError, closest, shorten

MAX_LENGTH = 500
MAX_DEPTH = 40
MAX_NODES = 400
MAX_EXPONENT = 64.0

_FUNCS: dict[str, Callable] = {
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "exp": ca.exp,
    "log": ca.log,
    "sqrt": ca.sqrt,
    "tanh": ca.tanh,
    "sinh": ca.sinh,
    "cosh": ca.cosh,
    "atan": ca.atan,
    "abs": ca.fabs,
}
_CONSTS = {"pi": math.pi, "e": math.e}
_BINOPS = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}
_OPNAMES = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


def allowed_names() -> list[str]:
    """Names a reference expression may use."""
    return ["t", *_CONSTS, *_FUNCS]


def _tree(text: str, what: str) -> ast.AST:
    """The checked syntax tree of ``text`` (the body of an ``eval``-mode parse)."""
    if not isinstance(text, str):
        raise ExpressionError(f"{what} must be a string expression in t; got {text!r}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"{what} is too long ({len(text)} characters; at most {MAX_LENGTH} allowed)"
        )
    if not text.strip():
        raise ExpressionError(f"{what} is empty; give an expression in t such as 'sin(t)'")
    # Bound nesting before handing the text to the Python parser.
    depth = 0
    for ch in text:
        depth += ch == "("
        depth -= ch == ")"
        if depth > MAX_DEPTH:
            raise ExpressionError(f"{what} is nested too deeply (more than {MAX_DEPTH} levels)")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        msg = getattr(exc, "msg", str(exc))
        raise ExpressionError(
            f"{what} is not a valid expression ({msg}): {shorten(text)}"
        ) from None
    count = sum(1 for _ in ast.walk(tree))
    if count > MAX_NODES:
        raise ExpressionError(f"{what} has too many terms ({count} nodes; at most {MAX_NODES})")
    return tree.body


def parse(text: str, t: ca.SX, *, what: str = "expression") -> ca.SX:
    """Parse ``text`` into a CasADi expression in the symbol ``t``.

    Parameters
    ----------
    text : str
        The expression, for example ``"1.2*sin(5.11*t)"``.
    t : casadi.SX
        The time symbol.
    what : str
        Name of the input, used in error messages (for example ``"reference.qd2"``).

    Raises
    ------
    ExpressionError
        Naming ``what`` and the offending part, if the text is not in the language.

    Examples
    --------
    >>> import casadi as ca
    >>> t = ca.SX.sym("t")
    >>> f = ca.Function("f", [t], [parse("1.2*sin(5.11*t)", t)])
    >>> round(float(f(0.1)), 6)
    0.58686
    """
    return _build(_tree(text, what), t, what, 0)


def _const_value(node: ast.AST) -> float | None:
    """The value of a constant (possibly signed) number node, else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
        if isinstance(node.value, bool):
            return None
        return float(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _const_value(node.operand)
        if v is not None:
            return -v if isinstance(node.op, ast.USub) else v
    return None


def _build(node: ast.AST, t: ca.SX, what: str, depth: int) -> ca.SX:
    if depth > MAX_DEPTH:
        raise ExpressionError(f"{what} is nested too deeply (more than {MAX_DEPTH} levels)")
    if isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ExpressionError(f"{what}: only numbers are allowed as constants; got {v!r}")
        if not math.isfinite(float(v)) or abs(float(v)) > 1e12:
            raise ExpressionError(f"{what}: constant {v!r} is out of range (|c| <= 1e12)")
        return ca.SX(float(v))
    if isinstance(node, ast.Name):
        if node.id == "t":
            return t
        if node.id in _CONSTS:
            return ca.SX(_CONSTS[node.id])
        if node.id in _FUNCS:
            raise ExpressionError(f"{what}: {node.id} is a function; write {node.id}(...)")
        raise ExpressionError(
            f"{what}: unknown name {node.id!r}{closest(node.id, allowed_names())}; "
            f"allowed: {', '.join(allowed_names())}"
        )
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        x = _build(node.operand, t, what, depth + 1)
        return -x if isinstance(node.op, ast.USub) else x
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        if isinstance(node.op, ast.Pow):
            ex = _const_value(node.right)
            if ex is None:
                raise ExpressionError(f"{what}: exponents must be numbers (t**2, not 2**t)")
            if abs(ex) > MAX_EXPONENT:
                raise ExpressionError(
                    f"{what}: exponent {ex:g} is too large (|exponent| <= {MAX_EXPONENT:g})"
                )
        a = _build(node.left, t, what, depth + 1)
        b = _build(node.right, t, what, depth + 1)
        return _BINOPS[type(node.op)](a, b)
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in _FUNCS:
            name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ExpressionError(
                f"{what}: function {name!r} is not allowed{closest(name, _FUNCS)}; "
                f"allowed: {', '.join(_FUNCS)}"
            )
        if node.keywords or len(node.args) != 1:
            raise ExpressionError(f"{what}: {node.func.id}() takes exactly one argument")
        return _FUNCS[node.func.id](_build(node.args[0], t, what, depth + 1))
    if isinstance(node, ast.BinOp):
        kind = f"operator {type(node.op).__name__}"
    else:
        kind = type(node).__name__
    raise ExpressionError(
        f"{what}: {kind} is not allowed; use numbers, t, pi, e, + - * / ** and {', '.join(_FUNCS)}"
    )


#: Binding strength of each node kind in :func:`canonical` (Python's own precedence).
_PREC = {ast.Add: 1, ast.Sub: 1, ast.Mult: 2, ast.Div: 2, "unary": 3, ast.Pow: 4}
_ATOM = 5


def _prec(node: ast.AST) -> int:
    if isinstance(node, ast.BinOp):
        return _PREC[type(node.op)]
    if isinstance(node, ast.UnaryOp):
        return _PREC["unary"]
    return _ATOM


def _number(v: float | int) -> str:
    """A number as the shortest text Python reads back as the same value."""
    return str(v) if isinstance(v, int) else repr(float(v))


def _print(node: ast.AST) -> str:
    """The text of a whitelisted node (checked by :func:`_build` before)."""
    if isinstance(node, ast.Constant):
        return _number(node.value)
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Call):
        return f"{node.func.id}({_print(node.args[0])})"
    if isinstance(node, ast.UnaryOp):
        inner = _print(node.operand)
        if _prec(node.operand) < _PREC["unary"]:
            inner = f"({inner})"
        return ("-" if isinstance(node.op, ast.USub) else "+") + inner
    p = _PREC[type(node.op)]
    left, right = _print(node.left), _print(node.right)
    if isinstance(node.op, ast.Pow):  # right-associative, and binds tighter than unary minus
        lpar, rpar = _prec(node.left) <= p, _prec(node.right) < _PREC["unary"]
    else:  # left-associative
        lpar, rpar = _prec(node.left) < p, _prec(node.right) <= p
    left = f"({left})" if lpar else left
    right = f"({right})" if rpar else right
    return f"{left}{_OPNAMES[type(node.op)]}{right}"


def canonical(text: str, *, what: str = "expression") -> str:
    """The canonical text of a reference expression: the whitelisted tree printed again,
    with no spaces and the fewest parentheses that give the same tree.

    This is what armsmc stores, hashes (scenario digests) and prints; the user's own
    string never goes further than the parser, so nothing Python's parser ignores (a
    ``# comment``, line breaks) reaches a file, a report or generated code. Checked like
    :func:`parse` (:class:`~armsmc.errors.ExpressionError` naming ``what``).

    Examples
    --------
    >>> canonical("1.2 * sin(5.11*t)  # the paper's joint 2")
    '1.2*sin(5.11*t)'
    >>> canonical("(t + 1) * -(2**-t**2)")
    Traceback (most recent call last):
      ...
    armsmc.errors.ExpressionError: expression: exponents must be numbers (t**2, not 2**t)
    >>> canonical("-(t - (1 - t))**2")
    '-(t-(1-t))**2'
    """
    tree = _tree(text, what)
    _build(tree, ca.SX.sym("t"), what, 0)  # the whitelist and its bounds
    return _print(tree)


def reference_functions(texts: tuple[str, ...]) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """``(t, q_d, q̇_d, q̈_d)`` as CasADi SX for the joints' reference expressions."""
    t = ca.SX.sym("t")
    qd = ca.vertcat(*(parse(x, t, what=f"reference.qd{i + 1}") for i, x in enumerate(texts)))
    dqd = ca.jacobian(qd, t)
    ddqd = ca.jacobian(dqd, t)
    return t, qd, dqd, ddqd
