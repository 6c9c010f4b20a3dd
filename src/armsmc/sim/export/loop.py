"""The exported law in the closed loop: its C (``double`` or ``float``) driving the
simulated arm in ``double`` (``armsmc simulate --controller-precision float``).

:func:`simulate_exported` compiles one library from the export's own ``.h``/``.c`` (the
code a user deploys, prefix ``xl``), the plant's forward dynamics and the reference in
double (written by :func:`armsmc.sim.export.emit.c_function` from the closed loop's SX,
:func:`armsmc.control.laws.plant_accel`) and an RK4 loop that mirrors the compiled step
(:mod:`armsmc.sim.integrators`): the same stages, the objective ``ż = e∘e`` with ``e``
from the double reference, divergence when ``|q|`` or ``|q̇|`` leave the bound, a value is
not finite or the law returns non-zero. The law sees what a real-time computer would: the
state rounded to the export's type and the reference from its own ``_reference``.

A law without state is evaluated at every RK4 stage (the continuous-time law); a law with
state, or a held one, through ``_step`` once per control period (``dt`` for super-twisting
without one), its torque held over the period — so a continuous super-twisting scenario
runs here as its sampled-data version at ``T = dt``.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ... import __version__
from ...control.family import Gains
from ...control.laws import plant_accel
from ...control.scenario import Scenario
from ...params import arm_param_names
from ..codegen import compile_library
from .build import ExportInputs, stamp
from .emit import c_function
from .law import export_law
from .render import header, source

#: Flags of the loop's library: the export's C99 with no contraction, and a shared object.
LOOP_FLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fPIC", "-shared")

_DRIVER = r"""
#define XL_NJ @N@
#define XL_NY (3 * XL_NJ)

static int xl_law(xl_state_t *st, double t, const double *x, double *tau_out) {
  xl_real q[XL_NJ], dq[XL_NJ], qd[XL_NJ], dqd[XL_NJ], ddqd[XL_NJ], tau[XL_NJ];
  int i, rc;
  xl_reference((xl_real)t, qd, dqd, ddqd);
  for (i = 0; i < XL_NJ; ++i) {
    q[i] = (xl_real)x[i];
    dq[i] = (xl_real)x[XL_NJ + i];
  }
  rc = XL_CALL;
  for (i = 0; i < XL_NJ; ++i) tau_out[i] = (double)tau[i];
  return rc;
}

/* f(y, t) = (dq, ddq, e*e) with the torque tau; 0 on success. */
static void xl_rhs(const double *y, double t, const double *tau, const double *par,
                   const double *d, double *f) {
  double ddq[XL_NJ], tt[1], qd[XL_NJ], dqd[XL_NJ], ddqd[XL_NJ];
  int i;
  xl_plant(y, tau, par, d, ddq);
  tt[0] = t;
  xl_ref_d(tt, qd, dqd, ddqd);
  for (i = 0; i < XL_NJ; ++i) {
    double e = y[i] - qd[i];
    f[i] = y[XL_NJ + i];
    f[XL_NJ + i] = ddq[i];
    f[2 * XL_NJ + i] = e * e;
  }
}

/* n steps of RK4 from x0; hold = 0: the law at every stage, else once every hold steps
 * (its torque held). out = J, ise[NJ], diverged, t_div. */
