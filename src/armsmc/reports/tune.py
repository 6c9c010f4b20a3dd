"""The convergence figure of ``armsmc tune`` (``<out stem>.png`` beside ``result.json``),
from a :class:`armsmc.tuning.tune.TuneResult`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..tuning.tune import TuneResult
from .figures import plain_log_axis, save_figure

__all__ = ["convergence_figure", "plot_convergence"]


def plot_convergence(result: TuneResult, path: str | Path, *, follow_links: bool = True) -> Path:
    """Write :func:`convergence_figure` of ``result`` as PNG; returns the path
    (``follow_links``: :func:`armsmc.io.atomic_write_bytes`)."""
    return save_figure(convergence_figure(result), path, follow_links=follow_links)


def convergence_figure(result: TuneResult):
    """Best ``J`` against iteration (iteration 0: the initial population), on a log axis,
    and below it ``J − J_final`` (log), which shows the late, small improvements that a
    plot of ``J`` alone draws as a flat line. Returns the matplotlib figure."""
    from matplotlib.figure import Figure

    y = np.array([result.initial_J, *result.history], dtype=float)
    it = np.arange(y.size)
    fig = Figure(figsize=(7, 6.4))
    ax, gap_ax = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    ok = np.isfinite(y)
    ax.step(it[ok], y[ok], where="post", lw=1.6, label=f"best J ({result.settings.method})")
    plain_log_axis(ax)
    ax.set_ylabel("best J = sqrt(∫e1²) + sqrt(∫e2²)")
    ax.grid(True, which="both", alpha=0.3)
    s, scn = result.settings, result.scenario
    ax.set_title(
        f"{s.method.upper()}, {s.wolves} wolves × {s.iterations} iterations, seed {s.seed}: "
        f"J = {result.J:.6g}\nscenario '{scn.name}', T = {scn.horizon:g} s, dt = {scn.dt:g} s",
        fontsize=9,
    )
    ax.legend(loc="upper right", fontsize=8)
    final = y[ok][-1] if ok.any() else np.nan
    gap = y - final
    pos = ok & (gap > 0)
    if pos.any():
        # Draw up to the iteration that reaches the final value (the gap is 0 from there).
        last = int(np.flatnonzero(pos)[-1]) + 1
        sel = ok & (it <= last)
        g = np.where(gap[sel] > 0, gap[sel], np.nan)
        gap_ax.step(it[sel], g, where="post", lw=1.6, color="C1")
        gap_ax.axvline(last, color="k", ls=":", lw=0.9,
                       label=f"final J reached at iteration {last}")  # fmt: skip
        gap_ax.set_yscale("log")
        gap_ax.legend(loc="upper right", fontsize=8)
    else:
        gap_ax.text(0.5, 0.5, "no improvement after iteration 0", ha="center",
                    transform=gap_ax.transAxes)  # fmt: skip
    gap_ax.set_xlim(ax.get_xlim())
    gap_ax.set_xlabel("iteration")
    gap_ax.set_ylabel(f"J − J_final (J_final = {final:.6g})")
    gap_ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig
