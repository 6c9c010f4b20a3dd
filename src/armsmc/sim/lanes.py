"""Lanes: ``L`` candidates of a population in one pass of the RK4 step, as C vector code.

:func:`lanes_source` reads the instruction list of the expanded SX step function
(``Function.n_instructions``, ``instruction_id/input/output/constant``, as
:mod:`armsmc.analysis.interval` walks it) and writes every operation once over a vector of
``L`` doubles (GCC vector extensions), one lane per candidate: the gains and the state are
per lane, the arm, plant, configuration and the input ``u = (t_k, d_k)`` are shared. The
divergence latch of the step is an operation like any other, so it latches lane by lane: a
candidate that diverged keeps its frozen state and neither stops nor poisons its
neighbours (a group stops early only once all its lanes have diverged, which changes
nothing, since a diverged lane's state no longer moves).

Two modes (:data:`MODES`):

``exact``
    Arithmetic, comparisons and selections vectorised; every libm call (``sin``, ``cos``,
    ``pow``, ``tanh``, …) made per lane on the same scalar libm as the scalar library, and
    ``fmin``/``fmax``/``sign`` written with glibc's exact semantics (NaN, signed zeros).
    With contraction off (``-ffp-contract=off``: no fused multiply-adds) every lane computes
    exactly what the scalar step computes, bit for bit (tested), so ``J``, the divergence
    flags and times equal the scalar path's: what ``reproduce`` and the campaigns use.
``vector``
    The libm calls go to glibc's libmvec (``_ZGVdN4v_sin`` … on AVX2, ``_ZGVbN2v_sin`` …
    otherwise), which are within 4 ulp of the scalar functions and not equal to them:
    results differ in the last bits (smooth laws: ~1e-14 relative in ``J``, tested to
    1e-12; with ``sign`` switching a flipped decision can move ``J`` further: 4 % on one
    Panda candidate of the committed bench).

Each library holds the step twice, once for SSE2 (the x86-64 baseline; vectors of ``L``
doubles split into pairs) and once with ``__attribute__((target("avx2")))``; the driver
picks the AVX2 one when ``__builtin_cpu_supports("avx2")`` says so (never ``-march=native``:
one portable library, the same bits on every x86-64 machine in exact mode); where the CPU
has no AVX2, :meth:`armsmc.sim.codegen.Library.lanes` runs the scalar loop instead (the SSE2
step was measured slower than it). A group short of ``L`` candidates fills its other lanes
with copies of its last candidate (dropped; in exact mode their libm calls are skipped).
The population is cut into one share per thread, each into groups of ``L`` and one
partial group, taken by the threads from a shared counter (full groups first): 20
candidates on 2 threads run as 4 + 4 + 2 each rather than 3 groups against 2.

The entry point ``armsmc_lanes_batch`` has the arguments and output of the scalar
``armsmc_run_batch`` (:mod:`armsmc.sim.driver`), so :meth:`armsmc.sim.codegen.Library.call`
uses it in place of the scalar loop for ``armsmc_batch`` (:func:`load_lanes`).
"""

from __future__ import annotations

import ctypes
import warnings
from functools import lru_cache

import casadi as ca
import numpy as np

from ..errors import BuildError, ParameterError, check_choice
from .driver import sizes

__all__ = [
    "LANES", "LANE_FLAGS", "MODES", "LaneLibrary", "lane_flags", "lanes_source", "load_lanes",
]  # fmt: skip

#: Lane modes: ``exact`` (bit-identical to the scalar step) and ``vector`` (libmvec).
MODES = ("exact", "vector")
#: Default number of lanes (candidates per pass): four doubles, one AVX2 register.
LANES = 4
#: Compiler flags of a lanes library: the scalar library's, and contraction off so that no
#: ``a*b + c`` becomes a fused multiply-add in any lane (the scalar library, built for the
#: x86-64 baseline, has none either). No ``-ffast-math``, no ``-march=native``.
LANE_FLAGS = ("-O3", "-fPIC", "-shared", "-pthread", "-fno-semantic-interposition",
              "-ffp-contract=off")  # fmt: skip
