"""Figures from SimulationResults, in the paper's panel layout."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only; no display is assumed
import matplotlib.pyplot as plt  # noqa: E402


def descent_figure(result, title: str = "", T_p: float | None = None):
    """Force error, velocity error, and observer estimate against the disturbance."""
    t = result.t
    has_observer = "d_hat" in result
    n = 3 if has_observer else 2
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.4 * n), sharex=True, constrained_layout=True)
    axes[0].plot(t, result["force_error"], lw=1.0)
    axes[0].set_ylabel("F - F_r [N]")
    axes[1].plot(t, result["velocity_error"], lw=1.0)
    axes[1].set_ylabel("velocity error [m/s]")
    if has_observer:
        axes[2].plot(t, result["d_total"], lw=1.2, label="d (true, drum-torque equivalent)")
        axes[2].plot(t, result["d_hat"], lw=1.0, ls="--", label="d_hat (observer)")
        axes[2].set_ylabel("disturbance [N m]")
        axes[2].legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if T_p is not None:
            ax.axvline(T_p, color="k", lw=0.6, ls=":")
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig, path) -> None:
    fig.savefig(path, dpi=120)
    plt.close(fig)


def comparison_figure(results: dict, title: str = "", T_p: float | None = None):
    """Force-error and velocity-error traces of several runs (controller -> result)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, constrained_layout=True)
    for name, result in results.items():
        axes[0].plot(result.t, result["force_error"], lw=1.0, label=name)
        axes[1].plot(result.t, result["velocity_error"], lw=1.0, label=name)
    axes[0].set_ylabel("F - F_r [N]")
    axes[1].set_ylabel("velocity error [m/s]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        if T_p is not None:
            ax.axvline(T_p, color="k", lw=0.6, ls=":")
    if title:
        fig.suptitle(title)
    return fig