int xl_run(long long n, long long hold, const double *x0, const double *par, double dt,
           double bound, const double *U, double *out) {
  double y[XL_NY], ys[XL_NY], k[4][XL_NY], tau[XL_NJ] = {0}, th[XL_NJ] = {0};
  xl_state_t st;
  long long s;
  int i, j, bad = 0;
  double tdiv = NAN;
  XL_INIT;
  for (i = 0; i < XL_NY; ++i) y[i] = i < 2 * XL_NJ ? x0[i] : 0.0;
  for (s = 0; s < n && !bad; ++s) {
    const double tk = U[(XL_NJ + 1) * s], *d = U + (XL_NJ + 1) * s + 1;
    const double c[4] = {0.0, dt / 2, dt / 2, dt};
    if (hold && s % hold == 0) bad |= xl_law(&st, tk, y, th);
    for (j = 0; j < 4; ++j) {
      for (i = 0; i < XL_NY; ++i) ys[i] = j == 0 ? y[i] : y[i] + c[j] * k[j - 1][i];
      if (!hold) bad |= xl_law(&st, tk + c[j], ys, tau);
      xl_rhs(ys, tk + c[j], hold ? th : tau, par, d, k[j]);
    }
    for (i = 0; i < XL_NY; ++i) {
      double yn = y[i] + dt / 6 * (k[0][i] + 2 * k[1][i] + 2 * k[2][i] + k[3][i]);
      if (!isfinite(yn) || (i < 2 * XL_NJ && !(fabs(yn) < bound))) bad = 1;
      ys[i] = yn;
    }
    if (bad) tdiv = tk + dt;
    else for (i = 0; i < XL_NY; ++i) y[i] = ys[i];
  }
  out[0] = 0.0;
  for (i = 0; i < XL_NJ; ++i) {
    out[0] = i == 0 ? sqrt(y[2 * XL_NJ]) : out[0] + sqrt(y[2 * XL_NJ + i]);
    out[1 + i] = bad ? INFINITY : y[2 * XL_NJ + i];
  }
  if (bad) out[0] = INFINITY;
  out[1 + XL_NJ] = bad;
  out[2 + XL_NJ] = tdiv;
  return 0;
}
"""


@dataclass(frozen=True)
class LoopResult:
    """One closed-loop run of the exported law: ``J``, ``ise``, ``diverged``,
    ``t_diverged``, the precision and how the law was called (``stage``, ``step``)."""

    J: float
    ise: np.ndarray
    diverged: bool
    t_diverged: float
    precision: str
    mode: str


def _plant_function(model: str, n: int) -> ca.Function:
    x, tau = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", n)
    par, d = ca.SX.sym("par", len(arm_param_names(model))), ca.SX.sym("d", n)
    return ca.Function("plant", [x, tau, par, d], [plant_accel(x, tau, par, d, model)],
                       {"cse": True})  # fmt: skip


def loop_source(scn: Scenario, gains: Gains, precision: str) -> tuple[str, int]:
    """The C source of the loop's library and ``hold`` (0: the law at every stage)."""
    law = export_law(scn, gains)
    inp = ExportInputs(scn, gains, precision, "xl")
    hdr = header("xl", law, precision, __version__)
    src = source("xl", law, precision, stamp(inp)).replace('#include "xl.h"\n', "")
    plant = c_function(_plant_function(scn.arm.model, scn.n), "xl_plant", "double", "double")
    ref = c_function(law.reference, "xl_ref_d", "double", "double")
    if law.stateful:
        call = "xl_step(st, (xl_real)t, q, dq, qd, dqd, ddqd, tau)"
        init, state = "xl_init(&st)", "typedef xl_state xl_state_t;"
        hold = scn.numerics.hold_steps or 1
    else:
        call = "((void)st, xl_torque(q, dq, qd, dqd, ddqd, tau))"
        init, state = "(void)st", "typedef int xl_state_t;"
        hold = 0
    driver = (_DRIVER.replace("@N@", str(scn.n)).replace("XL_CALL", call)
              .replace("XL_INIT", init))  # fmt: skip
    return "\n".join([hdr, src, plant, ref, state, driver]), hold


@lru_cache(maxsize=16)
def _library(text: str) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(compile_library(text, flags=LOOP_FLAGS)))
    dp, i64 = ctypes.POINTER(ctypes.c_double), ctypes.c_longlong
    lib.xl_run.argtypes = [i64, i64, dp, dp, ctypes.c_double, ctypes.c_double, dp, dp]
    lib.xl_run.restype = ctypes.c_int
    return lib


def simulate_exported(scn: Scenario, gains: Gains | None = None,
                      precision: str = "float") -> LoopResult:  # fmt: skip
    """The closed loop of ``scn`` with the exported law of ``gains`` in ``precision``
    against the double plant (module docstring); needs a C compiler
    (:class:`~armsmc.errors.BuildError` otherwise)."""
    gains = gains or scn.gains
    text, hold = loop_source(scn, gains, precision)
    lib = _library(text)
    ins = scn.inputs(gains)
    x0 = np.ascontiguousarray(ins.x0, float)
    par = np.ascontiguousarray(ins.plant, float)
    U = np.asfortranarray(ins.U)
    out = np.empty(3 + scn.n)

    def ptr(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    lib.xl_run(scn.n_steps, hold, ptr(x0), ptr(par), scn.dt, scn.numerics.divergence_bound,
               ptr(U), ptr(out))  # fmt: skip
    div = bool(out[1 + scn.n] > 0)
    t_div = float(out[2 + scn.n]) if div else math.nan
    return LoopResult(float(out[0]), out[1 : 1 + scn.n].copy(), div, t_div, precision,
                      "step" if hold else "stage")  # fmt: skip
