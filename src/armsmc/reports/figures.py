"""Figures and Markdown for reports (matplotlib, Agg backend; files written atomically)."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..io import atomic_write_bytes


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, dpi: int = 110, *, follow_links: bool = True) -> Path:
    """Save a matplotlib figure as PNG atomically and close it (``follow_links=False`` for
    a path armsmc derived itself: :func:`armsmc.io.atomic_write_bytes`)."""
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue(), follow_links=follow_links)


#: Units of the sliding variable and of V = ½ sᵀs, V̇ = sᵀṡ, taking k_d as dimensionless
#: (then k_p is in 1/s, K_s in rad/s² and s in rad/s); a note on the figures says so.
S_UNIT, V_UNIT, VDOT_UNIT = "rad/s", "rad²/s²", "rad²/s³"
UNIT_NOTE = "units with k_d dimensionless: s in rad/s, V in rad²/s², V̇ in rad²/s³"


def titled_layout(fig, title: str, *, bottom: float = 0.0, inches: float = 0.3) -> None:
    """``fig.suptitle(title)`` and ``tight_layout`` below it, with the title's room fixed
    in inches (``tight_layout`` leaves a share of the height, which on a tall figure — an
    audit of 6 joints has 8 panels — is less than the title needs, so the two overlapped);
    ``bottom`` is the share kept free below (a footnote)."""
    h = fig.get_figheight()
    fig.suptitle(title, y=1 - 0.12 / h, va="top")
    fig.tight_layout(rect=(0, bottom, 1, 1 - inches / h))


def plain_log_axis(ax) -> None:
    """A log-scale y axis with plain numbers (minor ticks labelled 2, 3 and 5 over wide
    ranges, every minor tick over narrow ones)."""
    from matplotlib.ticker import FuncFormatter

    ax.set_yscale("log")
    lo, hi = ax.get_ylim()
    wide = hi > 10 * lo

    def minor(y: float, _pos=None) -> str:
        return f"{y:g}" if not wide or f"{y:.0e}"[0] in "235" else ""

    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos=None: f"{y:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))


def _decade_label(plain: bool):
    """Tick labels ``0`` and ``±10^k``: plain numbers (``0.01`` … ``1000``) when every tick
    of the axis fits them, powers of ten otherwise (one style per axis)."""

    def label(y: float, _pos=None) -> str:
        if y == 0:
            return "0"
        k = round(math.log10(abs(y)))
        sign = "−" if y < 0 else ""
        return f"{sign}{10.0**k:g}" if plain else f"{sign}$10^{{{k}}}$"

    return label


def symlog_axis(ax, linthresh: float, top: float, *, per_side: int = 3) -> list[float]:
    """A symmetric-log y axis on ``[−top, top]`` with few, readable ticks.

    The linear region ``(−linthresh, linthresh)`` gets one decade per half; ticks are 0 and
    at most ``per_side`` decades on each side, none closer to 0 than ten times
    ``linthresh`` (so the labels near zero do not collide), no minor ticks. Returns the
    ticks.
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    linthresh = float(linthresh)
    top = float(top) if math.isfinite(top) and top > linthresh else 10.0 * linthresh
    ax.set_yscale("symlog", linthresh=linthresh, linscale=1.0)
    ax.set_ylim(-top, top)
    k_lo = math.floor(math.log10(linthresh)) + 1
    k_hi = math.floor(math.log10(top))
    ks = list(range(k_lo, k_hi + 1))
    if len(ks) > per_side:
        step = math.ceil(len(ks) / per_side)
        ks = ks[::-1][::step][::-1]  # keep the largest decade
    if ks:
        pos = [10.0**k for k in ks]
        fmt = _decade_label(plain=-2 <= ks[0] and ks[-1] <= 3)
    else:
        pos = [linthresh]
        fmt = lambda y, _pos=None: "0" if y == 0 else f"{y:.2g}".replace("-", "−")  # noqa: E731
    ticks = [-p for p in reversed(pos)] + [0.0] + pos
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(fmt))
    return ticks


def sliding_line(gains, j: int, e: np.ndarray) -> np.ndarray:
    """``ė`` on the surface ``s_j = 0`` of joint ``j`` (0-based) at errors ``e``."""
    Ke, Kv, gamma, mu = gains.family.surface_gains(gains)
    return -(Ke[j] * e + gamma * np.sign(e) * np.abs(e) ** mu) / Kv[j]


