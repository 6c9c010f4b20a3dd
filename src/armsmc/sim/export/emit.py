"""CasADi SX functions written as plain C99, in ``double`` or ``float``, with no runtime.

:func:`c_function` walks the instruction list of an SX function (``instruction_id``,
``instruction_input``, ``instruction_output``, ``instruction_constant``, as
:mod:`armsmc.sim.lanes` and :mod:`armsmc.analysis.interval` read it) and writes each
operation once, in CasADi's order, as one ``const`` local of the export's real type: the
same operations in the same order as CasADi's own generated code, so that in ``double`` the
result equals the compiled closed loop's bit for bit where the compiler contracts nothing
(C99 mode: ``-std=c99`` turns GCC's contraction off). ``float`` uses the ``f`` functions of
C99's ``<math.h>`` (``sinf``, ``powf``, …) and constants rounded to ``float``.

Nothing the user typed reaches the C: names become identifiers through :func:`identifier`
(a whitelist, ``[A-Za-z0-9_]``), numbers are printed by Python from floats, and the only
text is armsmc's own.
"""

from __future__ import annotations

import math
import re

import casadi as ca
import numpy as np

from ...errors import ParameterError

#: Precisions of an export, and the C type of each.
PRECISIONS = {"double": "double", "float": "float"}

_OP = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}

#: Binary arithmetic written as the C operator.
_ARITH = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
#: Operations written as expressions of their operands (``{r}`` is the real type).
_EXPR1 = {
    "neg": "(-{a})",
    "twice": "(({r})2 * {a})",
    "sq": "({a} * {a})",
    "inv": "(({r})1 / {a})",
    "sign": "({a} < 0 ? ({r})-1 : {a} > 0 ? ({r})1 : {a})",
    "not": "(({r})!{a})",
}
_EXPR2 = {
    "lt": "(({r})({a} < {b}))",
    "le": "(({r})({a} <= {b}))",
    "eq": "(({r})({a} == {b}))",
    "ne": "(({r})({a} != {b}))",
    "and": "(({r})({a} && {b}))",
    "or": "(({r})({a} || {b}))",
    "if_else_zero": "({a} ? {b} : ({r})0)",
}
#: C99 ``<math.h>`` functions by CasADi operation (the ``float`` ones add an ``f``).
_LIBM = {
    "sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sqrt": "sqrt",
    "tanh": "tanh", "sinh": "sinh", "cosh": "cosh", "atan": "atan", "asin": "asin",
    "acos": "acos", "fabs": "fabs", "floor": "floor", "ceil": "ceil", "erf": "erf",
    "expm1": "expm1", "log1p": "log1p", "pow": "pow", "constpow": "pow", "atan2": "atan2",
    "fmod": "fmod", "hypot": "hypot", "copysign": "copysign", "fmin": "fmin", "fmax": "fmax",
}  # fmt: skip

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,30}")
#: C99 keywords and names an export prefix must not take.
_RESERVED = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary main".split()
)


def check_prefix(name: object) -> str:
    """``name`` if it can prefix every symbol of an export (a C identifier of at most 31
    characters, not a keyword, not reserved), else one line naming ``--name``."""
    if not isinstance(name, str) or not _IDENT.fullmatch(name):
        raise ParameterError(
            f"--name must be a C identifier (a letter or '_', then letters, digits or '_', at "
            f"most 31 characters); got {name!r:.60}"
        )
    if name in _RESERVED or name.startswith("__") or re.match(r"_[A-Z]", name):
        raise ParameterError(f"--name {name} is a C keyword or a reserved identifier")
    return name


def identifier(text: object, fallback: str) -> str:
    """``text`` as a C identifier by a whitelist: every character outside
    ``[A-Za-z0-9_]`` becomes ``_``, a leading digit gets a ``_`` before it, at most 40
    characters; ``fallback`` when nothing is left. Never the user's text unchanged unless it
    already is an identifier."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", text if isinstance(text, str) else "")[:40]
    if not s.strip("_"):
        return fallback
    return "_" + s if s[0].isdigit() else s


def identifiers(names, fallback: str) -> tuple[str, ...]:
    """:func:`identifier` of each name, made unique (a repeated one gets ``_2``, ``_3``…;
    an empty one ``fallback`` and its 1-based position)."""
    out: list[str] = []
    for i, nm in enumerate(names, start=1):
        base = identifier(nm, f"{fallback}{i}")
        cand, k = base, 2
        while cand in out:
            cand, k = f"{base}_{k}", k + 1
        out.append(cand)
    return tuple(out)


def literal(value: float, precision: str) -> str:
    """A number as a C literal of the export's type: the shortest decimal that reads back
    as the same ``double`` (or, in ``float``, the value rounded to ``float`` and written
    with ``f``); ``INFINITY`` and ``NAN`` from ``<math.h>``."""
    v = float(value)
    if v != v:
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    if precision == "float":
        with np.errstate(over="ignore"):
            f = np.float32(v)
        if np.isinf(f):
            return "INFINITY" if v > 0 else "(-INFINITY)"
        a = abs(float(f))
        if a == 0 or 1e-4 <= a < 1e7:
            text = np.format_float_positional(f, unique=True, trim="0")
        else:
            text = np.format_float_scientific(f, unique=True, trim="0")
        return _c_decimal(text) + "f"
    return _c_decimal(repr(v))


def _c_decimal(text: str) -> str:
    """A Python float's text as a C floating literal (always with a point or an exponent)."""
    text = text.replace("e+", "e")
    if not any(c in text for c in ".e"):
        text += ".0"
    mant, _, exp = text.partition("e")
    if "." not in mant:
        mant += ".0"
    elif mant.endswith("."):
        mant += "0"
    return f"{mant}e{exp}" if exp else mant


