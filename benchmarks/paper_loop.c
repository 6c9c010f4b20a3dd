/* A hand-written scalar C loop of the paper's closed loop: the native reference of
 * `armsmc bench` (issue 26). Independent of armsmc: the equations are written out by hand
 * from docs/mathematics.md and symbolic/arm2dof.json, compiled as plain C with
 * `-O3 -march=native`.
 *
 * Arm (Appendix A, point masses, angles from the upward vertical):
 *   B = [[L1^2 (M1+M2) + 2 L1 L2 M2 cos q2 + L2^2 M2, L2 M2 (L1 cos q2 + L2)],
 *        [L2 M2 (L1 cos q2 + L2),                      L2^2 M2]]
 *   C q' = [-L1 L2 M2 q2' (2 q1' + q2') sin q2,  L1 L2 M2 q1'^2 sin q2]
 *   G = [-g ((M1 + M2) L1 sin q1 + M2 L2 sin(q1 + q2)),  -M2 L2 g sin(q1 + q2)]
 * NSMC (eq. 14) with decoupled reaching and sign switching:
 *   e = q - qd, s = kp e + kd e' + gamma sign(e)|e|^mu,
 *   a = qd'' - (kp e' + gamma mu |e|^(mu-1) e' + Ks sign(s)) / kd,
 *   tau = B a + C q' + G,   plant: q'' = B^-1 (tau - C q' - G)   (the nominal arm)
 * RK4 at dt on (q, q', z) with z' = e*e; J = sqrt(z1) + sqrt(z2); a state beyond 1e6 or
 * not finite is a divergence (J = inf).
 *
 * Usage: paper_loop [repeats] [steps] [kp1 kd1 kp2 kd2 Ks gamma mu]   (steps: 10000, T = 10 s)
 * Prints one line: J (%.17g), then the median and the minimum wall time of one rollout [ms].
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static const double M1 = 1.0, M2 = 1.0, L1 = 1.0, L2 = 1.0, G0 = 9.81;
static double kp[2], kd[2], Ks, gam, mu;

static double sgn(double x) { return x < 0 ? -1.0 : x > 0 ? 1.0 : x; }

static void rhs(double t, const double *x, double *dx) {
  const double q1 = x[0], q2 = x[1], w1 = x[2], w2 = x[3];
  const double qd[2] = {sin(4.17 * t), 1.2 * sin(5.11 * t)};
  const double dqd[2] = {4.17 * cos(4.17 * t), 1.2 * 5.11 * cos(5.11 * t)};
  const double ddqd[2] = {-4.17 * 4.17 * sin(4.17 * t), -1.2 * 5.11 * 5.11 * sin(5.11 * t)};
  const double c2 = cos(q2), s2 = sin(q2), s1 = sin(q1), s12 = sin(q1 + q2);
  const double b11 = L1 * L1 * (M1 + M2) + 2 * L1 * L2 * M2 * c2 + L2 * L2 * M2;
  const double b12 = L2 * M2 * (L1 * c2 + L2), b22 = L2 * L2 * M2;
  const double h1 = -L1 * L2 * M2 * w2 * (2 * w1 + w2) * s2
                    - G0 * ((M1 + M2) * L1 * s1 + M2 * L2 * s12);
  const double h2 = L1 * L2 * M2 * w1 * w1 * s2 - M2 * L2 * G0 * s12;
  const double q[2] = {q1, q2}, w[2] = {w1, w2};
  double a[2];
  for (int i = 0; i < 2; ++i) {
    const double e = q[i] - qd[i], de = w[i] - dqd[i], ae = fabs(e);
    const double s = kp[i] * e + kd[i] * de + gam * sgn(e) * pow(ae, mu);
    a[i] = ddqd[i] - (kp[i] * de + gam * mu * pow(ae, mu - 1.0) * de + Ks * sgn(s)) / kd[i];
    dx[4 + i] = e * e;
  }
  const double tau1 = b11 * a[0] + b12 * a[1] + h1, tau2 = b12 * a[0] + b22 * a[1] + h2;
  const double r1 = tau1 - h1, r2 = tau2 - h2, det = b11 * b22 - b12 * b12;
  dx[0] = w1;
  dx[1] = w2;
  dx[2] = (b22 * r1 - b12 * r2) / det;
  dx[3] = (b11 * r2 - b12 * r1) / det;
}

static double rollout(double dt, long n) {
  double x[6] = {M_PI, -M_PI, 0, 0, 0, 0}, k1[6], k2[6], k3[6], k4[6], y[6];
  for (long k = 0; k < n; ++k) {
    const double t = k * dt;
    int i;
    rhs(t, x, k1);
    for (i = 0; i < 6; ++i) y[i] = x[i] + dt / 2 * k1[i];
    rhs(t + dt / 2, y, k2);
    for (i = 0; i < 6; ++i) y[i] = x[i] + dt / 2 * k2[i];
    rhs(t + dt / 2, y, k3);
    for (i = 0; i < 6; ++i) y[i] = x[i] + dt * k3[i];
    rhs(t + dt, y, k4);
    int ok = 1;
    for (i = 0; i < 6; ++i) {
      y[i] = x[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
      ok &= i < 4 ? fabs(y[i]) < 1e6 : fabs(y[i]) < INFINITY;
    }
    if (!ok) return INFINITY;
    for (i = 0; i < 6; ++i) x[i] = y[i];
  }
  return sqrt(x[4]) + sqrt(x[5]);
}

static int cmp(const void *a, const void *b) {
  const double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  const int reps = argc > 1 ? atoi(argv[1]) : 15;
  const long steps = argc > 2 ? atol(argv[2]) : 10000;
  const double g[7] = {345.1600, 10.0639, 353.9430, 10.7992, 5.1602, 821.2728, 1.0031};
  double v[7];
  for (int i = 0; i < 7; ++i) v[i] = argc > 3 + i ? atof(argv[3 + i]) : g[i];
  kp[0] = v[0], kd[0] = v[1], kp[1] = v[2], kd[1] = v[3], Ks = v[4], gam = v[5], mu = v[6];
  double *ms = malloc(sizeof(double) * (reps > 0 ? reps : 1)), J = 0;
  for (int r = 0; r < reps; ++r) {
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    J = rollout(1e-3, steps);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    ms[r] = 1e3 * (t1.tv_sec - t0.tv_sec) + 1e-6 * (t1.tv_nsec - t0.tv_nsec);
  }
  qsort(ms, reps, sizeof(double), cmp);
  printf("%.17g %.6g %.6g\n", J, ms[reps / 2], ms[0]);
  free(ms);
  return 0;
}
