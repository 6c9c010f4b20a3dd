"""Reference-trajectory expressions in ``t``: a whitelist parser, never ``eval``.

User text such as ``"1.2*sin(5.11*t)"`` is parsed with :mod:`ast` and only these nodes are
accepted: numbers, the name ``t``, the constants ``pi`` and ``e``, unary ``+``/``-``, binary
``+ - * / **`` and calls of ``sin cos tan exp log sqrt tanh sinh cosh atan abs heaviside``
with one argument and ``min``/``max`` with two or more; and conditionals, in two spellings:
``a if c else b`` and ``piecewise((a, c1), (b, c2), …, (z, True))`` (the first value whose
condition holds), a condition being comparisons ``< <= > >=`` (chained ``0 <= t < 1`` too)
joined by ``and``, ``or``, ``not``. ``heaviside(x)`` is 1 for ``x >= 0``, else 0;
SymPy's spellings ``Min Max Heaviside Piecewise`` are read as these. Anything else —
attribute access, other names, keywords, lambdas, comprehensions, subscripts, ``==`` — is
rejected with :class:`armsmc.errors.ExpressionError`. Length, nesting depth and constant
exponents are bounded so that hostile input is rejected quickly.

The parsed tree is turned into a CasADi SX expression (through a table of constructors);
derivatives are taken symbolically with CasADi. ``min``, ``max``, ``abs``, ``heaviside`` and
the conditionals are differentiated piecewise: the law needs ``q̈_d``, so a reference made
with them may have a ``q̇_d`` or ``q̈_d`` that jumps where its pieces meet, and the impulse
of such a jump is not applied (:func:`non_smooth`, and one note when a scenario uses one).
What armsmc stores, hashes and prints is never the user's string but :func:`canonical`,
the text of the whitelisted tree (no spaces, no comments, the fewest parentheses that give
the same tree): anything Python's parser drops, such as a ``# comment``, is gone from it.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable

import casadi as ca

from .errors import ExpressionError, closest, shorten
from .reftable import TableColumn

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
    "heaviside": lambda x: ca.if_else(x >= 0, 1.0, 0.0),
}
#: Functions of several arguments (at least two): name → reduction of CasADi's binary one.
_FUNCS_N: dict[str, Callable] = {"min": ca.fmin, "max": ca.fmax}
#: SymPy's spellings, read as armsmc's (the canonical text uses armsmc's).
_ALIASES = {"Min": "min", "Max": "max", "Heaviside": "heaviside", "Piecewise": "piecewise"}
#: Whatever makes a reference's derivatives piecewise (:func:`non_smooth`).
NON_SMOOTH = ("min", "max", "abs", "heaviside", "piecewise", "if-else")
_CONSTS = {"pi": math.pi, "e": math.e}
#: Comparisons a condition may use, and their CasADi constructors.
_CMPOPS = {
    ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b,
    ast.GtE: lambda a, b: a >= b,
}
_CMPNAMES = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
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
    return ["t", *_CONSTS, *_FUNCS, *_FUNCS_N, "piecewise"]


def _fname(node: ast.Call) -> str:
    """The armsmc name of a call's function (SymPy's spelling mapped), or its text."""
    if not isinstance(node.func, ast.Name):
        return ast.unparse(node.func)
    return _ALIASES.get(node.func.id, node.func.id)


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
        return _call(node, t, what, depth)
    if isinstance(node, ast.IfExp):
        c = _cond(node.test, t, what, depth + 1)
        return ca.if_else(c, _build(node.body, t, what, depth + 1),
                          _build(node.orelse, t, what, depth + 1))  # fmt: skip
    if isinstance(node, (ast.Compare, ast.BoolOp)) or (
        isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not)
    ):
        raise ExpressionError(
            f"{what}: a comparison is a condition, not a value: use it in 'a if condition "
            "else b' or piecewise((a, condition), (b, True)), or heaviside(x) for a step"
        )
    if isinstance(node, ast.BinOp):
        kind = f"operator {type(node.op).__name__}"
    else:
        kind = type(node).__name__
    raise ExpressionError(
        f"{what}: {kind} is not allowed; use numbers, t, pi, e, + - * / **, "
        f"{', '.join([*_FUNCS, *_FUNCS_N])} and 'a if condition else b' or piecewise(...)"
    )


def _call(node: ast.Call, t: ca.SX, what: str, depth: int) -> ca.SX:
    """A call of a whitelisted function (:data:`_FUNCS`, :data:`_FUNCS_N`, ``piecewise``)."""
    name = _fname(node)
    if not isinstance(node.func, ast.Name) or (
        name not in _FUNCS and name not in _FUNCS_N and name != "piecewise"
    ):
        allowed = [*_FUNCS, *_FUNCS_N, "piecewise"]
        raise ExpressionError(
            f"{what}: function {name!r} is not allowed{closest(name, allowed)}; "
            f"allowed: {', '.join(allowed)}"
        )
    if node.keywords:
        raise ExpressionError(f"{what}: {name}() takes no keyword arguments")
    if name == "piecewise":
        return _piecewise(node, t, what, depth)
    args = [_build(a, t, what, depth + 1) for a in node.args]
    if name in _FUNCS_N:
        if len(args) < 2:
            raise ExpressionError(f"{what}: {name}() takes two or more arguments")
        out = args[0]
        for a in args[1:]:
            out = _FUNCS_N[name](out, a)
        return out
    if len(args) != 1:
        raise ExpressionError(f"{what}: {name}() takes exactly one argument")
    return _FUNCS[name](args[0])


def _piecewise(node: ast.Call, t: ca.SX, what: str, depth: int) -> ca.SX:
    """``piecewise((a, c1), …, (z, True))``: the first value whose condition holds."""
    pairs = node.args
    ok = pairs and all(isinstance(p, ast.Tuple) and len(p.elts) == 2 for p in pairs)
    last = pairs[-1].elts[1] if ok else None
    if not ok or not (isinstance(last, ast.Constant) and last.value is True):
        raise ExpressionError(
            f"{what}: piecewise takes (value, condition) pairs, the last one (value, True), "
            "e.g. piecewise((0, t < 1), (t - 1, True))"
        )
    out = _build(pairs[-1].elts[0], t, what, depth + 1)
    for p in reversed(pairs[:-1]):
        value, cond = p.elts
        out = ca.if_else(_cond(cond, t, what, depth + 1), _build(value, t, what, depth + 1), out)
    return out


def _cond(node: ast.AST, t: ca.SX, what: str, depth: int) -> ca.SX:
    """A condition: comparisons (chained too), ``and``, ``or``, ``not``; 1 where it holds."""
    if depth > MAX_DEPTH:
        raise ExpressionError(f"{what} is nested too deeply (more than {MAX_DEPTH} levels)")
    if isinstance(node, ast.Compare):
        if not all(type(op) in _CMPOPS for op in node.ops):
            raise ExpressionError(
                f"{what}: a condition compares with <, <=, > or >= (not ==, != or others: "
                "two floating-point times are rarely equal)"
            )
        terms = [_build(x, t, what, depth + 1) for x in (node.left, *node.comparators)]
        out = None
        for op, a, b in zip(node.ops, terms, terms[1:], strict=False):
            c = _CMPOPS[type(op)](a, b)
            out = c if out is None else ca.logic_and(out, c)
        return out
    if isinstance(node, ast.BoolOp):
        parts = [_cond(v, t, what, depth + 1) for v in node.values]
        fn = ca.logic_and if isinstance(node.op, ast.And) else ca.logic_or
        out = parts[0]
        for c in parts[1:]:
            out = fn(out, c)
        return out
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        return ca.logic_not(_cond(node.operand, t, what, depth + 1))
    raise ExpressionError(
        f"{what}: a condition must be a comparison such as t < 1 (with <, <=, >, >=, and, "
        f"or, not); got {shorten(ast.unparse(node), 60)}"
    )


#: Binding strength of each node kind in :func:`canonical` (Python's own precedence).
_PREC = {"ifexp": 1, ast.Or: 2, ast.And: 3, "not": 4, "compare": 5, ast.Add: 6, ast.Sub: 6,
         ast.Mult: 7, ast.Div: 7, "unary": 8, ast.Pow: 9}  # fmt: skip
_ATOM = 10


def _prec(node: ast.AST) -> int:
    if isinstance(node, ast.BinOp):
        return _PREC[type(node.op)]
    if isinstance(node, ast.UnaryOp):
        return _PREC["not" if isinstance(node.op, ast.Not) else "unary"]
    if isinstance(node, ast.IfExp):
        return _PREC["ifexp"]
    if isinstance(node, ast.BoolOp):
        return _PREC[type(node.op)]
    if isinstance(node, ast.Compare):
        return _PREC["compare"]
    return _ATOM


def _number(v: float | int) -> str:
    """A number as the shortest text Python reads back as the same value."""
    return str(v) if isinstance(v, int) else repr(float(v))


def _wrap(node: ast.AST, need: bool) -> str:
    return f"({_print(node)})" if need else _print(node)


def _print(node: ast.AST) -> str:
    """The text of a whitelisted node (checked by :func:`_build` before)."""
    if isinstance(node, ast.Constant):
        return "True" if node.value is True else _number(node.value)
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Tuple):
        return f"({','.join(_print(x) for x in node.elts)})"
    if isinstance(node, ast.Call):
        return f"{_fname(node)}({','.join(_print(a) for a in node.args)})"
    if isinstance(node, ast.IfExp):  # body and test: no bare conditional; orelse may be one
        p = _PREC["ifexp"]
        body, test = (
            _wrap(node.body, _prec(node.body) <= p),
            _wrap(node.test, _prec(node.test) <= p),
        )
        return f"{body} if {test} else {_print(node.orelse)}"
    if isinstance(node, ast.BoolOp):
        p, word = _PREC[type(node.op)], " and " if isinstance(node.op, ast.And) else " or "
        return word.join(_wrap(v, _prec(v) <= p) for v in node.values)
    if isinstance(node, ast.Compare):
        p = _PREC["compare"]
        out = _wrap(node.left, _prec(node.left) <= p)
        for op, x in zip(node.ops, node.comparators, strict=True):
            out += f"{_CMPNAMES[type(op)]}{_wrap(x, _prec(x) <= p)}"
        return out
    if isinstance(node, ast.UnaryOp):
        if isinstance(node.op, ast.Not):
            return "not " + _wrap(node.operand, _prec(node.operand) < _PREC["not"])
        inner = _wrap(node.operand, _prec(node.operand) < _PREC["unary"])
        return ("-" if isinstance(node.op, ast.USub) else "+") + inner
    p = _PREC[type(node.op)]
    if isinstance(node.op, ast.Pow):  # right-associative, and binds tighter than unary minus
        lpar, rpar = _prec(node.left) <= p, _prec(node.right) < _PREC["unary"]
    else:  # left-associative
        lpar, rpar = _prec(node.left) < p, _prec(node.right) <= p
    return f"{_wrap(node.left, lpar)}{_OPNAMES[type(node.op)]}{_wrap(node.right, rpar)}"


def non_smooth(text: str) -> list[str]:
    """What in the reference ``text`` is differentiated piecewise (:data:`NON_SMOOTH`:
    ``min``, ``max``, ``abs``, ``heaviside``, ``piecewise``, ``if-else``), in order of first
    appearance; empty for a smooth expression.

    >>> non_smooth("max(0, sin(t)) if t < 2 else 0")
    ['if-else', 'max']
    """
    found: list[str] = []
    for node in ast.walk(_tree(text, "expression")):
        name = (_fname(node) if isinstance(node, ast.Call)
                else "if-else" if isinstance(node, ast.IfExp) else None)  # fmt: skip
        if name in NON_SMOOTH and name not in found:
            found.append(name)
    return found


_NOTED: set[str] = set()


def note_non_smooth(texts, what: str = "reference") -> None:
    """One note (:class:`~armsmc.errors.ArmsmcNote`) per process and expression for each of
    ``texts`` that is not smooth (:func:`non_smooth`)."""
    import warnings

    from .errors import ArmsmcNote

    for i, text in enumerate(texts):
        if not isinstance(text, str) or isinstance(text, TableColumn) or text in _NOTED:
            continue
        parts = non_smooth(text)
        if parts:
            _NOTED.add(text)
            warnings.warn(
                f"{what}.qd{i + 1} = {shorten(text, 80)} is not smooth ({', '.join(parts)}): "
                "the law uses q̈_d, taken piecewise, so where the pieces meet q̇_d or q̈_d may "
                "jump and the impulse of a jump is not applied",
                ArmsmcNote,
                stacklevel=3,
            )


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
    if isinstance(text, TableColumn):  # a table's reference: its text is its digest's
        return text
    tree = _tree(text, what)
    _build(tree, ca.SX.sym("t"), what, 0)  # the whitelist and its bounds
    return _print(tree)


def reference_functions(texts: tuple[str, ...]) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """``(t, q_d, q̇_d, q̈_d)`` as CasADi SX for the joints' reference expressions (or the
    columns of a table, :class:`armsmc.reftable.TableColumn`: its spline)."""
    t = ca.SX.sym("t")
    tables: dict[str, list[ca.SX]] = {}  # the pieces' selections shared by the joints
    parts = []
    for i, x in enumerate(texts):
        if isinstance(x, TableColumn):
            if x.table.digest not in tables:
                tables[x.table.digest] = x.table.sx(t)
            parts.append(tables[x.table.digest][x.joint])
        else:
            parts.append(parse(x, t, what=f"reference.qd{i + 1}"))
    qd = ca.vertcat(*parts)
    dqd = ca.jacobian(qd, t)
    ddqd = ca.jacobian(dqd, t)
    return t, qd, dqd, ddqd
