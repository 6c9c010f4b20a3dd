"""The floor of one rollout, for ``armsmc bench``: the operations of one RK4 step (counted in
the generated step function's SX instruction list), what this CPU needs per operation
(measured by small C programs built with the rollouts' compiler and flags), the throughput
floor and the latency bound (the longest dependent chain from one step to the next)."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ParameterError

__all__ = ["critical_path", "floor_estimate", "libm_costs", "op_counts", "simd_costs"]


def _cpuinfo() -> dict[str, str]:
    info: dict[str, str] = {}
    cores = set()
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return info
    block: dict[str, str] = {}
    for line in [*text.splitlines(), ""]:
        if not line.strip():
            if block:
                cores.add(
                    (
                        block.get("physical id", "0"),
                        block.get("core id", block.get("processor", "0")),
                    )
                )
                for k in ("model name", "cpu MHz", "cache size", "flags"):
                    if k in block and k not in info:
                        info[k] = block[k]
            block = {}
            continue
        if ":" in line:
            k, v = line.split(":", 1)
            block[k.strip()] = v.strip()
    info["physical cores"] = str(len(cores))
    return info


#: CasADi operation codes by category, for :func:`op_counts`.
def _op_groups() -> dict[str, tuple[int, ...]]:
    import casadi as ca

    def ops(*names):
        return tuple(getattr(ca, f"OP_{n}") for n in names if hasattr(ca, f"OP_{n}"))

    return {
        "pow": ops("POW", "CONSTPOW"),
        "sin": ops("SIN"),
        "cos": ops("COS"),
        "other_libm": ops("TANH", "EXP", "LOG", "SQRT", "ATAN2", "TAN", "ASIN", "ACOS", "ATAN"),
        "div": ops("DIV"),
        "arith": ops(
            "ADD",
            "SUB",
            "MUL",
            "NEG",
            "SQ",
            "TWICE",
            "FABS",
            "SIGN",
            "FMIN",
            "FMAX",
            "LT",
            "LE",
            "EQ",
            "NE",
            "NOT",
            "AND",
            "OR",
            "IF_ELSE_ZERO",
            "INV",
            "COPYSIGN",
            "FLOOR",
            "CEIL",
            "FMOD",
        ),
        "data": ops("CONST", "INPUT", "OUTPUT", "PARAMETER"),
    }


def op_counts(step) -> dict[str, int]:
    """Operations of one evaluation of an SX function (e.g. ``armsmc_step``) by category.

    The SX instruction list is the generated C function statement by statement, so this is
    the count of ``pow``, ``sin``, ``cos``, other libm calls, divisions, other arithmetic
    and comparisons, and data moves (constants, inputs, outputs) of the generated code.
    """
    groups = _op_groups()
    where = {op: name for name, codes in groups.items() for op in codes}
    counts = dict.fromkeys(groups, 0)
    counts["unknown"] = 0
    for k in range(step.n_instructions()):
        counts[where.get(step.instruction_id(k), "unknown")] += 1
    return counts


_MICRO_C = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}
static volatile double sink;
static void report(const char *name, double best, long n) {
  printf("%s %.6g\n", name, best / n * 1e9);
}
#define BEST(NAME, INIT, BODY, RESULT)                                      \
  {                                                                         \
    double best = 1e9;                                                      \
    for (int r = 0; r < 5; ++r) {                                           \
      INIT;                                                                 \
      double t0 = now();                                                    \
      for (long i = 0; i < n; ++i) { BODY; }                                \
      t0 = now() - t0;                                                      \
      sink = (RESULT);                                                      \
      if (t0 < best) best = t0;                                             \
    }                                                                       \
    report(NAME, best, n);                                                  \
  }
int main(int argc, char **argv) {
  long n = atol(argv[1]);
  const double x = 0.37, y = 0.0031, c = 0.999999, d = 1e-7;
  double acc, a0, a1, a2, a3, a4, a5, a6, a7;
  BEST("pow_ns", acc = 0, acc += pow(x + i * 1e-9, y), acc)
  BEST("sincos_ns", acc = 0, double a = x + i * 1e-7; acc += sin(a) + cos(a), acc)
  BEST("sin_ns", acc = 0, acc += sin(x + i * 1e-7), acc)
  BEST("div_ns", acc = 0, acc += 1.0 / (x + i * 1e-9), acc)
  BEST("flop_x16_ns", (a0 = 1, a1 = 1.1, a2 = 1.2, a3 = 1.3, a4 = 1.4, a5 = 1.5, a6 = 1.6,
       a7 = 1.7), (a0 = a0 * c + d, a1 = a1 * c + d, a2 = a2 * c + d, a3 = a3 * c + d,
       a4 = a4 * c + d, a5 = a5 * c + d, a6 = a6 * c + d, a7 = a7 * c + d),
       a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7)
  BEST("flop_chain_x2_ns", a0 = 1, a0 = a0 * c + d, a0)
  /* Latencies: each call's argument is the previous call's result (plus one multiply
     and one add, which the caller subtracts), values held near 0.37 by k = 1e-3. */
  const double k = 1e-3, m = 1.125;
  BEST("pow_chain_ns", a0 = x, a0 = pow(a0, m) * k + x, a0)
  BEST("sincos_chain_ns", a0 = x, a0 = (sin(a0) + cos(a0)) * k + x, a0)
  BEST("sin_chain_ns", a0 = x, a0 = sin(a0) * k + x, a0)
  BEST("div_chain_ns", a0 = x, a0 = x / (a0 + 1.5), a0)
  return 0;
}
"""


