/* Driver for the sanitizer test: runs the generated rollout, trajectory, batch and signal
 * functions once through CasADi's C API and prints J for comparison with Python.
 * Compiled together with a generated library source by tests/test_generated_c.py. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define casadi_int long long int
#define casadi_real double

#define DECLARE(F)                                                                     \
  int F(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,   \
        int mem);                                                                      \
  int F##_work(casadi_int *, casadi_int *, casadi_int *, casadi_int *);                \
  int F##_checkout(void);                                                              \
  void F##_release(int);                                                               \
  void F##_incref(void);                                                               \
  void F##_decref(void);

DECLARE(armsmc_rollout)
DECLARE(armsmc_traj)
DECLARE(armsmc_batch)
DECLARE(armsmc_signals)

typedef int (*eval_t)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*work_t)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef int (*checkout_t)(void);
typedef void (*release_t)(int);
typedef void (*ref_t)(void);

static int call(eval_t f, work_t wk, checkout_t co, release_t rel, ref_t inc, ref_t dec,
                const casadi_real **arg_in, int n_in, casadi_real **res_in, int n_out) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  inc();
  wk(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real **arg = calloc((size_t)sz_arg + 1, sizeof(*arg));
  casadi_real **res = calloc((size_t)sz_res + 1, sizeof(*res));
  casadi_int *iw = calloc((size_t)sz_iw + 1, sizeof(*iw));
  casadi_real *w = calloc((size_t)sz_w + 1, sizeof(*w));
  for (int i = 0; i < n_in; ++i) arg[i] = arg_in[i];
  for (int i = 0; i < n_out; ++i) res[i] = res_in[i];
  int mem = co();
  int flag = f(arg, res, iw, w, mem);
  rel(mem);
  dec();
  free(arg); free(res); free(iw); free(w);
  return flag;
}

#define CALL(F, ARG, NIN, RES, NOUT)                                                   \
  call(F, F##_work, F##_checkout, F##_release, F##_incref, F##_decref, ARG, NIN, RES, NOUT)

int main(int argc, char **argv) {
  if (argc != 3) { fprintf(stderr, "usage: driver N BATCH\n"); return 2; }
  int N = atoi(argv[1]), nb = atoi(argv[2]);
  double x0[4] = {3.141592653589793, -3.141592653589793, 0, 0};
  double p[7] = {345.16, 10.0639, 353.943, 10.7992, 5.1602, 821.2728, 1.0031};
  double arm[5] = {1, 1, 1, 1, 9.81};
  double cfg[3] = {0.05, INFINITY, INFINITY};
  double sc[2] = {1e-3, 1e6};
  double *U = calloc((size_t)3 * N, sizeof(double));
  for (int k = 0; k < N; ++k) U[3 * k] = k * 1e-3;
  double J, ise[2], div, tdiv, xN[4];
  const double *arg[7] = {x0, p, arm, arm, cfg, sc, U};
  double *res[5] = {&J, ise, &div, &tdiv, xN};
  if (CALL(armsmc_rollout, arg, 7, res, 5)) return 3;

  double *X = calloc((size_t)8 * N, sizeof(double));
  double *rt[1] = {X};
  if (CALL(armsmc_traj, arg, 7, rt, 1)) return 4;

  double *P = calloc((size_t)7 * nb, sizeof(double));
  for (int j = 0; j < nb; ++j)
    for (int i = 0; i < 7; ++i) P[7 * j + i] = p[i] * (1.0 + 0.01 * j);
  double *Jb = calloc((size_t)nb, sizeof(double)), *iseb = calloc((size_t)2 * nb, sizeof(double));
  double *divb = calloc((size_t)nb, sizeof(double)), *tdb = calloc((size_t)nb, sizeof(double));
  const double *argb[7] = {x0, P, arm, arm, cfg, sc, U};
  double *resb[4] = {Jb, iseb, divb, tdb};
  if (CALL(armsmc_batch, argb, 7, resb, 4)) return 5;

  int M = N + 1;
  double *Xs = calloc((size_t)4 * M, sizeof(double)), *ts = calloc((size_t)M, sizeof(double));
  for (int i = 0; i < 4; ++i) Xs[i] = x0[i];
  for (int k = 1; k < M; ++k) {
    for (int i = 0; i < 4; ++i) Xs[4 * k + i] = X[8 * (k - 1) + i];
    ts[k] = k * 1e-3;
  }
  double *tau = calloc((size_t)2 * M, sizeof(double)), *s = calloc((size_t)2 * M, sizeof(double));
  const double *args[5] = {Xs, ts, p, arm, cfg};
  double *ress[2] = {tau, s};
  if (CALL(armsmc_signals, args, 5, ress, 2)) return 6;

  printf("%.17g %.17g %.17g\n", J, Jb[0], X[8 * (N - 1)]);
  free(U); free(X); free(P); free(Jb); free(iseb); free(divb); free(tdb);
  free(Xs); free(ts); free(tau); free(s);
  return 0;
}
