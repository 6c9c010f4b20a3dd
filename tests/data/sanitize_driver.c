/* Driver for the sanitizer test: runs the generated library's compiled loop (one rollout,
 * the trajectory, a batch on two threads and the signals) once through its C entry points
 * and prints J for comparison with Python. Compiled together with a generated library
 * source by tests/test_generated_c.py. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define casadi_int long long int
#define casadi_real double

int armsmc_run(casadi_int n, const casadi_real *x0, const casadi_real *p, const casadi_real *arm,
               const casadi_real *plant, const casadi_real *cfg, const casadi_real *sc,
               const casadi_real *U, casadi_real *traj, casadi_real *out);
int armsmc_run_batch(casadi_int n, casadi_int npop, casadi_int nthreads, const casadi_real *x0,
                     const casadi_real *P, const casadi_real *arm, const casadi_real *plant,
                     const casadi_real *cfg, const casadi_real *sc, const casadi_real *U,
                     casadi_real *out);
int armsmc_signals_n(casadi_int m, const casadi_real *Xs, const casadi_real *ts,
                     const casadi_real *p, const casadi_real *arm, const casadi_real *cfg,
                     casadi_real *tau, casadi_real *s, casadi_real *qd, casadi_real *dqd);

#define NOUT 9 /* J, ise[2], diverged, t_div, xN[4] for two joints */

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
  double out[NOUT];
  if (armsmc_run(N, x0, p, arm, arm, cfg, sc, U, NULL, out)) return 3;

  double *X = calloc((size_t)8 * N, sizeof(double));
  double out2[NOUT];
  if (armsmc_run(N, x0, p, arm, arm, cfg, sc, U, X, out2)) return 4;

  double *P = calloc((size_t)7 * nb, sizeof(double));
  for (int j = 0; j < nb; ++j)
    for (int i = 0; i < 7; ++i) P[7 * j + i] = p[i] * (1.0 + 0.01 * j);
  double *outb = calloc((size_t)NOUT * nb, sizeof(double));
  if (armsmc_run_batch(N, nb, 2, x0, P, arm, arm, cfg, sc, U, outb)) return 5;

  int M = N + 1;
  double *Xs = calloc((size_t)4 * M, sizeof(double)), *ts = calloc((size_t)M, sizeof(double));
  for (int i = 0; i < 4; ++i) Xs[i] = x0[i];
  for (int k = 1; k < M; ++k) {
    for (int i = 0; i < 4; ++i) Xs[4 * k + i] = X[8 * (k - 1) + i];
    ts[k] = k * 1e-3;
  }
  double *sig[4];
  for (int i = 0; i < 4; ++i) sig[i] = calloc((size_t)2 * M, sizeof(double));
  if (armsmc_signals_n(M, Xs, ts, p, arm, cfg, sig[0], sig[1], sig[2], sig[3])) return 6;

  printf("%.17g %.17g %.17g\n", out[0], outb[0], X[8 * (N - 1)]);
  free(U); free(X); free(P); free(outb); free(Xs); free(ts);
  for (int i = 0; i < 4; ++i) free(sig[i]);
  return 0;
}