#: Added for steps of more than :data:`SCHED_ABOVE` instructions: gcc's scheduler before
#: register allocation, with register pressure (no change to any result; measured: the UR5
#: step 17 against 20 ms per rollout, the paper's small step 3.3 against 2.8 ms, so not there).
SCHED_FLAGS = ("-fschedule-insns", "-fsched-pressure")
SCHED_ABOVE = 2000


def lane_flags(step: ca.Function, mode: str) -> tuple[str, ...]:
    """The compiler flags of the lanes library of ``step`` in ``mode`` (part of its cache
    key, with the source)."""
    flags = LANE_FLAGS + (SCHED_FLAGS if step.n_instructions() > SCHED_ABOVE else ())
    return flags + (("-Wl,--no-as-needed", "-lmvec") if mode == "vector" else ())


_OP = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}

#: Binary arithmetic written as the C operator (the scalar step's own expressions).
_ARITH = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
#: Unary libm functions: scalar name, and whether libmvec has a double variant.
_LIBM1 = {"sin": True, "cos": True, "tan": True, "exp": True, "log": True, "tanh": True,
          "sinh": True, "cosh": True, "atan": True, "asin": True, "acos": True,
          "expm1": True, "log1p": True, "erf": True, "floor": False, "ceil": False,
          "sqrt": False}  # fmt: skip
_LIBM2 = {"pow": "pow", "constpow": "pow", "atan2": "atan2", "fmod": "fmod",
          "hypot": "hypot", "copysign": "copysign"}  # fmt: skip
_MVEC2 = ("pow", "atan2", "hypot")
#: Operations written with vector helpers (``as_*`` in :data:`_HELPERS`).
_HELPER1 = {
    "neg": "(-{a})",
    "twice": "(2. * {a})",
    "sq": "({a} * {a})",
    "inv": "(1. / {a})",
    "fabs": "as_fabs({a})",
    "sign": "as_sign({a})",
    "not": "as_bool({a} == 0.)",
}
_HELPER2 = {"lt": "as_bool({a} < {b})", "le": "as_bool({a} <= {b})",
            "eq": "as_bool({a} == {b})", "ne": "as_bool({a} != {b})",
            "and": "as_bool(({a} != 0.) & ({b} != 0.))",
            "or": "as_bool(({a} != 0.) | ({b} != 0.))",
            "if_else_zero": "as_sel({a} != 0., {b}, ZERO)",
            "fmin": "as_fmin({a}, {b})", "fmax": "as_fmax({a}, {b})"}  # fmt: skip

_HELPERS = r"""
typedef double as_vd __attribute__((vector_size(8 * AS_L)));
typedef long long as_vl __attribute__((vector_size(8 * AS_L)));
typedef double as_v2 __attribute__((vector_size(16)));
typedef double as_v4 __attribute__((vector_size(32)));
#define ZERO ((as_vd){0})
#define AS_INLINE static inline __attribute__((always_inline))
/* every lane s (not {0} + s, which would turn -0.0 into +0.0) */
AS_INLINE as_vd as_splat(double s) {
  as_vd r;
  for (int l = 0; l < AS_L; ++l) r[l] = s;
  return r;
}
AS_INLINE as_vd as_sel(as_vl m, as_vd x, as_vd y) {
  return (as_vd)((m & (as_vl)x) | (~m & (as_vl)y));
}
/* a comparison's mask as 1.0 / 0.0, as C's (x < y) converted to double */
AS_INLINE as_vd as_bool(as_vl m) { return (as_vd)(m & (as_vl)as_splat(1.0)); }
AS_INLINE as_vd as_fabs(as_vd x) { return (as_vd)((as_vl)x & ~(as_vl)as_splat(-0.0)); }
/* casadi_sign: x < 0 ? -1 : x > 0 ? 1 : x (NaN and signed zeros pass through) */
AS_INLINE as_vd as_sign(as_vd x) {
  return as_sel(x < 0., as_splat(-1.0), as_sel(x > 0., as_splat(1.0), x));
}
/* glibc's fmin/fmax: the other operand when one is NaN, the first one when equal */
AS_INLINE as_vd as_fmin(as_vd x, as_vd y) { return as_sel((y < x) | (x != x), y, x); }
AS_INLINE as_vd as_fmax(as_vd x, as_vd y) { return as_sel((y > x) | (x != x), y, x); }
AS_INLINE double as_ssign(double x) { return x < 0 ? -1 : x > 0 ? 1 : x; }
"""


