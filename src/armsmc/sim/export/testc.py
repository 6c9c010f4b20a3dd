"""``test_golden.c``: every row of ``golden.csv`` through the exported library.

The test reads the CSV (path as its first argument, default ``golden.csv``), checks the
header, and for every row compares ``|Δx_i| / (1 + |x_i|)`` with the tolerances compiled
in (``-D<PREFIX>_TOL_TAU=…`` etc. override them): the reference, the torque of
``_torque`` and ``_torque_p`` (with the built-in gains and arm), and for a law with state
the torque and state of ``_step``/``_step_p`` along each sequence from ``_init``. It checks
that a non-finite input gives a non-zero return and a zero torque. ``--time`` adds the time
per call. The last line is ``PASS`` or ``FAIL``; the exit code 0 or 1.
"""

from __future__ import annotations

from .law import ExportLaw
from .render import Tolerances

_MAIN = r"""/* test_golden.c: golden.csv through the exported @P@ library (armsmc export). */
#include "@P@.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef @U@_TOL_TAU
#define @U@_TOL_TAU @TOL_TAU@
#endif
#ifndef @U@_TOL_REF
#define @U@_TOL_REF @TOL_REF@
#endif
#ifndef @U@_TOL_STATE
#define @U@_TOL_STATE @TOL_STATE@
#endif

#define N @U@_N
#define NCOL @NCOL@
#define LINE 65536

static const char *const header = "@HEADER@";
static double worst[3];
static long failures;

/* Column offsets of a row. */
enum { KIND, SEQ, T, Q, DQ = Q + N, QD = DQ + N, DQD = QD + N, DDQD = DQD + N,
       TAU = DDQD + N, S = TAU + N, V = S + N };

static void compare(long row, const char *what, const @P@_real *got, const double *want,
                    double tol, int slot) {
  int i;
  for (i = 0; i < N; ++i) {
    double d = fabs((double)got[i] - want[i]) / (1.0 + fabs(want[i]));
    if (!(d <= worst[slot])) worst[slot] = d; /* NaN counts as the worst */
    if (!(d <= tol)) {
      if (failures < 10)
        fprintf(stderr, "row %ld: %s[%d] = %.17g, expected %.17g (|d|/(1+|x|) = %.3g > %.3g)\n",
                row, what, i + 1, (double)got[i], want[i], d, tol);
      ++failures;
    }
  }
}

static void take(const double *row, int at, @P@_real *x) {
  int i;
  for (i = 0; i < N; ++i) x[i] = (@P@_real)row[at + i];
}

static double *read_rows(const char *path, long *count) {
  static char line[LINE];
  FILE *f = fopen(path, "r");
  double *rows = NULL;
  long cap = 0, n = 0;
  if (!f) { fprintf(stderr, "cannot open %s\n", path); return NULL; }
  if (!fgets(line, LINE, f) || strncmp(line, header, strlen(header)) != 0 ||
      (line[strlen(header)] != '\n' && line[strlen(header)] != '\r')) {
    fprintf(stderr, "%s: the header is not this export's\n", path);
    fclose(f);
    return NULL;
  }
  while (fgets(line, LINE, f)) {
    char *p = line, *end;
    int c;
    if (n == cap) {
      double *grown = realloc(rows, (size_t)(cap = cap ? 2 * cap : 1024) * NCOL * sizeof(double));
      if (!grown) { free(rows); fclose(f); return NULL; }
      rows = grown;
    }
    for (c = 0; c < NCOL; ++c) {
      rows[n * NCOL + c] = strtod(p, &end);
      if (end == p) { fprintf(stderr, "%s: row %ld, column %d\n", path, n + 1, c + 1);
                      free(rows); fclose(f); return NULL; }
      p = *end == ',' ? end + 1 : end;
    }
    ++n;
  }
  fclose(f);
  *count = n;
  return rows;
}

static void check_row(long r, const double *row) {
  @P@_real t = (@P@_real)row[T], q[N], dq[N], qd[N], dqd[N], ddqd[N], a[N], b[N], c[N];
  take(row, Q, q); take(row, DQ, dq); take(row, QD, qd); take(row, DQD, dqd);
  take(row, DDQD, ddqd);
  @P@_reference(t, a, b, c);
  compare(r, "qd", a, row + QD, @U@_TOL_REF, 1);
  compare(r, "dqd", b, row + DQD, @U@_TOL_REF, 1);
  compare(r, "ddqd", c, row + DDQD, @U@_TOL_REF, 1);
@CHECK_ROW@}

static int check_nonfinite(void) {
  @P@_real q[N] = {0}, tau[N];
  int i, rc, bad = 0;
@NONFINITE@  return bad;
}

static double now(void) { return (double)clock() / CLOCKS_PER_SEC; }

static void time_calls(const double *rows, long n) {
  @P@_real q[N], dq[N], qd[N], dqd[N], ddqd[N], tau[N];
  volatile double sink = 0;
  long calls = 0, r;
  int i;
  double t0 = now(), t1;
@TIME_SETUP@  do {
    for (r = 0; r < n; ++r) {
      const double *row = rows + r * NCOL;
      take(row, Q, q); take(row, DQ, dq); take(row, QD, qd); take(row, DQD, dqd);
      take(row, DDQD, ddqd);
@TIME_CALL@      for (i = 0; i < N; ++i) sink += (double)tau[i];
      ++calls;
    }
    t1 = now();
  } while (t1 - t0 < 0.3);
  printf("time per call: @TIMED@ %.1f ns (%ld calls)\n", 1e9 * (t1 - t0) / (double)calls, calls);
  (void)sink;
}

int main(int argc, char **argv) {
  const char *path = argc > 1 ? argv[1] : "golden.csv";
  long n = 0, r;
  double *rows = read_rows(path, &n);
@STATE_DECL@  if (!rows) return 1;
  for (r = 0; r < n; ++r) {
    const double *row = rows + r * NCOL;
@LOOP@  }
  if (check_nonfinite()) {
    fprintf(stderr, "a non-finite input did not give a non-zero return and a zero torque\n");
    ++failures;
  }
  printf("golden: %ld rows of %s; max |d|/(1+|x|): torque %.3g (tolerance %.3g), "
         "reference %.3g (%.3g), state %.3g (%.3g)\n", n, path, worst[0], @U@_TOL_TAU,
         worst[1], @U@_TOL_REF, worst[2], @U@_TOL_STATE);
  printf("worst %.17g %.17g %.17g\n", worst[0], worst[1], worst[2]);
  if (argc > 2 && strcmp(argv[2], "--time") == 0) time_calls(rows, n);
  free(rows);
  printf("%s\n", failures || n < 1 ? "FAIL" : "PASS");
  return failures || n < 1 ? 1 : 0;
}
"""

