"""SymPy expressions as JSON trees and back, without parsing any text: the format of the
derivation cache (:mod:`armsmc.models.expr_cache`) and of ``symbolic/``'s machine-readable
forms. A tree holds only the node kinds below; anything else is refused on reading.
"""

from __future__ import annotations

import sympy as sp

#: Functions of one argument allowed in a cached expression tree, by node name.
_TREE_FUNCS = {
    f.__name__: f
    for f in (sp.sin, sp.cos, sp.tan, sp.asin, sp.acos, sp.atan, sp.sinh, sp.cosh,
              sp.tanh, sp.exp, sp.log, sp.Abs, sp.sign)
}  # fmt: skip
_TREE_OPS = {"Add": sp.Add, "Mul": sp.Mul, "Pow": sp.Pow}
_TREE_CONSTS = {"pi": sp.pi, "E": sp.E}
_TREE_DEPTH = 200


def expr_to_tree(expr: sp.Expr) -> list:
    """An expression as nested JSON-able lists: ``["Symbol", "q1"]``, ``["Integer", 3]``,
    ``["Rational", 1, 2]``, ``["Float", sign, mantissa, exponent, bits, precision]`` (the
    exact binary value), ``["pi"]``, ``["E"]``, ``["Add" | "Mul" | "Pow", arg, ...]`` and
    ``[function, arg]`` for the functions of :data:`_TREE_FUNCS`.

    Raises
    ------
    ValueError
        For any other node (such an expression is not cached).
    """
    e = expr
    if type(e) is sp.Symbol:
        return ["Symbol", e.name]
    if e.is_Integer:
        return ["Integer", int(e)]
    if e.is_Rational:
        return ["Rational", int(e.p), int(e.q)]
    if e.is_Float:
        sign, man, exp, bc = e._mpf_
        return ["Float", int(sign), int(man), int(exp), int(bc), int(e._prec)]
    for name, const in _TREE_CONSTS.items():
        if e is const:
            return [name]
    for name, op in _TREE_OPS.items():
        if e.func is op:
            return [name, *(expr_to_tree(a) for a in e.args)]
    if e.func in _TREE_FUNCS.values() and len(e.args) == 1:
        return [e.func.__name__, expr_to_tree(e.args[0])]
    raise ValueError(f"cannot store SymPy node {type(e).__name__} in the cache")


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def expr_from_tree(tree: object, syms: dict[str, sp.Symbol], _depth: int = 0) -> sp.Expr:
    """Rebuild an expression written by :func:`expr_to_tree`, without parsing text.

    Each node is looked up in a fixed table of SymPy classes and built with
    ``evaluate=False`` from its already-canonical arguments (so nothing is computed and
    the result is structurally identical to what was stored); symbols must be names in
    ``syms`` (they carry the model's assumptions).

    Raises
    ------
    ValueError
        For anything else: an unknown node or symbol, a wrong arity or type, or nesting
        deeper than 200.
    """
    if _depth > _TREE_DEPTH:
        raise ValueError("cached expression nested too deeply")
    if not isinstance(tree, list) or not tree or not isinstance(tree[0], str):
        raise ValueError(f"not an expression node: {str(tree)[:80]}")
    head, args = tree[0], tree[1:]
    if head == "Symbol":
        if len(args) != 1 or not isinstance(args[0], str) or args[0] not in syms:
            raise ValueError(f"unknown symbol in cached expression: {str(args)[:80]}")
        return syms[args[0]]
    if head == "Integer":
        if len(args) != 1 or not _is_int(args[0]):
            raise ValueError("bad Integer node")
        return sp.Integer(args[0])
    if head == "Rational":
        if len(args) != 2 or not all(_is_int(a) for a in args) or args[1] <= 0:
            raise ValueError("bad Rational node")
        return sp.Rational(args[0], args[1])
    if head == "Float":
        if len(args) != 5 or not all(_is_int(a) for a in args) or args[0] not in (0, 1):
            raise ValueError("bad Float node")
        sign, man, exp, bc, prec = args
        if man < 0 or not 1 <= prec <= 10_000:
            raise ValueError("bad Float node")
        return sp.Float((sign, format(man, "x"), exp, bc), precision=prec)
    if head in _TREE_CONSTS:
        if args:
            raise ValueError(f"bad {head} node")
        return _TREE_CONSTS[head]
    sub = [expr_from_tree(a, syms, _depth + 1) for a in args]
    if head in _TREE_OPS:
        if (head == "Pow" and len(sub) != 2) or len(sub) < 2:
            raise ValueError(f"bad {head} node")
        return _TREE_OPS[head](*sub, evaluate=False)
    if head in _TREE_FUNCS:
        if len(sub) != 1:
            raise ValueError(f"bad {head} node")
        return _TREE_FUNCS[head](sub[0], evaluate=False)
    raise ValueError(f"unknown node {head[:40]!r} in cached expression")