def _c_double(v: float) -> str:
    """A double as an exact C literal (hexadecimal, or INFINITY / NAN)."""
    if v != v:
        return "NAN"
    if v in (float("inf"), float("-inf")):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return float(v).hex()


def _mvec_decls(lanes: int) -> str:
    """Prototypes of the libmvec functions the vector mode may call."""
    out = []
    for f, has in _LIBM1.items():
        if has:
            out.append(f"extern as_v2 _ZGVbN2v_{f}(as_v2);")
            out.append(f'extern as_v4 _ZGVdN4v_{f}(as_v4) __attribute__((target("avx2")));')
    for f in _MVEC2:
        out.append(f"extern as_v2 _ZGVbN2vv_{f}(as_v2, as_v2);")
        out.append(f'extern as_v4 _ZGVdN4vv_{f}(as_v4, as_v4) __attribute__((target("avx2")));')
    return "\n".join(out) + "\n"


def _libm_call(fn: str, args: list[str], lanes: int, mode: str, isa: str, mvec: bool) -> str:
    """One libm operation over the lanes: per lane (``exact``) or through libmvec."""
    if mode == "vector" and mvec:
        width = 4 if isa == "avx2" else 2
        if lanes % width == 0:
            vt = "as_v4" if width == 4 else "as_v2"
            tag = ("d" if width == 4 else "b") + f"N{width}" + "v" * len(args)
            parts = []
            for c in range(lanes // width):
                sub = ", ".join(
                    f"(({vt}){{{', '.join(f'{a}[{c * width + k}]' for k in range(width))}}})"
                    for a in args
                )
                parts.append(f"_ZGV{tag}_{fn}({sub})")
            if len(parts) == 1:
                return f"(as_vd)({parts[0]})"
            lanes_expr = ", ".join(f"t{c}[{k}]" for c in range(len(parts)) for k in range(width))
            decl = " ".join(f"{vt} t{c} = {p};" for c, p in enumerate(parts))
            return f"({{ {decl} (as_vd){{{lanes_expr}}}; }})"
    # Lane 0 is always active; the others only when the group has them (``act``): a
    # partial group at the end of a thread's share calls libm for its own candidates only.
    items = ", ".join(
        (f"{fn}({', '.join(f'{a}[{k}]' for a in args)})" if k == 0
         else f"({k} < act ? {fn}({', '.join(f'{a}[{k}]' for a in args)}) : 0.)")
        for k in range(lanes)
    )  # fmt: skip
    return f"((as_vd){{{items}}})"


_SCALAR1 = {
    "neg": "(-{a})",
    "twice": "(2. * {a})",
    "sq": "({a} * {a})",
    "inv": "(1. / {a})",
    "fabs": "fabs({a})",
    "sign": "as_ssign({a})",
    "not": "(double)(!{a})",
}
_SCALAR2 = {"lt": "(double)({a} < {b})", "le": "(double)({a} <= {b})",
            "eq": "(double)({a} == {b})", "ne": "(double)({a} != {b})",
            "and": "(double)({a} && {b})", "or": "(double)({a} || {b})",
            "if_else_zero": "({a} ? {b} : 0.)", "fmin": "fmin({a}, {b})",
            "fmax": "fmax({a}, {b})"}  # fmt: skip


def _op_expr(op: str, a: str, b: str | None, args: list[str], lanes, mode, isa, uniform) -> str:
    """The C expression of one operation, over the lanes or (``uniform``) on one double,
    the same expression the scalar step evaluates (CasADi's printing of each operation)."""
    if op in _ARITH:
        return f"({a} {_ARITH[op]} {b})"
    if uniform:
        if op in _SCALAR1:
            return _SCALAR1[op].format(a=a)
        if op in _SCALAR2:
            return _SCALAR2[op].format(a=a, b=b)
        if op in _LIBM1:
            return f"{op}({a})"
        if op in _LIBM2:
            return f"{_LIBM2[op]}({', '.join(args)})"
    elif op in _HELPER1:
        return _HELPER1[op].format(a=a)
    elif op in _HELPER2:
        return _HELPER2[op].format(a=a, b=b)
    elif op == "sqrt":
        return _libm_call("sqrt", args, lanes, "exact", isa, False)
    elif op in _LIBM1:
        return _libm_call(op, args, lanes, mode, isa, _LIBM1[op])
    elif op in _LIBM2:
        fn = _LIBM2[op]
        return _libm_call(fn, args, lanes, mode, isa, fn in _MVEC2)
    raise ParameterError(f"lanes: CasADi operation {op!r} has no lane rule")


def _program(step: ca.Function):
    """The instruction list as a DAG: ``nodes[i] = (op, args, extra)`` (``args``: node
    indices; ``extra``: a constant's value or an input's ``(input, nz)``), and the outputs
    ``(output, nz, node)``. CasADi's work registers are reused; here every value has its own
    node."""
    nodes: list[tuple[str, tuple[int, ...], object]] = []
    reg: dict[int, int] = {}
    outputs = []
    for k in range(step.n_instructions()):
        op = _OP.get(step.instruction_id(k), f"#{step.instruction_id(k)}")
        ins = list(step.instruction_input(k))
        outs = list(step.instruction_output(k))
        if op == "output":
            outputs.append((outs[0], outs[1], reg[ins[0]]))
            continue
        if op == "assign":
            reg[outs[0]] = reg[ins[0]]
            continue
        if op == "const":
            nodes.append((op, (), float(step.instruction_constant(k))))
        elif op == "input":
            nodes.append((op, (), (ins[0], ins[1])))
        else:
            nodes.append((op, tuple(reg[r] for r in ins), None))
        reg[outs[0]] = len(nodes) - 1
    return nodes, outputs


def _body(step: ca.Function, lane_inputs: tuple[int, ...], lanes: int, mode: str, isa: str):
    """The statements of one step over the lanes.

    Each value is either *uniform* (it depends only on shared inputs and constants: the
    reference at ``t_k``, the step size, the arm's parameters) and then computed once, as a
    double ``s<i>``, or *varying* and computed over the lanes, as a vector ``w<i>``; a
    uniform value read by a varying operation is broadcast. Values are emitted in CasADi's
    order (a depth-first order from the outputs was measured slower: UR5 20 against 17 ms).
    """
    nodes, outputs = _program(step)
    uniform = [True] * len(nodes)
    for i, (op, args, extra) in enumerate(nodes):
        if op == "input":
            uniform[i] = extra[0] not in lane_inputs
        elif op != "const":
            uniform[i] = all(uniform[a] for a in args)
    lines = []
    add = lines.append

    def read(a: int, want_uniform: bool) -> str:
        if not uniform[a]:
            return f"w{a}"
        return f"s{a}" if want_uniform else f"as_splat(s{a})"

    for i, (op, args, extra) in enumerate(nodes):
        if op == "const":
            add(f"  const double s{i} = {_c_double(extra)};")
        elif op == "input":
            src, nz = extra
            add(f"  const as_vd w{i} = in{src}[{nz}];" if not uniform[i]
                else f"  const double s{i} = in{src}[{nz}];")  # fmt: skip
        else:
            u = uniform[i]
            a = [read(x, u) for x in args]
            expr = _op_expr(op, a[0], a[1] if len(a) > 1 else None, a, lanes, mode, isa, u)
            add(f"  const double s{i} = {expr};" if u else f"  const as_vd w{i} = {expr};")
    for o, nz, node in outputs:
        add(f"  out{o}[{nz}] = {read(node, False)};")
    return "\n".join(lines)


def lanes_source(
    step: ca.Function,
    *,
    lanes: int = LANES,
    mode: str = "exact",
    lane_inputs: tuple[int, ...] = (0, 1),
    nominal: bool = False,
) -> str:
    """The C source of a lanes library for the RK4 step ``step`` (an SX function, or one
    that expands to it; the signature of :func:`armsmc.sim.codegen.step_function`).

    Parameters
    ----------
    step : casadi.Function
        ``armsmc_step(X, p, arm, plant, cfg, sc, u) -> X+`` with dense inputs and output.
    lanes : int
        Candidates per pass (``L``; even).
    mode : {"exact", "vector"}
        See the module docstring.
    lane_inputs : tuple of int
        The inputs that differ between lanes (the state and the gains); the others are
        shared by all lanes.
    nominal : bool
        The step is of a ``nominal_plant`` spec: the driver then returns NaN for a plant
        other than the nominal model or a finite torque limit, as the scalar driver does.
    """
    check_choice("mode", mode, MODES)
    if isinstance(lanes, bool) or not isinstance(lanes, int) or lanes < 2 or lanes % 2:
        raise ParameterError(f"lanes must be an even integer >= 2; got {lanes!r}")
    if not step.is_a("SXFunction"):
        step = step.expand()
    for i in range(step.n_in()):
        if step.nnz_in(i) != step.numel_in(i):
            raise ParameterError(f"lanes: input {step.name_in(i)!r} of the step is not dense")
    if step.n_out() != 1 or step.nnz_out(0) != step.numel_out(0):
        raise ParameterError("lanes: the step must have one dense output")
    sz = sizes({"armsmc_step": step})
    head = [
        f"/* armsmc lanes: {lanes} candidates per pass of {step.name()}, mode {mode}. */",
        "#include <math.h>",
        "#include <stdlib.h>",
        "#include <pthread.h>",
        f"#define AS_L {lanes}",
        *(f"#define AS_{k} {v}" for k, v in sz.items()),
        "#define AS_NQ (2 * AS_NJ)",
        "#define AS_FLAG (AS_NQ + AS_NJ)",
        "#define AS_TDIV (AS_FLAG + 1)",
        f"#define AS_NOMINAL {int(nominal)}",
        "#define AS_NOUT (1 + AS_NJ + 2 + AS_NQ)",
        _HELPERS,
        _mvec_decls(lanes) if mode == "vector" else "",
    ]
    args = []
    for i in range(step.n_in()):
        t = "const as_vd *restrict" if i in lane_inputs else "const double *restrict"
        args.append(f"{t} in{i}")
    args.append("as_vd *restrict out0")
    args.append("int act")
    sig = ", ".join(args)
    fns = []
    for isa, attr in (("avx2", ' __attribute__((target("avx2")))'), ("base", "")):
        fns.append(
            f"static void{attr} as_lstep_{isa}({sig}) {{\n"
            + _body(step, tuple(lane_inputs), lanes, mode, isa)
            + "\n}\n"
        )
    return "\n".join(head) + "\n" + "\n".join(fns) + _DRIVER


_DRIVER = r"""
/* ---- the lanes driver: groups of AS_L candidates, threads over groups ---- */
typedef void (*as_lstep_t)(const as_vd *restrict, const as_vd *restrict,
                           const double *restrict, const double *restrict,
                           const double *restrict, const double *restrict,
                           const double *restrict, as_vd *restrict, int);

static int as_inputs_ok(const double *arm, const double *plant, const double *cfg) {
  if (!AS_NOMINAL) return 1;
  for (int i = 0; i < AS_NARM; ++i)
    if (!(plant[i] == arm[i])) return 0;
  for (int i = 1; i <= AS_NJ; ++i)
    if (!(cfg[i] == INFINITY)) return 0;
  return 1;
}

/* the scalar driver's as_outputs, for one lane's final state */
static void as_outputs(const double *x, double *out) {
  int i, div = x[AS_FLAG] > 0;
  double J = 0.0;
  for (i = 0; i < AS_NJ; ++i) J = i == 0 ? sqrt(x[AS_NQ]) : J + sqrt(x[AS_NQ + i]);
  out[0] = div ? INFINITY : J;
  for (i = 0; i < AS_NJ; ++i) out[1 + i] = div ? INFINITY : x[AS_NQ + i];
  out[1 + AS_NJ] = x[AS_FLAG];
  out[2 + AS_NJ] = x[AS_TDIV];
  for (i = 0; i < AS_NQ; ++i) out[3 + AS_NJ + i] = x[i];
}

typedef struct {
  as_lstep_t step;
  long long n, nitems;
  const long long *first; /* item i: candidates first[i] … first[i] + act[i] - 1 */
  const int *act;
  const double *x0, *P, *arm, *plant, *cfg, *sc, *U;
  double *out;
  long long *next;
} as_ljob;

/* Candidates first … first + act - 1 (act <= AS_L) in one group of lanes; the unused lanes
 * copy the last candidate and skip its libm calls (exact mode); their results are dropped. */
static void as_lgroup(const as_ljob *job, long long first, int act) {
  as_vd buf[2][AS_NX], P[AS_NP];
  long long k;
  int i, l, a = 0;
  for (l = 0; l < AS_L; ++l) {
    long long j = first + (l < act ? l : act - 1);
    for (i = 0; i < AS_NP; ++i) P[i][l] = job->P[AS_NP * j + i];
    for (i = 0; i < AS_NX; ++i) buf[0][i][l] = i < AS_NQ ? job->x0[i] : 0.0;
  }
  for (k = 0; k < job->n; ++k) {
    job->step(buf[a], P, job->arm, job->plant, job->cfg, job->sc, job->U + AS_NU * k,
              buf[1 - a], act);
    a = 1 - a;
    int all = 1;
    for (l = 0; l < act; ++l) all &= buf[a][AS_FLAG][l] > 0;
    if (all) break; /* every candidate diverged: their states no longer change */
  }
  for (l = 0; l < act; ++l) {
    double x[AS_NX];
    for (i = 0; i < AS_NX; ++i) x[i] = buf[a][i][l];
    as_outputs(x, job->out + AS_NOUT * (first + l));
  }
}

static void *as_lworker(void *arg) {
  const as_ljob *job = arg;
  for (;;) {
    long long i = __atomic_fetch_add(job->next, 1, __ATOMIC_RELAXED);
    if (i >= job->nitems) break;
    as_lgroup(job, job->first[i], job->act[i]);
  }
  return NULL;
}

/* 1 when the AVX2 step runs on this CPU (what armsmc_lanes_batch picks with isa < 0). */
int armsmc_lanes_avx2(void) {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") ? 1 : 0;
}

int armsmc_lanes_size(void) { return AS_L; }

/* armsmc_run_batch's arguments and output; isa: 1 AVX2, 0 SSE2, < 0 the best this CPU has.
 * The population is cut into one contiguous share per thread (sizes differing by at most
 * one), each share into groups of AS_L and one partial group; the threads take the groups
 * from a shared counter, full groups first, so that they finish together on idle cores and
 * a thread slowed by other work takes fewer. */
int armsmc_lanes_batch(long long n, long long npop, long long nthreads, const double *x0,
                       const double *P, const double *arm, const double *plant,
                       const double *cfg, const double *sc, const double *U, double *out,
                       long long isa) {
  long long t, started = 0, next = 0, nitems = 0, start = 0;
  if (npop < 1) return 0;
  if (!as_inputs_ok(arm, plant, cfg)) {
    for (long long k = 0; k < npop * AS_NOUT; ++k) out[k] = NAN;
    return 0;
  }
  if (isa < 0) isa = armsmc_lanes_avx2();
  if (nthreads > npop) nthreads = npop;
  if (nthreads < 1) nthreads = 1;
  long long cap = npop / AS_L + nthreads + 1;
  long long *first = calloc((size_t)cap, sizeof(*first));
  int *act = calloc((size_t)cap, sizeof(*act));
  pthread_t *th = calloc((size_t)nthreads, sizeof(*th));
  if (!first || !act || !th) { free(first); free(act); free(th); return 2; }
  for (int pass = 0; pass < 2; ++pass) { /* full groups, then the partial ones */
    start = 0;
    for (t = 0; t < nthreads; ++t) {
      long long count = npop / nthreads + (t < npop % nthreads ? 1 : 0), g;
      for (g = 0; g + AS_L <= count; g += AS_L)
        if (pass == 0) { first[nitems] = start + g; act[nitems++] = AS_L; }
      if (pass == 1 && g < count) { first[nitems] = start + g; act[nitems++] = (int)(count - g); }
      start += count;
    }
  }
  as_ljob job = {isa ? as_lstep_avx2 : as_lstep_base, n, nitems, first, act,
                 x0, P, arm, plant, cfg, sc, U, out, &next};
  for (t = 1; t < nthreads; ++t, ++started)
    if (pthread_create(&th[t], NULL, as_lworker, &job)) break;
  as_lworker(&job);
  for (t = 1; t <= started; ++t) pthread_join(th[t], NULL);
  free(first); free(act); free(th);
  return 0;
}
"""


class LaneLibrary:
    """A compiled lanes library: :meth:`batch` has the inputs and output of the scalar
    ``armsmc_run_batch`` (one row of ``3 + 3 n`` numbers per candidate)."""

    def __init__(self, path, mode: str, lanes: int) -> None:
        self.path, self.mode, self.lanes = path, mode, lanes
        self.dll = ctypes.CDLL(str(path))
        dp, i64 = ctypes.POINTER(ctypes.c_double), ctypes.c_longlong
        self._batch = self.dll.armsmc_lanes_batch
        self._batch.argtypes = [i64, i64, i64] + [dp] * 8 + [i64]
        self._batch.restype = ctypes.c_int
        self.avx2 = bool(self.dll.armsmc_lanes_avx2())

    def batch(self, n, x0, P, arm, plant, cfg, sc, U, threads: int, isa: int = -1) -> np.ndarray:
        """Rollouts of the columns of ``P`` (Fortran order, ``n_p x npop``): ``(npop, 3 + 3
        n_j)`` as the scalar batch; ``isa`` 1 forces the AVX2 step, 0 the SSE2 one."""
        from .build import _ptr

        npop = P.shape[1]
        nout = 3 + 3 * (x0.size // 2)
        out = np.empty((npop, nout))
        flag = self._batch(n, npop, threads, _ptr(x0), _ptr(P), _ptr(arm), _ptr(plant),
                           _ptr(cfg), _ptr(sc), _ptr(U), _ptr(out), isa)  # fmt: skip
        if flag:
            raise BuildError(f"armsmc_lanes_batch failed (return flag {flag})")
        return out


_WARNED = False


@lru_cache(maxsize=32)
def _load(step: ca.Function, mode: str, lanes: int, nominal: bool) -> LaneLibrary | None:
    global _WARNED
    from .build import compile_library

    try:
        source = lanes_source(step, lanes=lanes, mode=mode, nominal=nominal)
        return LaneLibrary(compile_library(source, flags=lane_flags(step, mode)), mode, lanes)
    except (BuildError, OSError, ParameterError) as exc:
        if not _WARNED:
            warnings.warn(
                f"lanes unavailable ({exc}); populations run on the scalar loop",
                RuntimeWarning,
                stacklevel=3,
            )
            _WARNED = True
        return None


def load_lanes(
    step: ca.Function, mode: str = "exact", lanes: int = LANES, *, nominal: bool = False
) -> LaneLibrary | None:
    """The compiled lanes library of ``step`` (from the content-hash cache, compiled on
    first use; the source holds the mode and the lane count, the hash the flags), or
    ``None`` with one warning when it cannot be built (the caller runs the scalar loop)."""
    check_choice("mode", mode, MODES)
    return _load(step, mode, int(lanes), bool(nominal))
