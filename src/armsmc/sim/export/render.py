"""The C files of an export: ``<prefix>.h``, ``<prefix>.c``, ``test_golden.c``, ``Makefile``
and ``CMakeLists.txt``.

Every symbol the library defines starts with the prefix (``<prefix>_torque``, …); its
helpers are ``static``, its data ``const`` (no writable globals), and it calls nothing but
C99's ``<math.h>``: no ``malloc``, no ``printf``, no CasADi runtime. The text here is
armsmc's own; the only names from elsewhere (joints, parameters, gains) arrive as C
identifiers (:func:`armsmc.sim.export.emit.identifiers`), the numbers from Python floats.
"""

from __future__ import annotations

from dataclasses import dataclass

from .emit import PRECISIONS, c_function, literal
from .law import ExportLaw

#: Compiler flags the export must build with (``armsmc export --check``).
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


@dataclass(frozen=True)
class Stamp:
    """What the version stamp names: armsmc's version, the arm (its digest), the gains,
    the scenario (its digest) and the precision."""

    version: str
    arm_model: str
    arm_digest: str
    scenario_digest: str
    precision: str
    gains: tuple[tuple[str, float], ...]

    def text(self, controller: str) -> str:
        gains = ",".join(f"{k}={v!r}" for k, v in self.gains)
        return (f"armsmc {self.version}; controller {controller}; arm {self.arm_model} "
                f"digest {self.arm_digest}; gains {gains}; scenario digest "
                f"{self.scenario_digest}; precision {self.precision}")  # fmt: skip


@dataclass(frozen=True)
class Tolerances:
    """The golden test's bounds on ``|Δx_i| / (1 + |x_i|)``: the torque, the reference, the
    law's state."""

    tau: float = 1e-12
    reference: float = 1e-12
    state: float = 1e-12


def _names(law: ExportLaw, what: str) -> list[str]:
    return list(getattr(law, f"{what}_names")) or [""]


def _size(k: int) -> str:
    return str(max(1, k))


def _arrays(P: str, U: str, law: ExportLaw) -> str:
    out = []
    for what, size in (("joint", f"{U}_N"), ("gain", f"{U}_NG"), ("arm", f"{U}_NA_SIZE")):
        items = ", ".join(f'"{x}"' for x in _names(law, what))
        out.append(f"static const char *const {P}_{what}_names[{size}] = {{{items}}};")
    return "\n".join(out)


def _args(P: str, U: str, *, params: bool) -> str:
    a = ", ".join(f"const {P}_real {k}[{U}_N]" for k in ("q", "dq", "qd", "dqd", "ddqd"))
    if params:
        a += f", const {P}_real gains[{U}_NG], const {P}_real arm[{U}_NA_SIZE]"
    return a + f", {P}_real tau[{U}_N]"


def header(P: str, law: ExportLaw, precision: str, version: str) -> str:
    """``<prefix>.h``."""
    U = P.upper()
    real = PRECISIONS[precision]
    lines = [
        f"/* {P}.h: a controller exported by armsmc {version} (armsmc export); do not edit.",
        " * README.md beside this file says what each function computes, the units and the",
        " * sample period the gains were tuned for. */",
        f"#ifndef {U}_H",
        f"#define {U}_H",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"typedef {real} {P}_real;",
        "",
        f"#define {U}_N {law.n} /* joints */",
        f"#define {U}_NG {len(law.gain_names)} /* gains */",
        f"#define {U}_NA {len(law.arm_names)} /* parameters of the nominal arm */",
        f"#define {U}_NA_SIZE {_size(len(law.arm_names))} /* {U}_NA, at least 1 */",
        f"#define {U}_STATEFUL {int(law.stateful)} /* 1: call {P}_step once per period */",
        f"#define {U}_DT {law.dt!r} /* the integration step the gains were tuned with [s] */",
        f"#define {U}_PERIOD {law.period!r} /* the period of one {P}_step [s] */",
        "",
        _arrays(P, U, law),
        "",
        f"/* The gains and the nominal arm {P}_torque has built in (for {P}_torque_p). */",
        f"extern const {P}_real {P}_gains[{U}_NG];",
        f"extern const {P}_real {P}_arm[{U}_NA_SIZE];",
        "/* The version stamp: armsmc version, arm digest, gains, scenario digest. */",
        f"extern const char {P}_version[];",
        "",
        "/* q_d(t), its first and second derivative, from the scenario's expressions. */",
        f"void {P}_reference({P}_real t, {P}_real qd[{U}_N], {P}_real dqd[{U}_N], "
        f"{P}_real ddqd[{U}_N]);",
    ]
    ret = "0, or non-zero with tau = 0 when an input or the result is not finite"
    if law.states == 0:
        lines += [
            "",
            f"/* The torque after the torque limits (what the plant receives); returns {ret}. */",
            f"int {P}_torque({_args(P, U, params=False)});",
            "/* The same with the gains and the nominal arm's parameters given. */",
            f"int {P}_torque_p({_args(P, U, params=True)});",
        ]
    if law.stateful:
        v = f"  {P}_real v[{U}_N]; /* the super-twisting state v */\n" if law.states else ""
        lines += [
            "",
            "/* The controller's state between calls of the step. */",
            "typedef struct {\n" + v + f"  {P}_real tau[{U}_N]; /* the torque held over the "
            f"current period */\n  {P}_real t; /* the time of the last step [s] */\n"
            f"  long k; /* steps taken */\n}} {P}_state;",
            f"void {P}_init({P}_state *st);",
            f"/* One control instant (once per {U}_PERIOD): the torque to hold until the next,",
            " * from the state then"
            + (
                f"; then v <- v + {U}_PERIOD * dv/dt (explicit Euler, dv/dt = -k2 sign(s))"
                if law.states
                else ""
            )
            + f";\n * returns {ret} (the state then unchanged). */",
            f"int {P}_step({P}_state *st, {P}_real t, {_args(P, U, params=False)});",
            f"int {P}_step_p({P}_state *st, {P}_real t, {_args(P, U, params=True)});",
        ]
    lines += ["", "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {U}_H */", ""]
    return "\n".join(lines)