def libm_costs(n: int = 2_000_000) -> dict[str, float]:
    """What this CPU needs per ``pow``, ``sin``+``cos``, ``sin``, division and plain
    floating-point operation (throughput of independent operations, and the latency of a
    dependent chain), measured by a small C program built with the same compiler and
    optimisation flags as the rollouts (best of 5 runs of ``n`` iterations)."""
    from ..sim import codegen

    cc = codegen.compiler()
    if cc is None:
        raise ParameterError("the floor estimate needs a C compiler")
    flags = [f for f in codegen.CFLAGS if f not in ("-shared", "-fPIC")]
    with tempfile.TemporaryDirectory(prefix="armsmc-bench-") as tmp:
        src, exe = Path(tmp) / "micro.c", Path(tmp) / "micro"
        src.write_text(_MICRO_C)
        subprocess.run(
            [cc, *flags, str(src), "-o", str(exe), "-lm"],
            check=True,
            capture_output=True,
            timeout=120,
        )
        out = subprocess.run(
            [str(exe), str(n)], check=True, capture_output=True, text=True, timeout=600
        ).stdout
    vals = {k: float(v) for k, v in (ln.split() for ln in out.splitlines() if ln.strip())}
    flop_lat = vals["flop_chain_x2_ns"] / 2.0
    return {
        "pow_ns": vals["pow_ns"],
        "sincos_ns": vals["sincos_ns"],
        "sin_ns": vals["sin_ns"],
        "div_ns": vals["div_ns"],
        "flop_ns": vals["flop_x16_ns"] / 16.0,
        "flop_latency_ns": flop_lat,
        # Latencies of dependent calls (the chain's multiply and add taken off).
        "pow_latency_ns": max(vals["pow_chain_ns"] - 2 * flop_lat, flop_lat),
        "sincos_latency_ns": max(vals["sincos_chain_ns"] - 3 * flop_lat, flop_lat),
        "sin_latency_ns": max(vals["sin_chain_ns"] - 2 * flop_lat, flop_lat),
        "div_latency_ns": max(vals["div_chain_ns"] - flop_lat, flop_lat),
    }