def _phase(a, res, j: int) -> None:
    e, de = res.e[:, j], res.de[:, j]
    ok = np.isfinite(e) & np.isfinite(de)
    e, de = e[ok], de[ok]
    a.plot(e, de, lw=1.0, label="trajectory")
    if len(e):
        a.plot(e[0], de[0], "o", color="C2", label="start")
        a.plot(e[-1], de[-1], "s", color="C3", label="end")
        lo, hi = min(float(np.min(e)), 0.0), max(float(np.max(e)), 0.0)
        span = max(hi - lo, 1e-6)
        ee = np.linspace(lo - 0.05 * span, hi + 0.05 * span, 400)
        ylo, yhi = float(np.min(de)), float(np.max(de))
        pad = 0.1 * max(yhi - ylo, 1e-6)
        a.plot(ee, sliding_line(res.gains, j, ee), "k--", lw=1, label="s = 0")
        a.set_ylim(ylo - pad, yhi + pad)
    a.set_xlabel(f"e{j + 1} [rad]")
    a.set_ylabel(f"de{j + 1}/dt [rad/s]")
    a.legend(loc="best", fontsize=7)


def plot_simulation(res, path, title: str | None = None) -> Path:
    """Write :func:`simulation_figure` of ``res`` as PNG (atomically); returns the path."""
    return save_figure(simulation_figure(res, title), path)


def simulation_figure(res, title: str | None = None):
    """Tracking, tracking error and torque of every joint; for a sliding controller also
    ``s(t)`` (symmetric log) and the phase portrait ``(e, ė)`` with the line ``s = 0``.
    Returns the matplotlib figure."""
    plt = _plt()
    sliding = res.gains.family.has_surface
    rows = 5 if sliding else 3
    nj = res.q.shape[1]
    fig = plt.figure(figsize=(5 * nj, 2.6 * rows + 0.4))
    gs = fig.add_gridspec(rows, nj)
    ax = np.empty((rows, nj), dtype=object)
    for j in range(nj):
        ax[0, j] = fig.add_subplot(gs[0, j])
        for r in range(1, min(rows, 4)):
            ax[r, j] = fig.add_subplot(gs[r, j], sharex=ax[0, j])
        if sliding:
            ax[4, j] = fig.add_subplot(gs[4, j])
    for j in range(nj):
        ax[0, j].plot(res.t, res.qd[:, j], "k--", lw=1, label="reference")
        ax[0, j].plot(res.t, res.q[:, j], lw=1.2, label=res.gains.controller)
        ax[0, j].set_ylabel(f"q{j + 1} [rad]")
        ax[1, j].plot(res.t, res.e[:, j], lw=1.2)
        ax[1, j].set_ylabel(f"e{j + 1} [rad]")
        ax[2, j].plot(res.t, res.tau[:, j], lw=0.8)
        ax[2, j].set_ylabel(f"tau{j + 1} [N m]")
        last = 3
        if sliding:
            s = res.s[:, j]
            ax[3, j].plot(res.t, s, lw=0.9)
            smax = float(np.nanmax(np.abs(s), initial=0.0))
            lin = max(1e-3, 1e-4 * smax) if np.isfinite(smax) and smax > 0 else 1e-3
            symlog_axis(ax[3, j], lin, 2.0 * max(smax, lin))
            ax[3, j].axhline(0, color="k", lw=0.6)
            ax[3, j].set_ylabel(f"s{j + 1} [{S_UNIT}]")
            last = 4
            _phase(ax[4, j], res, j)
            ax[4, j].grid(True, alpha=0.3)
        ax[last - 1, j].set_xlabel("t [s]")
        for r in range(last):
            ax[r, j].grid(True, alpha=0.3)
            if r < last - 1:
                ax[r, j].tick_params(labelbottom=False)
    ax[0, 0].legend(loc="best", fontsize=8)
    head = title or f"{res.gains.controller}: J = {res.J:.4g}"
    if res.diverged:
        head += f" (diverged at t = {res.t_diverged:.4g} s)"
    if sliding:
        fig.text(0.99, 0.003, f"units with k_d dimensionless: s in {S_UNIT}", ha="right",
                 va="bottom", fontsize=7, color="0.35")  # fmt: skip
    titled_layout(fig, head)
    return fig


# --------------------------------------------------------------------------- saved runs

#: ``kind`` of a file written by :func:`write_run` (``armsmc simulate --save-run``).
RUN_KIND = "armsmc-simulate-run"