_COMMON_C = r"""
static int @P@_finite(const @P@_real *x, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

static int @P@_inputs_ok(const @P@_real *q, const @P@_real *dq, const @P@_real *qd,
                         const @P@_real *dqd, const @P@_real *ddqd) {
  return @P@_finite(q, @U@_N) && @P@_finite(dq, @U@_N) && @P@_finite(qd, @U@_N) &&
         @P@_finite(dqd, @U@_N) && @P@_finite(ddqd, @U@_N);
}

/* tau = out, or 0 when the inputs (ok = 0: returns 1) or out (returns 2) are not finite. */
static int @P@_finish(int ok, const @P@_real *out, @P@_real *tau) {
  int i, good = ok && @P@_finite(out, @U@_N);
  for (i = 0; i < @U@_N; ++i) tau[i] = good ? out[i] : 0;
  return good ? 0 : ok ? 2 : 1;
}

void @P@_reference(@P@_real t, @P@_real qd[@U@_N], @P@_real dqd[@U@_N],
                   @P@_real ddqd[@U@_N]) {
  @P@_real in[1], a[@U@_N], b[@U@_N], c[@U@_N];
  int i;
  in[0] = t;
  @P@_eval_reference(in, a, b, c);
  for (i = 0; i < @U@_N; ++i) {
    qd[i] = a[i];
    dqd[i] = b[i];
    ddqd[i] = c[i];
  }
}
"""

_STATELESS_C = r"""
int @P@_torque(@ARGS@) {
  @P@_real out[@U@_N] = {0};
  int ok = @P@_inputs_ok(q, dq, qd, dqd, ddqd);
  if (ok) @P@_eval_torque(q, dq, qd, dqd, ddqd, out);
  return @P@_finish(ok, out, tau);
}

int @P@_torque_p(@ARGS_P@) {
  @P@_real out[@U@_N] = {0};
  int ok = @P@_inputs_ok(q, dq, qd, dqd, ddqd) && @P@_finite(gains, @U@_NG) &&
           @P@_finite(arm, @U@_NA);
  if (ok) @P@_eval_torque_p(q, dq, qd, dqd, ddqd, gains, arm, out);
  return @P@_finish(ok, out, tau);
}
"""

_STEP_C = r"""
void @P@_init(@P@_state *st) {
  int i;
  for (i = 0; i < @U@_N; ++i) {@INIT_V@
    st->tau[i] = 0;
  }
  st->t = 0;
  st->k = 0;
}

/* After a step: keep the state (rc = 0: the new torque, v and time) or leave it. */
static int @P@_advance(@P@_state *st, @P@_real t, int rc, const @P@_real *tau,
                       const @P@_real *v) {
  int i;
  if (rc) return rc;
  for (i = 0; i < @U@_N; ++i) {
    st->tau[i] = tau[i];@KEEP_V@
  }
@VOID_V@  st->t = t;
  st->k += 1;
  return 0;
}

int @P@_step(@P@_state *st, @P@_real t, @ARGS@) {
  @P@_real out[@U@_N] = {0}, v[@U@_N] = {0};
  int rc, ok = isfinite(t) && @P@_inputs_ok(q, dq, qd, dqd, ddqd)@V_OK@;
  if (ok) @P@_eval_torque(q, dq, qd, dqd, ddqd, @V_ARGS@out@V_OUT@);
  rc = @P@_finish(ok, out, tau);
  if (!rc && !@P@_finite(v, @U@_N)) rc = @P@_finish(0, out, tau) + 1;
  return @P@_advance(st, t, rc, tau, v);
}

int @P@_step_p(@P@_state *st, @P@_real t, @ARGS_P@) {
  @P@_real out[@U@_N] = {0}, v[@U@_N] = {0};
  int rc, ok = isfinite(t) && @P@_inputs_ok(q, dq, qd, dqd, ddqd) &&
               @P@_finite(gains, @U@_NG) && @P@_finite(arm, @U@_NA)@V_OK@;
  if (ok) @P@_eval_torque_p(q, dq, qd, dqd, ddqd, gains, arm, @V_ARGS@out@V_OUT@);
  rc = @P@_finish(ok, out, tau);
  if (!rc && !@P@_finite(v, @U@_N)) rc = @P@_finish(0, out, tau) + 1;
  return @P@_advance(st, t, rc, tau, v);
}
"""


