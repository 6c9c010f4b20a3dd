"""Figures and Markdown for reports (matplotlib, Agg backend; files written atomically)."""

from __future__ import annotations

import io
from pathlib import Path

from .io import atomic_write_bytes


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG atomically and close it."""
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def plot_simulation(res, path, title: str | None = None) -> Path:
    """Tracking, tracking error and torque of both joints (a 3×2 grid)."""
    plt = _plt()
    fig, ax = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for j in range(2):
        ax[0, j].plot(res.t, res.qd[:, j], "k--", lw=1, label="reference")
        ax[0, j].plot(res.t, res.q[:, j], lw=1.2, label=res.gains.controller)
        ax[0, j].set_ylabel(f"q{j + 1} [rad]")
        ax[1, j].plot(res.t, res.e[:, j], lw=1.2)
        ax[1, j].set_ylabel(f"e{j + 1} [rad]")
        ax[2, j].plot(res.t, res.tau[:, j], lw=0.8)
        ax[2, j].set_ylabel(f"tau{j + 1} [N m]")
        ax[2, j].set_xlabel("t [s]")
        for a in ax[:, j]:
            a.grid(True, alpha=0.3)
    ax[0, 0].legend(loc="best", fontsize=8)
    head = title or f"{res.gains.controller}: J = {res.J:.4g}"
    if res.diverged:
        head += f" (diverged at t = {res.t_diverged:.4g} s)"
    fig.suptitle(head)
    fig.tight_layout()
    return save_figure(fig, path)