def write_run(res, path) -> Path:
    """Write ``res`` as JSON, atomically: its summary, the scenario and the trajectory
    (``t``, ``q``, ``qd``, ``e``, ``de``, ``tau``, ``s``, one list per joint)."""
    from .. import __version__
    from ..io import atomic_write_json, jsonable

    scn = res.scenario.to_dict()
    # The run's gains are the top-level table; the scenario's default gains are left out
    # (as in Scenario.digest): to_dict writes all seven, which from_dict refuses for
    # controllers other than nsmc.
    scn.pop("gains", None)
    data = {
        "kind": RUN_KIND,
        "armsmc_version": __version__,
        **res.summary(),
        "scenario_name": res.scenario.name,
        "scenario": scn,
        "trajectory": {
            "t": res.t,
            "q": res.q.T,
            "qd": res.qd.T,
            "e": res.e.T,
            "de": res.de.T,
            "tau": res.tau.T,
            "s": res.s.T,
        },
    }
    return atomic_write_json(path, jsonable(data, nan="nan"))


def read_run(path) -> dict:
    """A run written by :func:`write_run`: the JSON with the trajectory as float arrays.

    Raises :class:`armsmc.errors.ParameterError` (one line) when ``path`` is not one.
    """
    import json

    from ..errors import ParameterError

    def num(v):
        if isinstance(v, list):
            return [num(x) for x in v]
        if v is None or v == "nan":
            return math.nan
        if v in ("inf", "-inf"):
            return float(v)
        return v

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParameterError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path} is not JSON ({getattr(exc, 'msg', exc)})") from None
    if not isinstance(data, dict) or data.get("kind") != RUN_KIND:
        raise ParameterError(
            f"{path} is not a run saved by 'armsmc simulate --save-run' (no kind {RUN_KIND!r})"
        )
    try:
        tr = data["trajectory"]
        out = {k: np.asarray(num(tr[k]), float) for k in ("t", "e", "tau") if k in tr}
        n = out["t"].shape
        for k in ("e", "tau"):  # tau: absent from runs saved without it
            if k in out and (out[k].ndim != 2 or out[k].shape[1:] != n):
                raise ValueError(f"t and {k} have inconsistent shapes")
        if "e" not in out or out["t"].ndim != 1:
            raise ValueError("t and e have inconsistent shapes")
        data["J"] = float(num(data["J"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"{path}: its trajectory is not readable ({exc})") from None
    data["trajectory"] = out
    return data


def plot_comparison(runs, path, title: str | None = None) -> Path:
    """Tracking error and torque of several runs overlaid, one row per joint (error on the
    left, torque on the right), the legend below the data. ``runs`` is a list of
    ``(label, t, e)`` or ``(label, t, e, tau)`` with ``e`` and ``tau`` of shape
    ``(samples, joints)`` (``tau`` None or left out: that run's torque is not drawn)."""
    return save_figure(comparison_figure(runs, title), path)


def comparison_figure(runs, title: str | None = None):
    """The figure of :func:`plot_comparison`."""
    plt = _plt()
    runs = [(*r[:3], r[3] if len(r) > 3 else None) for r in runs]
    nj = max(np.asarray(e).shape[1] for _, _, e, _ in runs)
    torque = any(tau is not None for *_, tau in runs)
    cols = 2 if torque else 1
    fig, ax = plt.subplots(nj, cols, figsize=(8 * cols + 2 * (cols == 1), 3.75 * nj),
                           sharex=True, squeeze=False)  # fmt: skip
    styles = ["-", "--", "-.", ":"]
    for i, (label, t, e, tau) in enumerate(runs):
        style = {"lw": 1.8 if i == 0 else 1.3, "ls": styles[i % len(styles)],
                 "color": f"C{i % 10}", "label": label}  # fmt: skip
        for j in range(np.asarray(e).shape[1]):
            ax[j, 0].plot(t, e[:, j], **style)
            if tau is not None:
                ax[j, 1].plot(t, np.asarray(tau)[:, j], **style)
    for j in range(nj):
        ax[j, 0].axhline(0, color="k", lw=0.6)
        ax[j, 0].set_ylabel(f"e{j + 1} = q{j + 1} − qd{j + 1} [rad]")
        if torque:
            ax[j, 1].set_ylabel(f"tau{j + 1} [N m]")
        for a in ax[j]:
            a.grid(True, alpha=0.3)
    for a in ax[-1]:
        a.set_xlabel("t [s]")
    what = "tracking error and torque" if torque else "tracking error"
    handles, labels = ax[0, 0].get_legend_handles_labels()
    rows = math.ceil(len(runs) / (2 * cols))
    fig.legend(handles, labels, loc="lower center", ncol=min(2 * cols, len(runs)), fontsize=8,
               frameon=False)  # fmt: skip
    titled_layout(fig, title or f"{what} of {len(runs)} runs",
                  bottom=(0.1 + 0.22 * rows) / fig.get_figheight())  # fmt: skip
    return fig