def _fill(text: str, P: str, extra: dict[str, str] | None = None) -> str:
    U = P.upper()
    subs = {"@ARGS@": _args(P, U, params=False), "@ARGS_P@": _args(P, U, params=True),
            **(extra or {}), "@P@": P, "@U@": U}  # fmt: skip
    for k, v in subs.items():
        text = text.replace(k, v)
    return text


def source(P: str, law: ExportLaw, precision: str, stamp: Stamp) -> str:
    """``<prefix>.c``."""
    U = P.upper()
    real = f"{P}_real"
    ctype = PRECISIONS[precision]

    def values(xs) -> str:
        return ", ".join(literal(x, precision) for x in xs) or "0"

    parts = [
        f"/* {P}.c: a controller exported by armsmc {stamp.version} (armsmc export); do not "
        "edit.\n * Generated from the closed loop's own law (armsmc.control.laws.control), "
        "written\n * operation by operation; README.md beside this file says what it "
        "computes. */",
        f'#include "{P}.h"',
        "#include <math.h>",
        "",
        f'const char {P}_version[] = "{stamp.text(law.controller)}";',
        f"const {real} {P}_gains[{U}_NG] = {{{values(law.gains)}}};",
        f"const {real} {P}_arm[{U}_NA_SIZE] = {{{values(law.arm)}}};",
        "",
        c_function(law.torque, f"{P}_eval_torque", ctype, precision),
        c_function(law.torque_p, f"{P}_eval_torque_p", ctype, precision),
        c_function(law.reference, f"{P}_eval_reference", ctype, precision),
        _fill(_COMMON_C, P).strip("\n") + "\n",
    ]
    if law.states == 0:
        parts.append(_fill(_STATELESS_C, P).strip("\n") + "\n")
    if law.stateful:
        st = bool(law.states)
        extra = {
            "@INIT_V@": "\n    st->v[i] = 0;" if st else "",
            "@KEEP_V@": "\n    st->v[i] = v[i];" if st else "",
            "@V_OK@": f" && {P}_finite(st->v, {U}_N)" if st else "",
            "@V_ARGS@": "st->v, " if st else "",
            "@V_OUT@": ", v" if st else "",
            "@VOID_V@": "" if st else "  (void)v;\n",
        }
        parts.append(_fill(_STEP_C, P, extra).strip("\n") + "\n")
    return "\n".join(parts)


def makefile(P: str) -> str:
    """``Makefile``: the library, the golden test, ``make check``."""
    return (
        f"# Builds lib{P}.a and the golden test with nothing but a C99 compiler.\n"
        "CC ?= cc\n"
        f"CFLAGS ?= -O2 {' '.join(STRICT_FLAGS)}\n"
        "LDLIBS = -lm\n\n"
        f"all: lib{P}.a test_golden\n\n"
        f"{P}.o: {P}.c {P}.h\n\t$(CC) $(CFLAGS) -c {P}.c -o $@\n\n"
        f"lib{P}.a: {P}.o\n\t$(AR) rcs $@ {P}.o\n\n"
        f"test_golden: test_golden.c {P}.h lib{P}.a\n"
        f"\t$(CC) $(CFLAGS) test_golden.c lib{P}.a $(LDLIBS) -o $@\n\n"
        "check: test_golden\n\t./test_golden golden.csv\n\n"
        f"clean:\n\trm -f {P}.o lib{P}.a test_golden\n\n"
        ".PHONY: all check clean\n"
    )


def cmakelists(P: str) -> str:
    """``CMakeLists.txt``: the library target ``P`` and the golden test (``ctest``)."""
    return (
        "cmake_minimum_required(VERSION 3.10)\n"
        f"project({P} C)\n\n"
        "set(CMAKE_C_STANDARD 99)\n"
        "set(CMAKE_C_STANDARD_REQUIRED ON)\n"
        "set(CMAKE_C_EXTENSIONS OFF)\n\n"
        f"add_library({P} {P}.c)\n"
        f"target_include_directories({P} PUBLIC ${{CMAKE_CURRENT_SOURCE_DIR}})\n"
        "if(NOT MSVC)\n"
        f"  target_compile_options({P} PRIVATE -Wall -Wextra -pedantic)\n"
        f"  target_link_libraries({P} PUBLIC m)\n"
        "endif()\n\n"
        "enable_testing()\n"
        "add_executable(test_golden test_golden.c)\n"
        f"target_link_libraries(test_golden PRIVATE {P})\n"
        "add_test(NAME golden COMMAND test_golden ${CMAKE_CURRENT_SOURCE_DIR}/golden.csv)\n"
    )