_ROW_STATELESS = """  {
    @P@_real tau[N];
    @P@_torque(q, dq, qd, dqd, ddqd, tau);
    compare(r, "tau", tau, row + TAU, @U@_TOL_TAU, 0);
    @P@_torque_p(q, dq, qd, dqd, ddqd, @P@_gains, @P@_arm, tau);
    compare(r, "tau_p", tau, row + TAU, @U@_TOL_TAU, 0);
  }
"""

_ROW_STEP = """  {
    static @P@_state st, sp;
    static double seq = -1;
    @P@_real tau[N];
    if (row[SEQ] != seq) { seq = row[SEQ]; @P@_init(&st); @P@_init(&sp); }
    @P@_step(&st, t, q, dq, qd, dqd, ddqd, tau);
    compare(r, "tau_step", tau, row + TAU, @U@_TOL_TAU, 0);
    @P@_step_p(&sp, t, q, dq, qd, dqd, ddqd, @P@_gains, @P@_arm, tau);
    compare(r, "tau_step_p", tau, row + TAU, @U@_TOL_TAU, 0);
@STEP_V@  }
"""

_STEP_V = """    compare(r, "v", st.v, row + V, @U@_TOL_STATE, 2);
    compare(r, "v_p", sp.v, row + V, @U@_TOL_STATE, 2);
"""

_NONFINITE_TORQUE = """  for (i = 0; i < N; ++i) tau[i] = 1;
  q[0] = NAN;
  rc = @P@_torque(q, q, q, q, q, tau);
  for (i = 0; i < N; ++i) bad |= tau[i] != 0;
  bad |= rc == 0;
  q[0] = INFINITY;
  rc = @P@_torque_p(q, q, q, q, q, @P@_gains, @P@_arm, tau);
  for (i = 0; i < N; ++i) bad |= tau[i] != 0;
  bad |= rc == 0;
"""

_NONFINITE_STEP = """  {
    @P@_state st;
    @P@_init(&st);
    for (i = 0; i < N; ++i) tau[i] = 1;
    q[0] = NAN;
    rc = @P@_step(&st, 0, q, q, q, q, q, tau);
    for (i = 0; i < N; ++i) bad |= tau[i] != 0;
    bad |= rc == 0 || st.k != 0;
  }
"""


def test_source(P: str, law: ExportLaw, columns: tuple[str, ...], tol: Tolerances) -> str:
    """``test_golden.c`` for the export ``P`` of ``law`` (``columns`` of its golden.csv)."""
    U = P.upper()
    row = _ROW_STATELESS if law.states == 0 else ""
    nonfinite = _NONFINITE_TORQUE if law.states == 0 else ""
    if law.stateful:
        row += _ROW_STEP.replace("@STEP_V@", _STEP_V if law.states else "")
        nonfinite += _NONFINITE_STEP
    if law.states == 0:
        timed, setup = f"{P}_torque", ""
        call = f"      {P}_torque(q, dq, qd, dqd, ddqd, tau);\n"
    else:
        timed, setup = f"{P}_step", f"  {P}_state st;\n  {P}_init(&st);\n"
        call = f"      {P}_step(&st, (@P@_real)row[T], q, dq, qd, dqd, ddqd, tau);\n"
    subs = {
        "@CHECK_ROW@": row,
        "@NONFINITE@": nonfinite,
        "@TIME_SETUP@": setup,
        "@TIME_CALL@": call,
        "@TIMED@": timed,
        "@STATE_DECL@": "",
        "@LOOP@": "    check_row(r, row);\n",
        "@HEADER@": ",".join(columns),
        "@NCOL@": str(len(columns)),
        "@TOL_TAU@": repr(tol.tau),
        "@TOL_REF@": repr(tol.reference),
        "@TOL_STATE@": repr(tol.state),
    }
    text = _MAIN
    for k, v in subs.items():
        text = text.replace(k, v)
    return text.replace("@P@", P).replace("@U@", U)