def _libm(op: str, precision: str) -> str:
    name = _LIBM[op]
    return name + "f" if precision == "float" else name


def _program(fn: ca.Function):
    """``nodes[i] = (op, args, extra)`` (``args``: node indices; ``extra``: a constant's
    value or an input's ``(input, nz)``) and the outputs ``(output, nz, node)``: CasADi's
    work registers renamed so that every value has its own node."""
    nodes: list[tuple[str, tuple[int, ...], object]] = []
    reg: dict[int, int] = {}
    outputs = []
    for k in range(fn.n_instructions()):
        op = _OP.get(fn.instruction_id(k), f"#{fn.instruction_id(k)}")
        ins = list(fn.instruction_input(k))
        outs = list(fn.instruction_output(k))
        if op == "output":
            outputs.append((outs[0], outs[1], reg[ins[0]]))
            continue
        if op == "assign":
            reg[outs[0]] = reg[ins[0]]
            continue
        if op == "const":
            nodes.append((op, (), float(fn.instruction_constant(k))))
        elif op == "input":
            nodes.append((op, (), (ins[0], ins[1])))
        else:
            nodes.append((op, tuple(reg[r] for r in ins), None))
        reg[outs[0]] = len(nodes) - 1
    return nodes, outputs


def _expr(op: str, a: list[str], real: str, precision: str) -> str:
    if op in _ARITH:
        return f"({a[0]} {_ARITH[op]} {a[1]})"
    if op in _EXPR1:
        return _EXPR1[op].format(a=a[0], r=real)
    if op in _EXPR2:
        return _EXPR2[op].format(a=a[0], b=a[1], r=real)
    if op in _LIBM:
        return f"{_libm(op, precision)}({', '.join(a)})"
    raise ParameterError(f"export: CasADi operation {op!r} has no C rule")


def c_function(fn: ca.Function, name: str, real: str, precision: str) -> str:
    """The C99 definition ``static void name(const real *restrict i0, …, real *restrict
    o0, …)`` of the SX function ``fn`` (dense inputs and outputs; an input it does not read
    is cast to ``void``, an output entry it never sets is written as 0)."""
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    for i in range(fn.n_in()):
        if fn.nnz_in(i) != fn.numel_in(i):
            raise ParameterError(f"export: input {fn.name_in(i)!r} of {fn.name()} is not dense")
    for i in range(fn.n_out()):
        if fn.nnz_out(i) != fn.numel_out(i):
            raise ParameterError(f"export: output {fn.name_out(i)!r} of {fn.name()} is sparse")
    nodes, outputs = _program(fn)
    args = [f"const {real} *restrict i{i}" for i in range(fn.n_in())]
    args += [f"{real} *restrict o{i}" for i in range(fn.n_out())]
    lines = [f"static void {name}({', '.join(args)}) {{"]
    used = {extra[0] for op, _, extra in nodes if op == "input"}
    lines += [f"  (void)i{i};" for i in range(fn.n_in()) if i not in used]
    for i, (op, args_i, extra) in enumerate(nodes):
        if op == "const":
            rhs = literal(extra, precision)
        elif op == "input":
            rhs = f"i{extra[0]}[{extra[1]}]"
        else:
            rhs = _expr(op, [f"a{j}" for j in args_i], real, precision)
        lines.append(f"  const {real} a{i} = {rhs};")
    written = set()
    for o, nz, node in outputs:
        lines.append(f"  o{o}[{nz}] = a{node};")
        written.add((o, nz))
    for o in range(fn.n_out()):
        for nz in range(fn.nnz_out(o)):
            if (o, nz) not in written:
                lines.append(f"  o{o}[{nz}] = 0;")
    lines.append("}")
    return "\n".join(lines) + "\n"


def operations(fn: ca.Function) -> int:
    """The number of operations :func:`c_function` writes for ``fn`` (inputs, constants
    and outputs not counted)."""
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    nodes, _ = _program(fn)
    return sum(op not in ("const", "input") for op, _, _ in nodes)