_MICRO_SIMD_C = r"""
#include <immintrin.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
__m256d _ZGVdN4vv_pow(__m256d, __m256d);
__m256d _ZGVdN4v_sin(__m256d);
__m256d _ZGVdN4v_cos(__m256d);
static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}
#define M 4096
static double a[M], b[M], r[M];
static volatile double sink;
#define BEST(NAME, BODY)                                                     \
  {                                                                          \
    double best = 1e9;                                                       \
    for (int rep = 0; rep < reps; ++rep) {                                   \
      double t0 = now();                                                     \
      for (int i = 0; i < M; i += 4) { BODY; }                               \
      t0 = now() - t0;                                                       \
      sink = r[rep % M];                                                     \
      if (t0 < best) best = t0;                                              \
    }                                                                        \
    printf("%s %.6g\n", NAME, best / M * 1e9);                               \
  }
int main(int argc, char **argv) {
  int reps = atoi(argv[1]);
  for (int i = 0; i < M; ++i) { a[i] = 1e-6 + i * 1.3e-3; b[i] = 0.0031 + (i % 7) * 0.5; }
  BEST("pow_ns", _mm256_storeu_pd(r + i, _ZGVdN4vv_pow(_mm256_loadu_pd(a + i),
                                                        _mm256_loadu_pd(b + i))))
  long long worst = 0;
  for (int i = 0; i < M; ++i) {
    double s = pow(a[i], b[i]);
    long long x, y;
    memcpy(&x, &r[i], 8);
    memcpy(&y, &s, 8);
    if (llabs(x - y) > worst) worst = llabs(x - y);
  }
  printf("pow_max_ulp %lld\n", worst);
  BEST("sincos_ns", __m256d x = _mm256_loadu_pd(a + i);
       _mm256_storeu_pd(r + i, _mm256_add_pd(_ZGVdN4v_sin(x), _ZGVdN4v_cos(x))))
  BEST("sin_ns", _mm256_storeu_pd(r + i, _ZGVdN4v_sin(_mm256_loadu_pd(a + i))))
  BEST("div_ns", _mm256_storeu_pd(r + i, _mm256_div_pd(_mm256_set1_pd(1.0),
                                                       _mm256_loadu_pd(a + i))))
  {
    __m256d c = _mm256_set1_pd(0.999999), d = _mm256_set1_pd(1e-7);
    __m256d x0 = _mm256_set1_pd(1), x1 = x0, x2 = x0, x3 = x0, x4 = x0, x5 = x0, x6 = x0,
            x7 = x0;
    double best = 1e9;
    long n = 200000;
    for (int rep = 0; rep < 5; ++rep) {
      double t0 = now();
      for (long i = 0; i < n; ++i) {
        x0 = _mm256_add_pd(_mm256_mul_pd(x0, c), d); x1 = _mm256_add_pd(_mm256_mul_pd(x1, c), d);
        x2 = _mm256_add_pd(_mm256_mul_pd(x2, c), d); x3 = _mm256_add_pd(_mm256_mul_pd(x3, c), d);
        x4 = _mm256_add_pd(_mm256_mul_pd(x4, c), d); x5 = _mm256_add_pd(_mm256_mul_pd(x5, c), d);
        x6 = _mm256_add_pd(_mm256_mul_pd(x6, c), d); x7 = _mm256_add_pd(_mm256_mul_pd(x7, c), d);
      }
      t0 = now() - t0;
      double o[4];
      __m256d lo = _mm256_add_pd(_mm256_add_pd(x0, x1), _mm256_add_pd(x2, x3));
      __m256d hi = _mm256_add_pd(_mm256_add_pd(x4, x5), _mm256_add_pd(x6, x7));
      _mm256_storeu_pd(o, _mm256_add_pd(lo, hi));
      sink = o[0];
      if (t0 < best) best = t0;
    }
    printf("flop_ns %.6g\n", best / (n * 64.0) * 1e9);
  }
  return 0;
}
"""


def simd_costs(reps: int = 200) -> dict[str, float] | None:
    """Per-element costs of the same operations evaluated four at a time (AVX2 vectors,
    glibc's ``libmvec`` for ``pow``, ``sin``, ``cos``), as if four rollouts of a batch ran in
    the lanes of one vector; ``pow_max_ulp`` is the largest difference of libmvec's ``pow``
    from the scalar ``pow`` on the test arguments. None when the CPU, the compiler or the C
    library cannot do it. An estimate for the floor section only: the rollouts do not use it.
    """
    from ..sim import codegen

    cc = codegen.compiler()
    if cc is None or "avx2" not in _cpuinfo().get("flags", "").split():
        return None
    flags = [f for f in codegen.CFLAGS if f not in ("-shared", "-fPIC")]
    with tempfile.TemporaryDirectory(prefix="armsmc-bench-") as tmp:
        src, exe = Path(tmp) / "simd.c", Path(tmp) / "simd"
        src.write_text(_MICRO_SIMD_C)
        build = subprocess.run(
            [
                cc,
                *flags,
                "-mavx2",
                "-mfma",
                "-ffp-contract=off",
                str(src),
                "-o",
                str(exe),
                "-lmvec",
                "-lm",
            ],
            capture_output=True,
            timeout=120,
        )
        if build.returncode != 0:
            return None
        run_ = subprocess.run([str(exe), str(reps)], capture_output=True, text=True, timeout=600)
        if run_.returncode != 0:
            return None
    return {k: float(v) for k, v in (ln.split() for ln in run_.stdout.splitlines() if ln.strip())}


