"""The compiled loop appended to CasADi's generated source (the "driver").

CasADi generates one RK4 step and the signals at one sample (:mod:`armsmc.sim.codegen`); the
driver below loops over them in plain C: one rollout (optionally writing every state), a
population on POSIX threads, the signals at many samples, and — in a sensitivities library —
the rollout with its forward sensitivities. The number of steps, the population and the
thread count are arguments, so the source does not depend on the horizon. Sizes come from
the step function (``#define``s filled in by :func:`driver_source`), never from a joint
count.
"""

from __future__ import annotations

import casadi as ca


def sizes(fns: dict[str, ca.Function]) -> dict[str, int]:
    """Input sizes of the step (the ``#define``s of the driver)."""
    step = fns["armsmc_step"]
    nu = step.numel_in(6)
    return {
        "NX": step.numel_in(0),
        "NS": fns["armsmc_signals1"].numel_in(0) if "armsmc_signals1" in fns else 2 * (nu - 1),
        "NJ": nu - 1,
        "NP": step.numel_in(1),
        "NARM": step.numel_in(2),
        "NCFG": step.numel_in(4),
        "NU": nu,
    }


#: The compiled loop, appended to CasADi's generated source. It calls ``armsmc_step`` and
#: ``armsmc_signals1`` through CasADi's C API; the number of steps, the population and the
#: thread count are arguments, so the source (and its memory) does not grow with the
#: horizon. ``armsmc_run`` steps from ``x0`` (writing every state into ``traj`` when it is
#: not NULL) and returns ``J, ise[NJ], diverged, t_div, xN[2 NJ]``; ``armsmc_run_batch``
#: does that for each column of ``P`` on ``nthreads`` POSIX threads; ``armsmc_signals_n``
#: evaluates the torque and the surface at ``m`` samples. A ``nominal`` library returns NaN
#: for a plant other than the nominal model or a finite torque limit.
DRIVER_C = r"""
/* ---- armsmc driver: the N-step loop, populations and signals (N an input) ---- */
#include <stdlib.h>
#include <pthread.h>

#define AS_NX @NX@
#define AS_NJ @NJ@
#define AS_NQ (2 * AS_NJ)@NSDEF@
#define AS_FLAG (AS_NQ + AS_NJ)
#define AS_TDIV (AS_FLAG + 1)
#define AS_NP @NP@
#define AS_NARM @NARM@
#define AS_NCFG @NCFG@
#define AS_NU @NU@
#define AS_NOMINAL @NOMINAL@
#define AS_NOUT (1 + AS_NJ + 2 + AS_NQ)

typedef struct {
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
} as_work;

static int as_work_open(as_work *ws) {
  casadi_int a1, r1, i1, w1, a2, r2, i2, w2;
  armsmc_step_work(&a1, &r1, &i1, &w1);
  armsmc_signals1_work(&a2, &r2, &i2, &w2);
  size_t na = (size_t)(a1 > a2 ? a1 : a2) + 1, nr = (size_t)(r1 > r2 ? r1 : r2) + 1;
  size_t ni = (size_t)(i1 > i2 ? i1 : i2) + 1, nw = (size_t)(w1 > w2 ? w1 : w2) + 1;
  ws->arg = calloc(na, sizeof(*ws->arg));
  ws->res = calloc(nr, sizeof(*ws->res));
  ws->iw = calloc(ni, sizeof(*ws->iw));
  ws->w = calloc(nw, sizeof(*ws->w));
  return !(ws->arg && ws->res && ws->iw && ws->w);
}

static void as_work_close(as_work *ws) {
  free((void *)ws->arg); free(ws->res); free(ws->iw); free(ws->w);
}

/* Whether a nominal-plant library may run these inputs. */
static int as_inputs_ok(const casadi_real *arm, const casadi_real *plant,
                        const casadi_real *cfg) {
  if (!AS_NOMINAL) return 1;
  for (int i = 0; i < AS_NARM; ++i)
    if (!(plant[i] == arm[i])) return 0;
  for (int i = 1; i <= AS_NJ; ++i)
    if (!(cfg[i] == INFINITY)) return 0;
  return 1;
}

/* J = sum of sqrt(z_i) (inf if diverged), ise = z, diverged, t_div, x_N from the last state. */
static void as_outputs(const casadi_real *x, casadi_real *out) {
  int i, div = x[AS_FLAG] > 0;
  casadi_real J = 0.0;
  for (i = 0; i < AS_NJ; ++i) J = i == 0 ? sqrt(x[AS_NQ]) : J + sqrt(x[AS_NQ + i]);
  out[0] = div ? INFINITY : J;
  for (i = 0; i < AS_NJ; ++i) out[1 + i] = div ? INFINITY : x[AS_NQ + i];
  out[1 + AS_NJ] = x[AS_FLAG];
  out[2 + AS_NJ] = x[AS_TDIV];
  for (i = 0; i < AS_NQ; ++i) out[3 + AS_NJ + i] = x[i];
}

static int as_run(as_work *ws, casadi_int n, const casadi_real *x0, const casadi_real *p,
                  const casadi_real *arm, const casadi_real *plant, const casadi_real *cfg,
                  const casadi_real *sc, const casadi_real *U, casadi_real *traj,
                  casadi_real *out) {
  casadi_real buf[2][AS_NX];
  const casadi_real *x = buf[0];
  casadi_int k;
  int i;
  if (!as_inputs_ok(arm, plant, cfg)) {
    for (i = 0; i < AS_NOUT; ++i) out[i] = NAN;
    if (traj) for (k = 0; k < n * AS_NX; ++k) traj[k] = NAN;
    return 0;
  }
  for (i = 0; i < AS_NX; ++i) buf[0][i] = i < AS_NQ ? x0[i] : 0.0;
  ws->arg[1] = p; ws->arg[2] = arm; ws->arg[3] = plant; ws->arg[4] = cfg; ws->arg[5] = sc;
  for (k = 0; k < n; ++k) {
    casadi_real *y = traj ? traj + AS_NX * k : buf[(k + 1) & 1];
    ws->arg[0] = x;
    ws->arg[6] = U + AS_NU * k;
    ws->res[0] = y;
    if (armsmc_step(ws->arg, ws->res, ws->iw, ws->w, 0)) return 1;
    x = y;
  }
  as_outputs(x, out);
  return 0;
}

CASADI_SYMBOL_EXPORT int armsmc_run(casadi_int n, const casadi_real *x0,
                                    const casadi_real *p, const casadi_real *arm,
                                    const casadi_real *plant, const casadi_real *cfg,
                                    const casadi_real *sc, const casadi_real *U,
                                    casadi_real *traj, casadi_real *out) {
  as_work ws;
  int flag = as_work_open(&ws) ? 2 : as_run(&ws, n, x0, p, arm, plant, cfg, sc, U, traj, out);
  as_work_close(&ws);
  return flag;
}

typedef struct {
  casadi_int n, npop, first, stride;
  const casadi_real *x0, *P, *arm, *plant, *cfg, *sc, *U;
  casadi_real *out;
  int flag;
} as_job;

static void *as_batch_worker(void *arg) {
  as_job *job = arg;
  as_work ws;
  job->flag = 0;
  if (as_work_open(&ws)) { job->flag = 2; as_work_close(&ws); return NULL; }
  for (casadi_int j = job->first; j < job->npop; j += job->stride)
    if (as_run(&ws, job->n, job->x0, job->P + AS_NP * j, job->arm, job->plant, job->cfg,
               job->sc, job->U, NULL, job->out + AS_NOUT * j)) { job->flag = 1; break; }
  as_work_close(&ws);
  return NULL;
}

CASADI_SYMBOL_EXPORT int armsmc_run_batch(casadi_int n, casadi_int npop, casadi_int nthreads,
                                          const casadi_real *x0, const casadi_real *P,
                                          const casadi_real *arm, const casadi_real *plant,
                                          const casadi_real *cfg, const casadi_real *sc,
                                          const casadi_real *U, casadi_real *out) {
  if (nthreads < 1) nthreads = 1;
  if (nthreads > npop) nthreads = npop > 0 ? npop : 1;
  as_job *jobs = calloc((size_t)nthreads, sizeof(*jobs));
  pthread_t *th = calloc((size_t)nthreads, sizeof(*th));
  int flag = 0;
  if (!jobs || !th) { free(jobs); free(th); return 2; }
  for (casadi_int t = 0; t < nthreads; ++t) {
    as_job j = {n, npop, t, nthreads, x0, P, arm, plant, cfg, sc, U, out, 0};
    jobs[t] = j;
  }
  casadi_int started = 0;
  for (casadi_int t = 1; t < nthreads; ++t, ++started)
    if (pthread_create(&th[t], NULL, as_batch_worker, &jobs[t])) break;
  as_batch_worker(&jobs[0]);
  for (casadi_int t = 1; t <= started; ++t) pthread_join(th[t], NULL);
  for (casadi_int t = started + 1; t < nthreads; ++t) as_batch_worker(&jobs[t]);
  for (casadi_int t = 0; t < nthreads; ++t) flag |= jobs[t].flag;
  free(jobs); free(th);
  return flag;
}

CASADI_SYMBOL_EXPORT int armsmc_signals_n(casadi_int m, const casadi_real *Xs,
                                          const casadi_real *ts, const casadi_real *p,
                                          const casadi_real *arm, const casadi_real *cfg,
                                          casadi_real *tau, casadi_real *s, casadi_real *qd,
                                          casadi_real *dqd) {
  as_work ws;
  int flag = 0;
  if (as_work_open(&ws)) { as_work_close(&ws); return 2; }
  ws.arg[2] = p; ws.arg[3] = arm; ws.arg[4] = cfg;
  for (casadi_int k = 0; k < m && !flag; ++k) {
    ws.arg[0] = Xs + @NSSTRIDE@ * k;
    ws.arg[1] = ts + k;
    ws.res[0] = tau + AS_NJ * k;
    ws.res[1] = s + AS_NJ * k;
    ws.res[2] = qd + AS_NJ * k;
    ws.res[3] = dqd + AS_NJ * k;
    flag = armsmc_signals1(ws.arg, ws.res, ws.iw, ws.w, 0);
  }
  as_work_close(&ws);
  return flag;
}

CASADI_SYMBOL_EXPORT int armsmc_sizes(casadi_int *out) {
  out[0] = AS_NX; out[1] = AS_NJ; out[2] = AS_NP; out[3] = AS_NARM; out[4] = AS_NCFG;
  out[5] = AS_NU; out[6] = AS_NOMINAL;
  return 0;
}
"""


