"""Golden vectors: inputs and torques of the exported law, evaluated by armsmc itself.

Every expected torque comes from the compiled closed loop (:mod:`armsmc.sim.codegen`:
the signals function at a state, or the held torque a sampled-data rollout recorded), never
from the exported C. A stateless law gets (:data:`KINDS`):

- ``trajectory``: states along the scenario's own run (at most :data:`N_TRAJ`, evenly
  spaced);
- ``random``: states in a region around the reference at a random time in ``[0, T]``,
  ``e_i ∈ [−E, E]``, ``ė_i ∈ [−DE, DE]`` (:data:`E`, :data:`DE`);
- ``surface``: points close to ``s_i = 0`` on every joint, ``|s_i|`` log-uniform over about
  three decades above the margin.

A sliding law's rows keep ``|s_i| >=`` :func:`margin` on every joint — far enough from the
surface that round-off cannot flip ``sign(s_i)``: ``1e-6`` in double; in float also
``1e-5 S_i``, ``S_i`` the size of the terms whose sum is ``s_i`` (about 170 float
round-offs). A law with state (super-twisting, a held law) gets whole ``sequence``\\ s of
control instants of sampled-data rollouts from :meth:`init`-like zero state: the first from
the scenario's own start, the others from random starts near the reference; each ends before
the first instant closer to the surface than the margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...control.family import Gains
from ...control.scenario import Scenario
from ..simulate import library, simulate
from .law import ExportLaw

#: Row kinds (the ``kind`` column).
KINDS = {"trajectory": 1, "random": 2, "surface": 3, "sequence": 4}
#: At least this many rows.
MIN_ROWS = 1000
#: Rows of each kind a stateless law aims at.
N_TRAJ, N_RANDOM, N_SURFACE = 400, 400, 400
#: The region of the random rows: ``|e_i| <= E``, ``|ė_i| <= DE`` (rad or m; per second).
E, DE = 1.0, 2.0
#: Control instants of the first sequence (the scenario's start) and of the others.
SEQ_FIRST, SEQ_OTHER = 300, 100
#: Seed of the golden rows (an export is reproducible).
SEED = 20240527


@dataclass(frozen=True)
class Golden:
    """The golden table: ``columns`` and ``rows`` (floats; ``kind`` and ``seq`` whole)."""

    columns: tuple[str, ...]
    rows: np.ndarray

    def count(self, kind: str) -> int:
        return int(np.sum(self.rows[:, 0] == KINDS[kind]))

    def to_csv(self) -> str:
        """The table as CSV text (17 significant digits: every double round-trips)."""
        lines = [",".join(self.columns)]
        for row in self.rows:
            lines.append(",".join([str(int(row[0])), str(int(row[1]))]
                                  + [f"{v:.17g}" for v in row[2:]]))  # fmt: skip
        return "\n".join(lines) + "\n"


def columns(n: int, states: int) -> tuple[str, ...]:
    """``kind, seq, t``, then ``q, dq, qd, dqd, ddqd, tau, s`` per joint (and ``v``, the
    state after the step, for a law with state)."""
    groups = ["q", "dq", "qd", "dqd", "ddqd", "tau", "s"] + (["v"] if states else [])
    return ("kind", "seq", "t", *(f"{g}{i}" for g in groups for i in range(1, n + 1)))


def margin(gains: Gains, q, dq, qd, dqd, precision: str) -> np.ndarray:
    """The least ``|s_i|`` a golden row may have, per row and joint (module docstring)."""
    q = np.atleast_2d(q)
    if precision == "double" or not gains.family.has_surface:
        return np.full(q.shape, 1e-6)
    Ke, Kv, gamma, mu = gains.family.surface_gains(gains)
    e = np.abs(q - qd)
    aq = np.abs(q) + np.abs(qd)
    size = Ke * aq + Kv * (np.abs(dq) + np.abs(dqd)) + gamma * (e**mu + mu * e ** (mu - 1) * aq)
    return np.maximum(1e-6, 1e-5 * size)


def golden_table(scn: Scenario, gains: Gains, law: ExportLaw, precision: str) -> Golden:
    """The golden rows of ``law`` (:func:`armsmc.sim.export.law.export_law` of ``scn`` and
    ``gains``) for an export in ``precision``."""
    rng = np.random.default_rng(SEED)
    cols = columns(law.n, law.states)
    if law.stateful:
        rows = _sequences(scn, gains, law, precision, rng)
    else:
        rows = _stateless(scn, gains, law, precision, rng)
    return Golden(cols, np.vstack(rows))


def _ref(law: ExportLaw, t: np.ndarray):
    qd, dqd, ddqd = (np.array(a, float) for a in law.reference.map(t.size)(t[None, :]))
    return qd.T, dqd.T, ddqd.T


def _pack(kind: str, seq, t, q, dq, qd, dqd, ddqd, tau, s, v=None) -> np.ndarray:
    m = len(t)
    parts = [np.full((m, 1), KINDS[kind], float), np.broadcast_to(seq, (m,))[:, None], t[:, None],
             q, dq, qd, dqd, ddqd, tau, s]  # fmt: skip
    if v is not None:
        parts.append(v)
    return np.hstack(parts)


def _keep(gains: Gains, s, q, dq, qd, dqd, precision: str) -> np.ndarray:
    """Rows whose every value is finite and, for a sliding law, every ``|s_i|`` at least
    the margin."""
    ok = np.all(np.isfinite(np.hstack([q, dq, s])), axis=1)
    if gains.family.has_surface:
        ok &= np.all(np.abs(s) >= margin(gains, q, dq, qd, dqd, precision), axis=1)
    return ok


def _signals(scn: Scenario, gains: Gains, t, q, dq):
    """``(tau, s)`` of the compiled closed loop (the general library's signals)."""
    lib = library(scn, gains.controller, specialise=False)
    ins = scn.inputs(gains, steps=1)
    Xs = np.hstack([q, dq]).T
    tau, s, _, _ = lib.call("armsmc_signals", Xs, t, ins.p, ins.arm, ins.cfg)
    return tau.T, s.T


def _stateless(scn, gains, law, precision, rng) -> list[np.ndarray]:
    n = law.n
    res = simulate(scn, gains)
    idx = np.unique(np.linspace(0, len(res.t) - 1, N_TRAJ).round().astype(int))
    t = res.t[idx]
    _, _, ddqd = _ref(law, t)
    q, dq, qd, dqd, tau, s = (getattr(res, k)[idx] for k in ("q", "dq", "qd", "dqd", "tau", "s"))
    if not gains.family.has_surface:
        s = _signals(scn, gains, t, np.nan_to_num(q), np.nan_to_num(dq))[1]
    ok = _keep(gains, s, q, dq, qd, dqd, precision) & np.all(np.isfinite(tau), axis=1)
    rows = [_pack("trajectory", 0, t[ok], q[ok], dq[ok], qd[ok], dqd[ok], ddqd[ok], tau[ok], s[ok])]
    total = int(ok.sum())
    surface = gains.family.has_surface
    want = {"random": N_RANDOM if surface else N_RANDOM + N_SURFACE,
            "surface": N_SURFACE if surface else 0}  # fmt: skip
    while True:
        for kind, count in want.items():
            if count <= 0:
                continue
            block = _region(scn, gains, law, precision, rng, kind, count, n)
            rows.append(block)
            total += len(block)
        if total >= MIN_ROWS:
            return rows
        want = {"random": MIN_ROWS - total, "surface": 0}


def _region(scn, gains, law, precision, rng, kind, count, n) -> np.ndarray:
    """``count`` rows of ``kind`` (``random`` or ``surface``) that pass :func:`_keep`."""
    out, have, tries = [], 0, 0
    while have < count and tries < 20:
        tries += 1
        m = 2 * (count - have) + 8
        t = rng.uniform(0.0, scn.horizon, m)
        qd, dqd, ddqd = _ref(law, t)
        e = rng.uniform(-E, E, (m, n))
        de = rng.uniform(-DE, DE, (m, n))
        if kind == "surface":
            de = _onto_surface(gains, e, de, qd, dqd, precision, rng)
        q, dq = qd + e, dqd + de
        tau, s = _signals(scn, gains, t, q, dq)
        ok = _keep(gains, s, q, dq, qd, dqd, precision) & np.all(np.isfinite(tau), axis=1)
        ok &= np.cumsum(ok) <= count - have
        out.append(_pack(kind, 0, t[ok], q[ok], dq[ok], qd[ok], dqd[ok], ddqd[ok], tau[ok], s[ok]))
        have += int(ok.sum())
    return np.vstack(out)


def _onto_surface(gains, e, de, qd, dqd, precision, rng) -> np.ndarray:
    """``ė`` that puts each joint at ``s_i = ±δ_i``, ``δ_i`` log-uniform over three decades
    above the margin at the point (from ``s = K_e e + K_v ė + γ e |e|^(μ−1)``)."""
    Ke, Kv, gamma, mu = gains.family.surface_gains(gains)
    lo = margin(gains, qd + e, dqd + de, qd, dqd, precision)
    target = lo * 10.0 ** rng.uniform(0.3, 3.0, e.shape) * rng.choice([-1.0, 1.0], e.shape)
    return (target - Ke * e - gamma * e * np.abs(e) ** (mu - 1)) / Kv


def _sequences(scn, gains, law, precision, rng) -> list[np.ndarray]:
    """Whole sequences of control instants of the sampled-data closed loop (module
    docstring): the first from the scenario's start, then from random starts."""
    held = scn.replace(control_period=law.period)
    m = held.numerics.hold_steps
    rows, total, seq = [], 0, 0
    t0 = np.zeros(1)
    qd0, dqd0, _ = _ref(law, t0)
    for attempt in range(200):
        if attempt == 0:
            start, count = held, SEQ_FIRST
        else:
            q0 = qd0[0] + rng.uniform(-0.5, 0.5, law.n)
            dq0 = dqd0[0] + rng.uniform(-1.0, 1.0, law.n)
            start, count = held.replace(q0=tuple(q0), dq0=tuple(dq0)), SEQ_OTHER
        horizon = min(count * law.period, max(law.period, held.horizon))
        steps = max(1, int(round(horizon / law.period)))
        block = _one_sequence(start.replace(horizon=steps * law.period), gains, law,
                              precision, m, seq + 1)  # fmt: skip
        if len(block):
            seq += 1
            rows.append(block)
            total += len(block)
        if total >= MIN_ROWS:
            break
    return rows


def _one_sequence(scn, gains, law, precision, m, seq) -> np.ndarray:
    res = simulate(scn, gains)
    k = np.arange(0, len(res.t) - 1, m)
    t = res.t[k]
    _, _, ddqd = _ref(law, t)
    q, dq, qd, dqd, tau = (getattr(res, a)[k] for a in ("q", "dq", "qd", "dqd", "tau"))
    s = res.s[k] if gains.family.has_surface else _signals(scn, gains, t, q, dq)[1]
    v = res.xc[k + 1] if law.states else None
    ok = _keep(gains, s, q, dq, qd, dqd, precision) & np.all(np.isfinite(tau), axis=1)
    if v is not None:
        ok &= np.all(np.isfinite(v), axis=1)
    stop = int(np.argmin(ok)) if not ok.all() else len(ok)
    sl = slice(0, stop)
    return _pack("sequence", float(seq), t[sl], q[sl], dq[sl], qd[sl], dqd[sl], ddqd[sl],
                 tau[sl], s[sl], None if v is None else v[sl])  # fmt: skip