def floor_estimate(counts: dict[str, int], costs: dict[str, float]) -> dict[str, float]:
    """Lower bound of the time per step: every libm call at its measured cost, every
    division and other arithmetic operation at the measured throughput, all overlapped
    perfectly; and the share of the libm calls in it."""
    pairs = min(counts["sin"], counts["cos"])  # gcc merges sin and cos of one argument
    single = counts["sin"] + counts["cos"] - 2 * pairs
    libm = (
        counts["pow"] * costs["pow_ns"]
        + pairs * costs["sincos_ns"]
        + (single + counts["other_libm"]) * costs["sin_ns"]
    )
    arith = counts["div"] * costs["div_ns"] + counts["arith"] * costs["flop_ns"]
    return {
        "libm_ns": libm,
        "arith_ns": arith,
        "step_ns": libm + arith,
        "libm_share": libm / (libm + arith),
    }


def critical_path(step, costs: dict[str, float], steps: int = 40) -> dict[str, float]:
    """Latency bound of a chain of RK4 steps: the steady-state time per step of the
    longest dependence path through ``step``'s SX instruction list, from the carried state
    (input 0) of one step to that of the next, every operation taking its measured latency
    (``costs`` of :func:`libm_costs`: ``pow``, ``sin``/``cos`` (one ``sincos``), other libm
    calls as ``sin``, divisions, and every other operation one dependent add/multiply).

    Inputs other than the state (gains, parameters, the time and the disturbance of the
    step) are ready at once: their work overlaps with earlier steps on an out-of-order CPU.
    The recurrence is evaluated for ``steps`` steps and the growth per step over the last
    half returned as ``step_ns``; ``first_step_ns`` is the path of one step from scratch.
    If the measured time is well above this bound and near the throughput floor of
    :func:`floor_estimate`, the rollout is limited by how many operations it does, not by
    how they depend on each other.
    """
    import casadi as ca

    groups = _op_groups()
    lat = {}
    for name, key in (("pow", "pow_latency_ns"), ("sin", "sincos_latency_ns"),
                      ("cos", "sincos_latency_ns"), ("other_libm", "sin_latency_ns"),
                      ("div", "div_latency_ns")):  # fmt: skip
        for op in groups[name]:
            lat[op] = costs[key]
    default = costs["flop_latency_ns"]
    prog = [
        (step.instruction_id(k), step.instruction_input(k), step.instruction_output(k))
        for k in range(step.n_instructions())
    ]
    n_w = step.sz_w()
    t_x = np.zeros(step.nnz_in(0))
    ends = []
    for _ in range(steps):
        w = np.zeros(n_w)
        out = np.zeros(step.nnz_out(0))
        for op, ins, outs in prog:
            if op == ca.OP_CONST or op == ca.OP_PARAMETER:
                w[outs[0]] = 0.0
            elif op == ca.OP_INPUT:
                w[outs[0]] = t_x[ins[1]] if ins[0] == 0 else 0.0
            elif op == ca.OP_OUTPUT:
                if outs[0] == 0:
                    out[outs[1]] = w[ins[0]]
            else:
                w[outs[0]] = max(w[j] for j in ins if j >= 0) + lat.get(op, default)
        t_x = out
        ends.append(float(out.max()))
    half = steps // 2
    return {
        "step_ns": (ends[-1] - ends[half - 1]) / (steps - half),
        "first_step_ns": ends[0],
    }