def driver_source(fns: dict[str, ca.Function], *, nominal: bool, sensitivities: bool) -> str:
    """The driver of :data:`DRIVER_C` (and :data:`SENS_DRIVER_C`) with the sizes of the
    step in ``fns`` filled in."""
    text = DRIVER_C + (SENS_DRIVER_C if sensitivities else "")
    sz = sizes(fns)
    # The signals take (q, q̇) and the law's own states; a law without states keeps the
    # driver text of earlier versions (so their libraries, and the committed campaigns'
    # code fingerprints, do not change).
    own = sz["NS"] != 2 * sz["NJ"]
    text = text.replace("@NSDEF@", f"\n#define AS_NS {sz['NS']}" if own else "")
    text = text.replace("@NSSTRIDE@", "AS_NS" if own else "AS_NQ")
    for k, v in {**sz, "NOMINAL": int(nominal)}.items():
        text = text.replace(f"@{k}@", str(v))
    return text


#: The loop of a sensitivities library: ``armsmc_run_sens`` returns what ``armsmc_run``
#: does and ``dJ/dp`` (``NP`` entries; ``inf``/NaN where J is): ``J = Σ sqrt(z_i)`` gives
#: ``dJ/dp = Σ S[z_i, :] / (2 sqrt(z_i))``.
SENS_DRIVER_C = r"""
CASADI_SYMBOL_EXPORT int armsmc_run_sens(casadi_int n, const casadi_real *x0,
                                         const casadi_real *p, const casadi_real *arm,
                                         const casadi_real *plant, const casadi_real *cfg,
                                         const casadi_real *sc, const casadi_real *U,
                                         casadi_real *out, casadi_real *grad) {
  casadi_int a1, r1, i1, w1;
  armsmc_step_sens_work(&a1, &r1, &i1, &w1);
  const casadi_real **arg = calloc((size_t)a1 + 1, sizeof(*arg));
  casadi_real **res = calloc((size_t)r1 + 1, sizeof(*res));
  casadi_int *iw = calloc((size_t)i1 + 1, sizeof(*iw));
  casadi_real *w = calloc((size_t)w1 + 1, sizeof(*w));
  casadi_real xb[2][AS_NX], sb[2][AS_NX * AS_NP];
  int flag = 0, i, j;
  if (!(arg && res && iw && w)) flag = 2;
  if (!flag && !as_inputs_ok(arm, plant, cfg)) {
    for (i = 0; i < AS_NOUT; ++i) out[i] = NAN;
    for (j = 0; j < AS_NP; ++j) grad[j] = NAN;
    flag = -1;
  }
  if (!flag) {
    for (i = 0; i < AS_NX; ++i) xb[0][i] = i < AS_NQ ? x0[i] : 0.0;
    for (i = 0; i < AS_NX * AS_NP; ++i) sb[0][i] = 0.0;
    arg[2] = p; arg[3] = arm; arg[4] = plant; arg[5] = cfg; arg[6] = sc;
    for (casadi_int k = 0; k < n && !flag; ++k) {
      int a = k & 1, b = 1 - a;
      arg[0] = xb[a]; arg[1] = sb[a]; arg[7] = U + AS_NU * k;
      res[0] = xb[b]; res[1] = sb[b];
      flag = armsmc_step_sens(arg, res, iw, w, 0);
    }
  }
  if (!flag) {
    const casadi_real *x = xb[n & 1], *S = sb[n & 1];
    int div = x[AS_FLAG] > 0;
    as_outputs(x, out);
    for (j = 0; j < AS_NP; ++j) {
      casadi_real g = 0.0;
      for (i = 0; i < AS_NJ; ++i) /* S is column-major: entry (row, col) at row + NX col */
        g += S[AS_NQ + i + AS_NX * j] / (2.0 * sqrt(x[AS_NQ + i]));
      grad[j] = div ? NAN : g;
    }
  }
  free((void *)arg); free(res); free(iw); free(w);
  return flag < 0 ? 0 : flag;
}
"""
